"""The paper's figure types from a campaign's ensemble statistics (docs/model.md §8).

Each function returns a matplotlib Figure (Agg backend) and saves it when
given a path (PNG or PDF by suffix).  Artists carry a ``gid`` so callers can
tell them apart: ``"data"`` for the line of each curve of ensemble means
(drawn with error bars), ``"runs"`` for single-run values, ``"fit"`` for
fitted curves and ``"extremum"`` for the marked L*.  A figure that the data
cannot support raises :class:`NotDrawable` with the reason ("only one L").
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from . import labels as lab
from .avalanches import SizeDistribution
from .ensemble import THRESHOLD_COLUMNS, EnsembleStats, Series, describe, mean_threshold, varying
from .plots import _figure, save_figure
from .scaling import Collapse, Comparison, Extremum, Fit, FractalDimension


class NotDrawable(ValueError):
    """The data cannot support a figure; the message says why."""


def _log_ticks(ax, *, xs=None, ys=None):
    """Readable ticks on logarithmic axes spanning little range: the data's
    x values as x ticks (up to eight), plain numbers instead of powers."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    plain = FuncFormatter(lambda v, _: f"{v:.3g}")
    if xs is not None and ax.get_xscale() == "log":
        v = np.unique(np.asarray(xs, dtype=np.float64))
        v = v[np.isfinite(v) & (v > 0)]
        if 0 < v.size <= 8:
            ax.xaxis.set_major_locator(FixedLocator(v))
            ax.xaxis.set_major_formatter(plain)
            ax.xaxis.set_minor_formatter(NullFormatter())
    if ys is not None and ax.get_yscale() == "log":
        v = np.asarray(ys, dtype=np.float64)
        v = v[np.isfinite(v) & (v > 0)]
        if v.size and v.max() / v.min() < 30:
            ax.yaxis.set_major_formatter(plain)
            ax.yaxis.set_minor_formatter(plain if v.max() / v.min() < 4 else NullFormatter())


def _maybe_save(fig, path):
    if path is not None:
        save_figure(fig, path)
    return fig


def _curve_labels(params_list: Sequence[dict], *, drop: Sequence[str] = ()) -> list[str]:
    vary = [c for c in varying(params_list) if c not in drop]
    if len(params_list) == 1:
        return ["mean over configurations"]
    if not vary:
        return [describe(p, only=[c for c in p if c not in drop and c not in ("dilution",)]) for p in params_list]
    return [describe(p, only=vary + (list(THRESHOLD_COLUMNS) if "lambda" in vary else [])) for p in params_list]


def _errorbar(ax, x, y, err, *, label, color=None, marker="s", gid="data", **kw):
    err = np.where(np.isfinite(err), err, 0.0) if err is not None else None
    c = ax.errorbar(x, y, yerr=err, fmt=f"{marker}-", ms=4, lw=1.2, capsize=0, label=label, color=color, **kw)
    c.lines[0].set_gid(gid)
    return c


def _errors(s: Series, errors: str):
    if errors not in ("std", "sem", "none"):
        raise ValueError(f"errors must be std, sem or none (got {errors!r})")
    return None if errors == "none" else (s.std if errors == "std" else s.sem)


def default_size(stats: EnsembleStats, observable: str, *, along: str = "p") -> float:
    """The largest L at which some curve of ``observable`` against
    ``along`` has two or more points; raises :class:`NotDrawable` if none."""
    best = None
    for s in stats.series(observable, along=along, min_points=2):
        L = s.params.get("L")
        if L is not None and (best is None or L > best):
            best = L
    if best is None:
        if not stats.series(observable, along=along):
            raise NotDrawable(f"no run that reached failure has {observable}")
        values = np.unique(stats.keys[along]) if along in stats.keys else []
        raise NotDrawable(f"only one {along} ({', '.join(f'{v:g}' for v in values)}) with data for {observable}")
    return float(best)


