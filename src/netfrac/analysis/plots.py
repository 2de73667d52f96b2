"""Pictures of runs (matplotlib, Agg backend; PNG or PDF by file suffix) and
a movie of a run (GIF, or MP4 where ffmpeg is installed).

Every figure function returns the matplotlib Figure (and saves it when given
a path), so callers and tests can inspect its axes, labels and lines.

Network pictures draw each intact bond with a colour and a line width set by
its stretch relative to its threshold, r = s / lambda_i with s = (l - l0)/l0,
on one fixed scale per run (:func:`bond_scale`: 0 to max(1, the largest
ratio at which a bond of the run broke)), so the initial, peak and final
pictures of a run compare directly and an unloaded state looks unloaded.
Broken bonds are drawn as stubs on their own nodes (:func:`broken_stubs`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .._files import atomic_path
from ..results import RunResult
from . import labels as lab
from .states import STATES, bond_stretch, bond_vectors, break_order, network_state

#: Colours of network pictures: the stretch scale runs from light grey
#: (unloaded) through orange to dark red (at the threshold); broken-bond
#: stubs are blue, the bonds that broke in the latest avalanche of a movie
#: frame red.
STRETCH_COLOURS = ("#a6a6a6", "#fdae61", "#d7301f", "#67000d")
BROKEN_COLOUR = "#2166ac"
NEW_BROKEN_COLOUR = "#e31a1c"
#: Length of each broken-bond stub, as a fraction of the bond's rest length.
STUB_FRACTION = 0.3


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
    """The run in one line (plain text; :func:`labels.mathtext` makes it
    mathtext): lattice, L, p and thresholds for a generated network; file
    name, node and bond counts for a given one."""
    net = result.parameters.get("network", {})
    source = result.parameters.get("source", {})
    loading = result.parameters.get("protocol", {}).get("loading", "uniaxial")
    if net.get("kind") == "given":
        what = str(source.get("file", "given network")).replace("$", r"\$")
        head = f"{what}, {net.get('n_nodes')} nodes, {net.get('n_bonds')} bonds"
        thr = source.get("threshold")
        seed = f", seed {result.seed}" if result.seed >= 0 else ""
        return f"{head}, {_threshold_text(thr) if thr else 'thresholds given'}, {loading}{seed}"
    return (f"{result.network.lattice}, L = {result.network.size}, p = {net.get('occupation')}, "
            f"{_threshold_text(net.get('threshold', {}))}, {result.network.boundary}, {loading}, seed {result.seed}")


def _title_label(result: RunResult) -> str:
    return lab.mathtext(_label(result))


def _is_shear(result: RunResult) -> bool:
    return result.parameters.get("protocol", {}).get("loading") == "shear"


def plot_stress_strain(result: RunResult, path=None):
    """Stress-strain curve of one run: the per-step curve (sigma after each
    avalanche), the state after every break, the peak (eps_p, sigma_c) and
    the failure strain eps_f; a shear run is labelled gamma and
    tau = sigma_xy.  Returns the figure."""
    shear = _is_shear(result)
    sym = lambda name: lab.symbol(name, "shear" if shear else "uniaxial")  # noqa: E731
    stress = lab.stress_symbol(shear)
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    eps, sig = result.curve
    ax.plot(eps, sig, "-", color="C0", lw=1.2, label=f"{stress} after each avalanche")
    ax.plot(result.breaks["strain"], result.breaks["stress_after"], ".", color="C1", ms=2,
            label=f"{stress} after each break")
    obs = result.observables
    if np.isfinite(obs.get("sigma_c", np.nan)):
        ax.plot([obs["eps_p"]], [obs["sigma_c"]], "v", color="C3",
                label=f"peak {sym('sigma_c')} = {obs['sigma_c']:.4g} at {sym('eps_p')} = {obs['eps_p']:.4g}")
    ef = obs.get("eps_f", np.nan)
    if ef is not None and np.isfinite(ef):
        ax.axvline(ef, color="0.5", ls=":", lw=1, label=f"failure {sym('eps_f')} = {ef:.4g}")
    ax.set_xlabel(lab.SHEAR_STRAIN if shear else lab.STRAIN)
    ax.set_ylabel(lab.SHEAR_STRESS if shear else lab.STRESS)
    ax.set_title(_title_label(result), fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def _runs_context(results: Sequence[RunResult]) -> str:
    """What the runs of an overlay share, from their own parameters: the
    one-line label of the first with L and the seed left out (and the
    threshold too where the runs differ in it)."""
    def parts(r):
        net = r.parameters.get("network", {})
        return [r.network.lattice, f"p = {net.get('occupation')}", _threshold_text(net.get("threshold", {})),
                r.network.boundary, r.parameters.get("protocol", {}).get("loading", "uniaxial")]

    all_parts = [parts(r) for r in results]
    common = [p for k, p in enumerate(all_parts[0]) if all(q[k] == p for q in all_parts)]
    varied = [k for k in range(len(all_parts[0])) if any(q[k] != all_parts[0][k] for q in all_parts)]
    if 2 in varied:
        common.append("λ per curve")
    return ", ".join(str(c) for c in common)


def plot_stress_strain_runs(results: Sequence[RunResult], path=None, *, labels: Sequence[str] | None = None,
                            title: str | None = None):
    """Per-step stress-strain curves of several runs overlaid (the paper's
    Fig. 2c: one run per system size L, labelled by L unless ``labels``
    is given), runs sorted by L.  The title is ``title`` (if given) over
    what the runs share (lattice, p, lambda, boundary, loading, from the run
    parameters).  Returns the figure."""
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    order = sorted(range(len(results)), key=lambda k: results[k].network.size)
    import matplotlib.pyplot as plt

    colors = plt.cm.viridis(np.linspace(0, 0.9, max(len(results), 1)))
    for c, k in zip(colors, order):
        r = results[k]
        eps, sig = r.curve
        ax.plot(eps, sig, "-", lw=1.1, color=c, label=lab.mathtext(labels[k]) if labels is not None
                else f"$L$ = {r.network.size}")
    shear = any(_is_shear(r) for r in results)
    ax.set_xlabel(lab.SHEAR_STRAIN if shear else lab.STRAIN)
    ax.set_ylabel(lab.SHEAR_STRESS if shear else lab.STRESS)
    context = lab.mathtext(_runs_context(results)) if results else ""
    head = lab.mathtext(title) if title else "stress-strain curves, one run per $L$"
    ax.set_title(f"{head}\n{context}" if context else head, fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


# ---------------------------------------------------------------- networks


@dataclass(frozen=True)
class BondScale:
    """The colour and line-width scale of a run's network pictures: bond
    stretch over threshold r = s / lambda_i mapped linearly from ``vmin``
    (0: at rest; compressed bonds are drawn as 0) to ``vmax`` (the threshold,
    or the largest ratio at which a bond of the run broke if that is
    larger); ratios are clipped to that range.  ``norm`` and ``cmap`` are
    the matplotlib objects every picture of the run uses; widths run from
    ``width_min`` to ``width_max`` points."""

    vmin: float
    vmax: float
    width_min: float
    width_max: float

    @property
    def norm(self):
        from matplotlib.colors import Normalize

        return Normalize(vmin=self.vmin, vmax=self.vmax, clip=True)

    @property
    def cmap(self):
        from matplotlib.colors import LinearSegmentedColormap

        return LinearSegmentedColormap.from_list("netfrac_stretch", STRETCH_COLOURS)

    def fraction(self, ratio) -> np.ndarray:
        r = np.asarray(ratio, dtype=np.float64)
        return np.clip((r - self.vmin) / (self.vmax - self.vmin), 0.0, 1.0)

    def widths(self, ratio) -> np.ndarray:
        return self.width_min + (self.width_max - self.width_min) * self.fraction(ratio)


def bond_scale(result: RunResult) -> BondScale:
    """The one :class:`BondScale` of every network picture of ``result``:
    r = s / lambda from 0 to max(1, the largest break ratio of the run),
    widths thinner for larger networks.  It depends on the run only, never
    on the state drawn."""
    ratios = np.asarray(result.breaks.get("ratio", np.zeros(0)), dtype=np.float64)
    ratios = ratios[np.isfinite(ratios)]
    vmax = max(1.0, float(ratios.max())) if ratios.size else 1.0
    extent = float(np.max(np.abs(np.asarray(result.network.box)[:2, :2]).sum(axis=1)))
    shrink = min(1.0, 24.0 / max(extent, 1.0))
    return BondScale(0.0, vmax, 0.5 * max(shrink, 0.4), 3.0 * shrink)


def bond_ratio(network, positions, box) -> np.ndarray:
    """r = s / lambda_i of every bond at the given positions and box
    (a broken bond's value is geometry only)."""
    s = bond_stretch(network, positions, box)
    thr = np.asarray(network.threshold, dtype=np.float64)
    return np.divide(s, thr, out=np.zeros_like(s), where=thr > 0)


def _segments(positions, box, network, mask):
    start = np.asarray(positions)[network.bonds[mask, 0], :2]
    r = bond_vectors(network, positions, box)[mask]
    return np.stack([start, start + r[:, :2]], axis=1), r


def broken_stubs(network, positions, box, mask, *, fraction: float = STUB_FRACTION) -> np.ndarray:
    """Segments (2K, 2, 2) drawing the K bonds selected by ``mask`` as broken:
    two stubs per bond, one on each end node at its position in the state
    drawn (``positions``, ``box``), pointing toward the other end along the
    bond's rest direction mapped affinely to ``box``, each ``fraction`` of
    the rest length long (rows 2k and 2k+1 belong to bond k).

    A run file does not keep the geometry at each break (only the bond and
    the strain), so a broken bond cannot be drawn where it was when it
    broke; drawn this way, it sits on the crack faces where its nodes are
    now and never spans the opened crack (stubs are shorter than half the
    rest length)."""
    net = network
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return np.zeros((0, 2, 2))
    rest = bond_vectors(net, net.positions, net.box)[idx]
    affine = np.asarray(box) @ np.linalg.inv(np.asarray(net.box))
    u = rest @ affine.T
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    arm = u * (fraction * net.rest_length[idx])[:, None]
    pos = np.asarray(positions)
    xi, xj = pos[net.bonds[idx, 0]], pos[net.bonds[idx, 1]]
    seg = np.empty((2 * idx.size, 2, 2))
    seg[0::2, 0], seg[0::2, 1] = xi[:, :2], (xi + arm)[:, :2]
    seg[1::2, 0], seg[1::2, 1] = xj[:, :2], (xj - arm)[:, :2]
    return seg


def _frame_axes(ax, box):
    # the periodic box, so bonds drawn across its boundary read as such
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float) @ np.asarray(box)[:2, :2].T
    ax.plot(corners[:, 0], corners[:, 1], "-", color="0.6", lw=0.8, zorder=0)[0].set_gid("box")
    ax.set_xlim(-1, box[0, 0] + abs(box[0, 1]) + 1)
    ax.set_ylim(-1, box[1, 1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ ($l_0$)")
    ax.set_ylabel(r"$y$ ($l_0$)")


def _state_line(result: RunResult, name: str, strain: float, stress: float, n_broken: int, note: str = "") -> str:
    shear = _is_shear(result)
    return (f"{name} state{note}: {lab.strain_symbol(shear)} = {strain:.4g}, "
            f"{lab.stress_symbol(shear)} = {stress:.3g}, {n_broken} broken")


def _scale_key(fig, scale: BondScale, *, broken: bool):
    """A legend of line widths (and colours) at three values of s/lambda
    (0, the threshold, the top of the scale), and the broken-bond stub,
    under the axes."""
    from matplotlib.lines import Line2D

    cmap, norm = scale.cmap, scale.norm
    values = (scale.vmin, 1.0, scale.vmax) if scale.vmax > 1.05 else (scale.vmin, 0.5, 1.0)
    handles = []
    for v in values:
        txt = f"$s/\\lambda$ = {v:.3g}" + (" (threshold)" if math.isclose(v, 1.0) else "")
        handles.append(Line2D([], [], color=cmap(norm(v)), lw=float(scale.widths(v)), label=txt))
    if broken:
        handles.append(Line2D([], [], color=BROKEN_COLOUR, lw=1.4, label="broken: stubs on its nodes"))
    return fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=7, frameon=False,
                      title="line colour and width: $s/\\lambda$ on one scale for every state of this run",
                      title_fontsize=7)


def _network_figsize(box, *, width: float = 5.6, extra: float = 1.3):
    """A figure size whose axes fit the drawn box (tilt included)."""
    xr = box[0, 0] + abs(box[0, 1]) + 2.0
    yr = box[1, 1] + 2.0
    return (width + 1.2, float(np.clip(width * yr / xr, 2.2, 8.0)) + extra)


def plot_network(result: RunResult, path=None, state: str = "final", *, relax: bool = True):
    """The network at a recorded state ("initial", "peak" or "final"; see
    :func:`netfrac.analysis.states.network_state`).

    Intact bonds: colour and line width by r = s / lambda_i on the run's
    fixed :func:`bond_scale` (0 to the threshold; compression drawn as 0),
    the same for every state of the run, with a colour bar and a width key.
    Broken bonds: two blue stubs each, one on each end node at the state's
    positions, pointing along the bond's rest direction, each
    :data:`STUB_FRACTION` of its rest length long (:func:`broken_stubs`; a
    run file has no geometry of the moment a bond broke, so this draws them
    on the crack faces rather than as lines across the crack).  3D networks
    are projected on (x, y).  Returns the figure; the intact bonds are
    ``ax.collections[0]`` (gid "intact"), the stubs gid "broken"."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection

    if state not in STATES:
        raise ValueError(f"state must be one of {', '.join(STATES)} (got {state!r})")
    net = result.network
    st = network_state(result, state, relax=relax)
    pos, box, intact = st.positions, st.box, st.intact
    scale = bond_scale(result)
    fig, ax = _figure(figsize=_network_figsize(box), layout="constrained")
    seg, _ = _segments(pos, box, net, intact)
    ratio = bond_ratio(net, pos, box)[intact]
    # millions of segments would make a vector file unwieldy: rasterize them
    # inside PDF/SVG output (axes and text stay vector)
    lc = LineCollection(seg, linewidths=scale.widths(ratio), cmap=scale.cmap, norm=scale.norm,
                        rasterized=len(seg) > 20000, label="intact", capstyle="round")
    lc.set_array(np.clip(ratio, scale.vmin, scale.vmax))
    lc.set_gid("intact")
    ax.add_collection(lc)
    broken = ~intact
    if broken.any():
        stubs = LineCollection(broken_stubs(net, pos, box, broken), linewidths=1.4, colors=BROKEN_COLOUR,
                               label="broken", capstyle="round")
        stubs.set_gid("broken")
        ax.add_collection(stubs)
    _frame_axes(ax, box)
    cb = fig.colorbar(ScalarMappable(norm=scale.norm, cmap=scale.cmap), ax=ax, shrink=0.8, pad=0.02)
    cb.set_label(lab.BOND_RATIO, fontsize=8)
    cb.ax.axhline(1.0, color="k", lw=1.0)
    _scale_key(fig, scale, broken=bool(broken.any()))
    note = "" if st.relaxed else " (not relaxed to $F_\\mathrm{RMS}$)"
    ax.set_title(f"{_title_label(result)}\n{_state_line(result, state, st.strain, st.stress, st.n_broken, note)}",
                 fontsize=8)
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
    fig, ax = _figure(figsize=_network_figsize(net.box, extra=0.8), layout="constrained")
    seg, _ = _segments(net.positions, net.box, net, broken)
    lc = LineCollection(seg, linewidths=1.5, cmap=cmap)
    lc.set_array(order[broken].astype(float))
    if broken.any():
        lc.set_clim(0, max(int(order.max()), 1))
    ax.add_collection(lc)
    cb = fig.colorbar(lc, ax=ax, shrink=0.8)
    cb.set_label("break order")
    _frame_axes(ax, net.box)
    ax.set_title(f"{_title_label(result)}\npost-mortem: {int(broken.sum())} broken bonds at rest positions",
                 fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


# ---------------------------------------------------------------- movie


def movie_steps(result: RunResult, frames: int | None = 100) -> np.ndarray:
    """The step records a movie shows: the first step and every step whose
    avalanche broke bonds, thinned evenly (first and last kept) to at most
    ``frames`` when ``frames`` is given."""
    n_broken = np.asarray(result.steps["n_broken"], dtype=np.int64)
    if n_broken.size == 0:
        raise ValueError(f"the run has no step records (status {result.status}): nothing to show")
    changed = np.flatnonzero(np.diff(n_broken, prepend=0) > 0)
    steps = np.union1d([0], changed)
    if frames is not None:
        if frames < 1:
            raise ValueError(f"frames must be >= 1 (got {frames})")
        if steps.size > frames:
            steps = steps[np.unique(np.round(np.linspace(0, steps.size - 1, frames)).astype(np.int64))]
    return steps


def save_movie(result: RunResult, path, *, frames: int | None = 100, fps: float = 4.0, geometry: str = "peak",
               dpi: int = 100) -> Path:
    """Write a movie of the run to ``path``: GIF (``.gif``, matplotlib's
    PillowWriter, always available) or MP4 (``.mp4``, FFMpegWriter; raises
    RuntimeError when ffmpeg is not installed).  Returns the path.

    One frame per step record whose avalanche broke bonds, plus the first
    step (:func:`movie_steps`; at most ``frames`` of them, evenly thinned;
    ``None``: all).  A run file keeps node positions only at rest, at the
    peak and at the end, so no frame can show the geometry of its step:
    every frame draws the network on one recorded state's positions
    (``geometry``: "peak", the default, "final" or "initial"), with the
    bonds intact after that step's avalanche (from the break records) in
    grey, uniform width (their stretch at the step is not known), the bonds
    broken before as blue stubs (:func:`broken_stubs`) and those broken in
    the step's avalanche as red stubs.  Beside it, the run's stress-strain
    curve with the step marked.  The title of each frame says so."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.collections import LineCollection

    path = Path(path)
    kind = path.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise ValueError(f"movie format from the suffix: .gif or .mp4 (got {path.name!r})")
    if geometry not in STATES:
        raise ValueError(f"geometry must be one of {', '.join(STATES)} (got {geometry!r})")
    if kind == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise RuntimeError("writing MP4 needs ffmpeg, which is not installed; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        writer = animation.PillowWriter(fps=fps)
    steps = movie_steps(result, frames)
    net = result.network
    st = network_state(result, geometry)
    pos, box = st.positions, st.box
    shear = _is_shear(result)
    bonds_broken = np.asarray(result.breaks["bond"], dtype=np.int64)
    n_broken = np.asarray(result.steps["n_broken"], dtype=np.int64)
    eps, sig = result.curve
    scale = bond_scale(result)
    all_seg, _ = _segments(pos, box, net, np.ones(net.N_in, bool))
    all_stubs = broken_stubs(net, pos, box, np.ones(net.N_in, bool))

    fig, (ax, bx) = plt.subplots(ncols=2, figsize=(10, 5.6), width_ratios=(1.15, 1), layout="constrained")
    intact_lc = LineCollection([], linewidths=max(scale.width_min, 0.6), colors="0.6", capstyle="round")
    old_lc = LineCollection([], linewidths=1.8, colors=BROKEN_COLOUR, capstyle="round")
    new_lc = LineCollection([], linewidths=2.4, colors=NEW_BROKEN_COLOUR, capstyle="round")
    for c, gid in ((intact_lc, "intact"), (old_lc, "broken"), (new_lc, "new broken")):
        c.set_gid(gid)
        ax.add_collection(c)
    _frame_axes(ax, box)
    bx.plot(eps, sig, "-", color="C0", lw=1.0)
    marker, = bx.plot([], [], "o", color=NEW_BROKEN_COLOUR, ms=7)
    vline = bx.axvline(0.0, color="0.5", lw=0.8, ls=":")
    bx.set_xlabel(lab.SHEAR_STRAIN if shear else lab.STRAIN)
    bx.set_ylabel(lab.SHEAR_STRESS if shear else lab.STRESS)
    strain_sym, stress_sym = lab.strain_symbol(shear), lab.stress_symbol(shear)
    bx.set_title("the run's stress-strain curve; the step shown in red", fontsize=8)
    fig.suptitle(f"{_title_label(result)}\nbonds intact after each step (grey), broken before it (blue stubs) and in "
                 f"its avalanche (red), drawn on the {geometry} positions ({strain_sym} = {st.strain:.4g}):\n"
                 "the run file keeps node positions only at rest, at the peak and at the end", fontsize=8)
    title = ax.set_title("", fontsize=9)

    def draw(k: int):
        nb, before = int(n_broken[k]), int(n_broken[k - 1]) if k > 0 else 0
        intact = np.ones(net.N_in, bool)
        intact[bonds_broken[:nb]] = False
        intact_lc.set_segments(all_seg[intact])
        old = np.zeros(net.N_in, bool)
        old[bonds_broken[:before]] = True
        new = ~intact & ~old
        stub = lambda m: all_stubs[np.repeat(m, 2)]  # noqa: E731
        old_lc.set_segments(stub(old))
        new_lc.set_segments(stub(new))
        marker.set_data([eps[k]], [sig[k]])
        vline.set_xdata([eps[k], eps[k]])
        title.set_text(f"step {k + 1} of {n_broken.size}: {strain_sym} = {eps[k]:.4g}, {stress_sym} = {sig[k]:.3g}\n"
                       f"{nb} bonds broken, {nb - before} in this step's avalanche")

    with atomic_path(path) as tmp:
        try:
            with writer.saving(fig, str(tmp), dpi):
                for k in steps:
                    draw(int(k))
                    writer.grab_frame()
        finally:
            plt.close(fig)
    return path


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
