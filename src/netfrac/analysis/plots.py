"""Pictures of one run (matplotlib, Agg backend; PNG or PDF by file suffix)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..results import RunResult


def _figure(**kw):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(**kw)


def _label(result: RunResult) -> str:
    net = result.parameters.get("network", {})
    thr = net.get("threshold", {})
    kind = thr.get("kind")
    lam = (thr.get("value") if kind == "constant" else
           f"Weibull({thr.get('shape')}, {thr.get('scale')})" if kind == "weibull" else
           f"[{thr.get('minimum')}, {thr.get('maximum')}]")
    loading = result.parameters.get("protocol", {}).get("loading", "uniaxial")
    return (f"{result.network.lattice}, L = {result.network.size}, p = {net.get('occupation')}, λ = {lam}, "
            f"{result.network.boundary}, {loading}, seed {result.seed}")


def plot_stress_strain(result: RunResult, path=None):
    """Stress-strain curve: the per-step curve, the pre-break states, and the
    peak (sigma_c, eps_p) and failure strain marked.  Returns the figure."""
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    eps, sig = result.curve
    ax.plot(eps, sig, "-", color="C0", lw=1.2, label="σ after each avalanche")
    ax.plot(result.breaks["strain"], result.breaks["stress_after"], ".", color="C1", ms=2, label="σ after each break")
    obs = result.observables
    if np.isfinite(obs.get("sigma_c", np.nan)):
        ax.plot([obs["eps_p"]], [obs["sigma_c"]], "v", color="C3", label=f"peak σ_c = {obs['sigma_c']:.4g}")
    ef = obs.get("eps_f", np.nan)
    if ef is not None and np.isfinite(ef):
        ax.axvline(ef, color="0.5", ls=":", lw=1, label=f"failure ε_f = {ef:.4g}")
    shear = result.parameters.get("protocol", {}).get("loading") == "shear"
    ax.set_xlabel("shear strain γ" if shear else "strain ε")
    ax.set_ylabel("shear stress σ_xy (reduced units)" if shear else "stress σ (reduced units)")
    ax.set_title(_label(result), fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def _segments(positions, box, network, mask):
    bonds = network.bonds[mask]
    r = positions[bonds[:, 1]] + network.shifts[mask].astype(float) @ box.T - positions[bonds[:, 0]]
    start = positions[bonds[:, 0], :2]
    return np.stack([start, start + r[:, :2]], axis=1), np.linalg.norm(r, axis=1)


def plot_network(result: RunResult, path=None, state: str = "final"):
    """The network drawn with line width by bond stretch (force chains) and
    the broken bonds marked in red (at their rest positions).  2D only;
    3D networks are projected on (x, y).  Returns the figure."""
    from matplotlib.collections import LineCollection

    net = result.network
    if state == "final":
        pos, box, intact = result.final_positions, result.final_box, result.final_intact
    else:
        pos, box, intact = net.positions, net.box, np.ones(net.N_in, bool)
    fig, ax = _figure(figsize=(6, 6 * box[1, 1] / box[0, 0] + 0.4), constrained_layout=True)
    seg, length = _segments(pos, box, net, intact)
    stretch = np.clip((length - net.rest_length[intact]) / net.threshold[intact], 0, None)
    widths = 0.15 + 2.5 * stretch / max(float(stretch.max(initial=0.0)), 1e-12)
    ax.add_collection(LineCollection(seg, linewidths=widths, colors="k"))
    broken = ~intact
    if broken.any():
        seg_b, _ = _segments(net.positions, net.box, net, broken)
        # broken bonds at rest positions, mapped affinely to the current box
        m = box @ np.linalg.inv(net.box)
        seg_b = seg_b @ m[:2, :2].T
        ax.add_collection(LineCollection(seg_b, linewidths=1.2, colors="tab:red", label="broken"))
    ax.set_xlim(-1, box[0, 0] + 1)
    ax.set_ylim(-1, box[1, 1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"{_label(result)}\n{state} state, ε = {result.final_strain if state == 'final' else 0:.4g}; width ∝ stretch, broken in red", fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def save_run_pictures(result: RunResult, stem) -> list[Path]:
    """Write ``<stem>_stress_strain.png`` and ``<stem>_network.png``."""
    import matplotlib.pyplot as plt

    stem = Path(stem)
    out = []
    for name, fn in (("stress_strain", plot_stress_strain), ("network", plot_network)):
        p = stem.with_name(f"{stem.name}_{name}.png")
        with atomic_path(p) as tmp:
            fig = fn(result)
            fig.savefig(tmp, dpi=150)
            plt.close(fig)
        out.append(p)
    return out