def plot_against_p(stats: EnsembleStats, observable: str, *, L: float | None = None, errors: str = "std",
                   path=None):
    """Observable against bond occupation p, one curve per threshold
    distribution (and per any other parameter that varies), at one L
    (default: the largest L with two or more p).  Error bars: standard
    deviation over configurations (the paper's), or "sem".  The paper's
    Fig. 1 and S2 (n_f, hidden length, W_f, sigma_c, eps_p, Delta sigma_max
    against p for several lambda)."""
    if L is None:
        L = default_size(stats, observable, along="p")
    series = [s for s in stats.series(observable, along="p") if math.isclose(s.params["L"], L)]
    if not series:
        raise NotDrawable(f"no data for {observable} at L = {L:g}")
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    names = _curve_labels([s.params for s in series], drop=("L",))
    for s, name in zip(series, names):
        _errorbar(ax, s.x, s.mean, _errors(s, errors), label=name)
    ax.set_xlabel(lab.axis_label("p"))
    ax.set_ylabel(lab.axis_label(observable, stats.stress_convention))
    ax.set_title(f"L = {L:g}; mean ± {errors} over configurations", fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    return _maybe_save(fig, path)


def fit_label(fit: Fit) -> str:
    """A legend entry for a fit with its parameters and errors."""
    parts = [f"{n} = {v:.3g} ± {e:.2g}" for n, v, e in zip(fit.names, fit.values, fit.errors)]
    return f"{fit.formula}: " + ", ".join(parts) + (f", χ²/dof = {fit.reduced_chi2:.2g}" if fit.dof > 0 else "")


def plot_scaling(series: Sequence[Series], *, fits: Sequence[dict | None] | None = None,
                 extrema: Sequence[Extremum | None] | None = None, x: Sequence[np.ndarray] | None = None,
                 xlabel: str | None = None, errors: str = "sem", show_runs: bool = True, logx: bool = True,
                 logy: bool = True, title: str | None = None, path=None):
    """Size scaling of one observable: single-run values (small black
    circles), ensemble means with error bars (squares, one curve per
    series), and each series' fitted curves (``fits[k]`` maps a name to a
    :class:`Fit`) and extremum L* (``extrema[k]``), as in the paper's
    Fig. 2a, 2d, 3a and S3.  ``x`` replaces the series' L (e.g. mean N_in for
    N_f ~ N_in^(d_f/2))."""
    if not series:
        raise NotDrawable("no series to draw")
    observable = series[0].observable
    fig, ax = _figure(figsize=(6.4, 4.6), constrained_layout=True)
    names = _curve_labels([s.params for s in series])
    import matplotlib.pyplot as plt

    colors = plt.cm.tab10(np.arange(len(series)) % 10)
    runs_labelled = False
    for k, (s, name) in enumerate(zip(series, names)):
        xs = np.asarray(x[k]) if x is not None else s.x
        if show_runs:
            px = np.concatenate([np.full(v.size, xv) for xv, v in zip(xs, s.samples)])
            py = np.concatenate(s.samples)
            if logy:
                keep = py > 0
                px, py = px[keep], py[keep]
            ln, = ax.plot(px, py, "o", ms=2.5, mfc="none", color="0.25", alpha=0.5,
                          label=None if runs_labelled else "single runs")
            ln.set_gid("runs")
            runs_labelled = True
        _errorbar(ax, xs, s.mean, _errors(s, errors), label=name, color=colors[k])
        styles = iter(["--", ":", "-.", "-"])
        for fit in (fits[k] or {}).values() if fits is not None else ():
            grid = np.geomspace(xs.min(), xs.max(), 200) if logx else np.linspace(xs.min(), xs.max(), 200)
            ln, = ax.plot(grid, fit.predict(grid), next(styles), lw=1.2, color=colors[k], label=fit_label(fit))
            ln.set_gid("fit")
        if extrema is not None and extrema[k] is not None:
            e = extrema[k]
            gx, gy = e.curve()
            ln, = ax.plot(gx, gy, "--", lw=1.2, color=colors[k], label=f"quadratic in ln L, χ²/dof = "
                          f"{e.fit.reduced_chi2:.2g}" if e.fit.dof > 0 else "quadratic in ln L")
            ln.set_gid("fit")
            ln, = ax.plot([e.L_star], [e.value], "*", ms=12, color=colors[k],
                          label=f"L* = {e.L_star:.3g} [{e.low:.3g}, {e.high:.3g}] ({e.kind})")
            ln.set_gid("extremum")
            ax.hlines(e.value, e.low, e.high, colors=[colors[k]], lw=2, alpha=0.6)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    all_x = np.concatenate([np.asarray(x[k]) if x is not None else s.x for k, s in enumerate(series)])
    _log_ticks(ax, xs=all_x, ys=np.concatenate([np.concatenate(s.samples) if show_runs else s.mean for s in series]))
    ax.set_xlabel(xlabel or lab.axis_label(series[0].along))
    ax.set_ylabel(lab.axis_label(observable, series[0].stress_convention))
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6.5, frameon=False)
    return _maybe_save(fig, path)


def plot_strength_fits(series: Series, comparison: Comparison, *, title: str | None = None, path=None):
    """sigma_c(L) of one parameter set with the three forms (logarithmic,
    Duxbury-Leath-Beale, power law with offset) on log-log axes and the
    preferred one named in the title (the paper's Fig. S3d)."""
    title = (f"{title or describe(series.params)}\npreferred by {comparison.criterion.upper()}: "
             f"{comparison.fits[comparison.preferred].formula}")
    return plot_scaling([series], fits=[comparison.fits], title=title, path=path)


