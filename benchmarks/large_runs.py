"""Whole-run cost at large L, estimated from measured per-event costs.

    python benchmarks/large_runs.py                 # L = 128, 512, 1024
    python benchmarks/large_runs.py --sizes 1024 2048

A whole run to failure at L = 1024 takes many hours, so it is not run here.
Instead, for each L this script measures on one network (triangular,
p = 0.65, seed 1, F_RMS = 1e-5 with the paper's RMS and max criterion):

- a strain-step relaxation: from a relaxed state at 2 % strain, three
  steps of 1e-3 (the first from the affine map, the next two from the
  secant predictor, as the protocol does), median time and iterations;
- a relaxation after a break (the most stretched bond removed) with global
  FIRE, and with the active region (``active_radius`` 16, the protocol's
  option), medians over a few successive breaks;

and multiplies them by the event counts of a run at that L, extrapolated by
power laws in L from the measured ensemble means of the `fig2` validation
campaign (p = 0.65, lambda = 0.03, L = 32-128, docs/validation/fig2): the
number of breaks N_f and the number of other relaxations (strain steps and
rejected refinement tries).  At the smallest size the estimate can be set
against the campaign's measured mean wall time.  The estimate assumes that
the per-event costs at 2 % strain stand for a whole run (later events start
from damaged networks and avalanches; at L = 128 the check is the measured
run time).  A second estimate of the global-FIRE run multiplies the
campaign's FIRE iterations per run (fitted the same way) by the measured
cost of one iteration at L.  Prints a table and writes benchmarks/results/large_runs.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from netfrac.mechanics import max_ratio
from netfrac.minimize import FireOptions, relax
from netfrac.minimize.active import ActiveRegion, ActiveRegionOptions
from netfrac.minimize.fire import Workspace
from netfrac.network import NetworkSpec, build_network
from netfrac.protocol.loading import make_loading

ROOT = Path(__file__).resolve().parents[1]
FIG2 = ROOT / "docs" / "validation" / "fig2" / "runs.parquet"


def event_counts(min_L=32):
    """Power-law fits (in L) of the ensemble means of N_f and of the other
    relaxations at p = 0.65 from the fig2 campaign; returns the two fits
    (prefactor, exponent) and the measured mean wall time per L."""
    t = pq.read_table(FIG2).to_pydict()
    L = np.asarray(t["L"])
    p = np.asarray(t["p"])
    ok = (p == 0.65) & (np.asarray(t["status"]) == "completed") & (L >= min_L)
    sizes = np.unique(L[ok])
    mean = {k: np.array([np.mean(np.asarray(t[k])[ok & (L == s)]) for s in sizes])
            for k in ("N_f", "relaxations", "wall_seconds", "iterations")}
    other = mean["relaxations"] - mean["N_f"]
    fit = {}
    for name, y in (("N_f", mean["N_f"]), ("other", other), ("iterations", mean["iterations"])):
        slope, icpt = np.polyfit(np.log(sizes), np.log(y), 1)
        fit[name] = (float(np.exp(icpt)), float(slope))
    measured = {int(s): float(w) for s, w in zip(sizes, mean["wall_seconds"])}
    return fit, measured


def per_event(L, n_breaks_global=2, n_breaks_active=6, eps0=0.02, d_eps=1e-3):
    net = build_network(NetworkSpec(size=L, occupation=0.65, seed=1))
    loading = make_loading("uniaxial", net)
    fire = FireOptions()
    ws = Workspace(net)
    intact = np.ones(net.N_in, bool)
    pos = net.positions.copy()
    box = net.box.copy()
    loading.apply(pos, box, eps0)
    t = time.perf_counter()
    first = relax(pos, box, net, intact, fire, ws)
    t_first = time.perf_counter() - t
    # strain steps: affine start, then the secant predictor
    steps = []
    secant = None
    strain = eps0
    for _ in range(3):
        strain += d_eps
        loading.apply(pos, box, strain)
        affine = pos.copy()
        if secant is not None:
            pos += secant
        t = time.perf_counter()
        res = relax(pos, box, net, intact, fire, ws)
        steps.append((time.perf_counter() - t, res.iterations))
        secant = pos - affine
    # breaks: global FIRE first, then the active region from where it is
    breaks = {"global": [], "active R=16": []}
    region = ActiveRegion(net, ActiveRegionOptions(radius=16), ws)
    for kind, n in (("global", n_breaks_global), ("active R=16", n_breaks_active)):
        for _ in range(n):
            b, _, _ = max_ratio(pos, box, net, intact)
            intact[b] = False
            t = time.perf_counter()
            if kind == "global":
                res = relax(pos, box, net, intact, fire, ws)
            else:
                res = region.relax(pos, box, intact, b, fire)
            breaks[kind].append((time.perf_counter() - t, res.iterations))
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    return {
        "L": L, "bonds": int(net.N_in),
        "first_relax_seconds": t_first, "first_relax_iterations": first.iterations,
        "step_seconds": med(steps, 0), "step_iterations": med(steps, 1),
        "break_global_seconds": med(breaks["global"], 0), "break_global_iterations": med(breaks["global"], 1),
        "break_active_seconds": med(breaks["active R=16"], 0),
        "break_active_iterations": med(breaks["active R=16"], 1),
        "active_accepted": region.stats.relaxations - region.stats.global_fallbacks,
        "active_tried": region.stats.relaxations,
        "ns_per_bond_iteration": 1e9 * med(steps, 0) / max(med(steps, 1), 1) / net.N_in,
        "each": {"steps": steps, **breaks},
    }


def hours(s):
    return f"{s / 3600:.2f} h" if s >= 3600 else f"{s / 60:.1f} min" if s >= 60 else f"{s:.1f} s"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 512, 1024])
    args = ap.parse_args()
    fit, measured = event_counts()
    (a_nf, b_nf), (a_o, b_o), (a_i, b_i) = fit["N_f"], fit["other"], fit["iterations"]
    print(f"event counts (fig2, p = 0.65, L = 32-128): N_f = {a_nf:.3g} L^{b_nf:.2f}, "
          f"other relaxations = {a_o:.3g} L^{b_o:.2f}, FIRE iterations per run = {a_i:.3g} L^{b_i:.2f}")
    rows = []
    for L in args.sizes:
        r = per_event(L)
        n_f = a_nf * L ** b_nf
        n_o = a_o * L ** b_o
        r["N_f_estimate"] = n_f
        r["other_relaxations_estimate"] = n_o
        r["run_global_seconds"] = n_f * r["break_global_seconds"] + n_o * r["step_seconds"]
        r["run_active_seconds"] = n_f * r["break_active_seconds"] + n_o * r["step_seconds"]
        # second estimate: the whole run's iteration count (global FIRE) at the measured cost per iteration
        r["iterations_estimate"] = a_i * L ** b_i
        r["run_global_iteration_fit_seconds"] = r["iterations_estimate"] * r["ns_per_bond_iteration"] * 1e-9 * r["bonds"]
        r["measured_mean_run_seconds"] = measured.get(L)
        rows.append(r)
        print(f"L={L}: {r['bonds']} bonds; step {r['step_seconds']:.3g} s ({r['step_iterations']} it, "
              f"{r['ns_per_bond_iteration']:.1f} ns/bond/it); break global {r['break_global_seconds']:.3g} s "
              f"({r['break_global_iterations']} it), active {r['break_active_seconds']:.3g} s "
              f"({r['active_accepted']}/{r['active_tried']} accepted)", flush=True)
    print()
    head = ("L", "bonds", "N_f (est.)", "other relax. (est.)", "s per step", "s per break, global",
            "s per break, active", "run, global", "run, active", "run, global (iteration fit)", "measured run")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        m = r["measured_mean_run_seconds"]
        print(f"| {r['L']} | {r['bonds']} | {r['N_f_estimate']:.0f} | {r['other_relaxations_estimate']:.0f} | "
              f"{r['step_seconds']:.3g} | {r['break_global_seconds']:.3g} | {r['break_active_seconds']:.3g} | "
              f"{hours(r['run_global_seconds'])} | {hours(r['run_active_seconds'])} | "
              f"{hours(r['run_global_iteration_fit_seconds'])} | {hours(m) if m else ''} |")
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "large_runs.json").write_text(json.dumps({"fit": fit, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
