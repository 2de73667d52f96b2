"""Pictures of runs (matplotlib, Agg backend; PNG or PDF by file suffix).

Every function returns the matplotlib Figure (and saves it when given a
path), so callers and tests can inspect its axes, labels and lines.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .._files import atomic_path
from ..results import RunResult
from . import labels as lab
from .states import STATES, bond_vectors, break_order, network_state


def _figure(**kw):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(**kw)


def save_figure(fig, path, *, dpi: int = 150) -> Path:
    """Save ``fig`` to ``path`` (format from the suffix: .png, .pdf, .svg)
    atomically, and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    return path


def _threshold_text(thr: dict) -> str:
    from ..network import ThresholdSpec

    try:
        return ThresholdSpec.from_dict(thr).label
    except (TypeError, ValueError):
        return "λ: ?"


def _label(result: RunResult) -> str:
    """The run in one line: lattice, L, p and thresholds for a generated
    network; file name, node and bond counts for a given one."""
    net = result.parameters.get("network", {})
    source = result.parameters.get("source", {})
    loading = result.parameters.get("protocol", {}).get("loading", "uniaxial")
    if net.get("kind") == "given":
        what = source.get("file", "given network")
        head = f"{what}, {net.get('n_nodes')} nodes, {net.get('n_bonds')} bonds"
        thr = source.get("threshold")
        seed = f", seed {result.seed}" if result.seed >= 0 else ""
        return f"{head}, {_threshold_text(thr) if thr else 'thresholds given'}, {loading}{seed}"
    return (f"{result.network.lattice}, L = {result.network.size}, p = {net.get('occupation')}, "
            f"{_threshold_text(net.get('threshold', {}))}, {result.network.boundary}, {loading}, seed {result.seed}")


def _is_shear(result: RunResult) -> bool:
    return result.parameters.get("protocol", {}).get("loading") == "shear"