def plot_fractal_dimension(estimates: Sequence[tuple[dict, FractalDimension]], *, against: str = "p", path=None):
    """d_f against p (one curve per threshold distribution) or against
    <lambda> (one curve per p), with the fit's standard errors (the paper's
    Fig. 2b).  ``estimates`` pairs each parameter set (without L) with its
    d_f."""
    if against not in ("p", "lambda"):
        raise ValueError(f"against must be 'p' or 'lambda' (got {against!r})")
    if not estimates:
        raise NotDrawable("no d_f estimate (needs two or more L per parameter set)")
    curves: dict[tuple, list] = {}
    for params, est in estimates:
        if against == "p":
            key_cols = [c for c in params if c not in ("p", "L")]
            xv = params["p"]
        else:
            key_cols = [c for c in params if c not in THRESHOLD_COLUMNS and c != "L"]
            xv = mean_threshold(params)
        key = tuple(str(params[c]) for c in key_cols)
        curves.setdefault(key, []).append((xv, est, params))
    if max(len(v) for v in curves.values()) < 2:
        raise NotDrawable(f"only one {'p' if against == 'p' else 'λ'} per curve")
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    params_list = [v[0][2] for v in curves.values()]
    names = _curve_labels(params_list, drop=("p",) if against == "p" else THRESHOLD_COLUMNS)
    for (key, pts), name in zip(curves.items(), names):
        pts.sort(key=lambda t: t[0])
        xs = np.array([t[0] for t in pts])
        ys = np.array([t[1].d_f for t in pts])
        es = np.array([t[1].error for t in pts])
        _errorbar(ax, xs, ys, es, label=name, marker="o")
    ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
    ax.axhline(2.0, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel(lab.axis_label("p") if against == "p" else r"threshold $\langle\lambda\rangle$")
    ax.set_ylabel(lab.axis_label("d_f"))
    ax.set_title(f"d_f from N_f ~ {estimates[0][1].against}^" + ("d_f" if estimates[0][1].against == "L" else "(d_f/2)"),
                 fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    return _maybe_save(fig, path)


def plot_collapse(collapse: Collapse, *, parameter: Sequence[float] | None = None, parameter_label: str = r"$\lambda$",
                  path=None):
    """The collapse of Delta sigma_max(L) (the paper's Fig. 3e and S5):
    (a) the rescaled curves beta Delta sigma_max against alpha L, one per
    input curve; (b) alpha and beta against ``parameter`` (e.g. lambda) if
    given."""
    fig, axes = _figure(ncols=2 if parameter is not None else 1, figsize=(10 if parameter is not None else 6, 4.2),
                        constrained_layout=True)
    ax = axes[0] if parameter is not None else axes
    for k, c in enumerate(collapse.curves):
        xs, ys = collapse.rescaled(k)
        err = collapse.beta[k] * c.sigma if c.sigma is not None else None
        _errorbar(ax, xs, ys, err, label=f"{c.label}: α = {collapse.alpha[k]:.3g}, β = {collapse.beta[k]:.3g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"rescaled size $\alpha L$")
    ax.set_ylabel(r"rescaled abruptness $\beta\,\Delta\sigma_\mathrm{max}$")
    ax.set_title(f"collapse by minimum spread (spread {collapse.spread:.3g})", fontsize=9)
    ax.legend(fontsize=7, frameon=False)
    if parameter is not None:
        bx = axes[1]
        xs = np.asarray(parameter, dtype=np.float64)
        for values, errs, name in ((collapse.alpha, collapse.alpha_error, r"$\alpha$"),
                                   (collapse.beta, collapse.beta_error, r"$\beta$")):
            c = bx.errorbar(xs, values, yerr=np.where(np.isfinite(errs), errs, 0.0), fmt="o-", capsize=0, label=name)
            c.lines[0].set_gid("parameter")
        bx.set_xscale("log")
        bx.set_yscale("log")
        bx.set_xlabel(parameter_label)
        bx.set_ylabel(r"rescaling factors $\alpha$, $\beta$")
        bx.legend(fontsize=8, frameon=False)
    return _maybe_save(fig, path)


def plot_avalanche_sizes(distributions: dict, *, title: str | None = None, path=None):
    """P(s) of avalanche sizes on log-log axes, one curve per entry of
    ``distributions`` (label -> :class:`SizeDistribution`); empty bins are
    not drawn."""
    if not distributions:
        raise NotDrawable("no avalanches")
    fig, ax = _figure(figsize=(6, 4.2), constrained_layout=True)
    for name, d in distributions.items():
        if not isinstance(d, SizeDistribution):
            raise TypeError("distributions must map labels to SizeDistribution")
        keep = d.counts > 0
        ln, = ax.plot(d.centers[keep], d.density[keep], "o-", ms=4, lw=1.1, label=f"{name} ({d.n} avalanches)")
        ln.set_gid("data")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(lab.AVALANCHE_SIZE)
    ax.set_ylabel(lab.AVALANCHE_DENSITY)
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    return _maybe_save(fig, path)


def series_groups(series: Sequence[Series], vary: str) -> list[list[Series]]:
    """Groups of series that differ only in ``vary`` (the threshold columns
    count as one parameter, "lambda"); groups with one series are dropped."""
    cols = THRESHOLD_COLUMNS if vary == "lambda" else (vary,)
    groups: dict[tuple, list[Series]] = {}
    for s in series:
        key = tuple(str(v) for c, v in s.params.items() if c not in cols)
        groups.setdefault(key, []).append(s)
    return [g for g in groups.values() if len(g) > 1]