def plot_stress_strain(result: RunResult, path=None):
    """Stress-strain curve of one run: the per-step curve (sigma after each
    avalanche), the state after every break, the peak (eps_p, sigma_c) and
    the failure strain eps_f.  Returns the figure."""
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
    shear = _is_shear(result)
    ax.set_xlabel(lab.SHEAR_STRAIN if shear else lab.STRAIN)
    ax.set_ylabel(lab.SHEAR_STRESS if shear else lab.STRESS)
    ax.set_title(_label(result), fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def plot_stress_strain_runs(results: Sequence[RunResult], path=None, *, labels: Sequence[str] | None = None,
                            title: str | None = None):
    """Per-step stress-strain curves of several runs overlaid (the paper's
    Fig. 2c: one run per system size L, labelled by L unless ``labels``
    is given), runs sorted by L.  Returns the figure."""
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    order = sorted(range(len(results)), key=lambda k: results[k].network.size)
    import matplotlib.pyplot as plt

    colors = plt.cm.viridis(np.linspace(0, 0.9, max(len(results), 1)))
    for c, k in zip(colors, order):
        r = results[k]
        eps, sig = r.curve
        ax.plot(eps, sig, "-", lw=1.1, color=c, label=labels[k] if labels is not None else f"L = {r.network.size}")
    shear = any(_is_shear(r) for r in results)
    ax.set_xlabel(lab.SHEAR_STRAIN if shear else lab.STRAIN)
    ax.set_ylabel(lab.SHEAR_STRESS if shear else lab.STRESS)
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def _segments(positions, box, network, mask):
    start = np.asarray(positions)[network.bonds[mask, 0], :2]
    r = bond_vectors(network, positions, box)[mask]
    return np.stack([start, start + r[:, :2]], axis=1), r


def _frame_axes(ax, box):
    # the periodic box, so bonds drawn across its boundary read as such
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float) @ np.asarray(box)[:2, :2].T
    ax.plot(corners[:, 0], corners[:, 1], "-", color="0.6", lw=0.8, zorder=0)[0].set_gid("box")
    ax.set_xlim(-1, box[0, 0] + abs(box[0, 1]) + 1)
    ax.set_ylim(-1, box[1, 1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ ($l_0$)")
    ax.set_ylabel(r"$y$ ($l_0$)")


def plot_network(result: RunResult, path=None, state: str = "final", *, relax: bool = True):
    """The network at a recorded state ("initial", "peak" or "final"; see
    :func:`netfrac.analysis.states.network_state`) with each intact bond's
    line width proportional to its stretch s = (l - l0) / l0 (bonds in
    compression drawn thinnest): the force chains.  Broken bonds are drawn
    in red at their rest positions mapped affinely to the state's box.
    3D networks are projected on (x, y).  Returns the figure."""
    from matplotlib.collections import LineCollection

    if state not in STATES:
        raise ValueError(f"state must be one of {', '.join(STATES)} (got {state!r})")
    net = result.network
    st = network_state(result, state, relax=relax)
    pos, box, intact = st.positions, st.box, st.intact
    fig, ax = _figure(figsize=(6, 6 * box[1, 1] / box[0, 0] + 0.4), constrained_layout=True)
    seg, r = _segments(pos, box, net, intact)
    stretch = np.clip((np.linalg.norm(r, axis=1) - net.rest_length[intact]) / net.rest_length[intact], 0, None)
    widths = 0.15 + 2.5 * stretch / max(float(stretch.max(initial=0.0)), 1e-12)
    # millions of segments would make a vector file unwieldy: rasterize them
    # inside PDF/SVG output (axes and text stay vector)
    ax.add_collection(LineCollection(seg, linewidths=widths, colors="k", label="intact (width ∝ stretch)",
                                     rasterized=len(seg) > 20000))
    broken = ~intact
    if broken.any():
        seg_b, _ = _segments(net.positions, net.box, net, broken)
        m = box @ np.linalg.inv(net.box)
        seg_b = seg_b @ m[:2, :2].T
        ax.add_collection(LineCollection(seg_b, linewidths=1.2, colors="tab:red", label="broken"))
    _frame_axes(ax, box)
    note = "" if st.relaxed else " (not relaxed to F_RMS)"
    strain_name = "γ" if _is_shear(result) else "ε"
    ax.set_title(f"{_label(result)}\n{state} state{note}, {strain_name} = {st.strain:.4g}, "
                 f"σ = {st.stress:.3g}; width ∝ stretch, broken in red", fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def plot_postmortem(result: RunResult, path=None, *, cmap: str = "viridis"):
    """Post-mortem map: only the broken bonds, at their rest positions,
    coloured by the order in which they broke (the paper's Fig. 4
    snapshots).  Returns the figure (one LineCollection, with a colorbar)."""
    from matplotlib.collections import LineCollection

    net = result.network
    order = break_order(result)
    broken = order >= 0
    fig, ax = _figure(figsize=(6.6, 6 * net.box[1, 1] / net.box[0, 0] + 0.4), constrained_layout=True)
    seg, _ = _segments(net.positions, net.box, net, broken)
    lc = LineCollection(seg, linewidths=1.5, cmap=cmap)
    lc.set_array(order[broken].astype(float))
    if broken.any():
        lc.set_clim(0, max(int(order.max()), 1))
    ax.add_collection(lc)
    cb = fig.colorbar(lc, ax=ax, shrink=0.8)
    cb.set_label("break order")
    _frame_axes(ax, net.box)
    ax.set_title(f"{_label(result)}\npost-mortem: {int(broken.sum())} broken bonds at rest positions", fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def save_run_pictures(result: RunResult, stem, *, formats: Sequence[str] = ("png",), state: str = "final",
                      postmortem: bool = False) -> list[Path]:
    """Write ``<stem>_stress_strain.<fmt>`` and ``<stem>_network.<fmt>``
    (the network at ``state``), and ``<stem>_postmortem.<fmt>`` if
    ``postmortem``, for every format in ``formats``."""
    stem = Path(stem)
    makers = [("stress_strain", plot_stress_strain), ("network", lambda r: plot_network(r, state=state))]
    if postmortem:
        makers.append(("postmortem", plot_postmortem))
    out = []
    for name, fn in makers:
        for fmt in formats:
            out.append(save_figure(fn(result), stem.with_name(f"{stem.name}_{name}.{fmt.lstrip('.')}")))
    return out
