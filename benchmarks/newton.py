"""Newton vs FIRE for the relaxation after a strain increment and after a break (issue 16).

    python benchmarks/newton.py                       # L = 64, 128, 256; p = 0.65, 0.8; F_RMS = 1e-5, 1e-8
    python benchmarks/newton.py --sizes 512 1024 --steps 1
    python benchmarks/newton.py --sizes 256 --occupations 0.8 --tolerances 1e-5 1e-6 1e-7 1e-8
    python benchmarks/newton.py --quick               # L = 32, 64 (smoke test)
    python benchmarks/newton.py --superlu             # also Newton on SciPy's SuperLU

For each (L, p, F_RMS): a triangular network (seed 1, lambda = 0.03,
uniaxial, periodic) is strained to eps0 = 0.01 and relaxed with FIRE to
F_RMS; then ``--steps`` strain increments of 1e-3 follow as the protocol
makes them (affine map plus the secant predictor's last non-affine
displacement).  Each increment is relaxed from the same start, in the same
process, by

- FIRE as the protocol runs it;
- Newton (``strain_minimizer="newton"``: exact Hessian, CHOLMOD, LM shift,
  line search, FIRE finishing after 60 steps);
- polish (``strain_minimizer="polish"``: FIRE to 1e-5, then at most 8
  Newton steps; only where F_RMS < 1e-5, where it differs from FIRE);
- with ``--superlu``, Newton on SuperLU;

and the chain continues from FIRE's relaxed state.  Then one break: the
bond with the largest ratio is removed at the last state and the network
relaxed globally by FIRE and by Newton.

Printed per event (mean over the strain steps): seconds, FIRE iterations,
factorizations (failed ones, where the shift had to rise, after a '+'),
FIRE-fallback iterations, and the ratio of FIRE's seconds to each.  Seconds
are wall time on whatever machine runs it; compare columns of one row (one
process, same start), not rows of different runs.  Rows are printed as they
finish.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from netfrac.mechanics import max_ratio
from netfrac.minimize import FireOptions, newton
from netfrac.minimize.fire import Workspace, relax as fire_relax
from netfrac.network import NetworkSpec, build_network
from netfrac.protocol.loading import make_loading


def _newton_row(fn, pos, box, net, intact, opts, nws):
    s0 = newton.NewtonStats(**vars(nws.stats))
    t = time.perf_counter()
    r = fn(pos, box, net, intact, opts, nws)
    dt = time.perf_counter() - t
    s1 = nws.stats
    return dict(s=dt, its=r.iterations, fact=s1.factorizations - s0.factorizations,
                failed=s1.failed_factorizations - s0.failed_factorizations,
                fallback=s1.fire_iterations - s0.fire_iterations, ok=r.converged,
                fact_s=s1.seconds_factorizing - s0.seconds_factorizing)


def _fire_row(pos, box, net, intact, opts, ws):
    t = time.perf_counter()
    r = fire_relax(pos, box, net, intact, opts, ws)
    return dict(s=time.perf_counter() - t, its=r.iterations, fact=0, failed=0, fallback=0, ok=r.converged,
                fact_s=0.0)


def one(L, p, f_rms, steps, superlu, eps0=0.01, d_eps=1e-3):
    net = build_network(NetworkSpec(size=L, occupation=p, seed=1))
    intact = np.ones(net.N_in, bool)
    load = make_loading("uniaxial", net)
    pos = net.positions.copy()
    box = net.box.copy()
    opts = FireOptions(f_rms=f_rms, max_iter=10_000_000)
    ws = Workspace(net)
    solvers = {"newton": newton.NewtonWorkspace(net, workspace=ws)}
    t = time.perf_counter()
    solvers["newton"].solver  # symbolic analysis, once per network
    symbolic = time.perf_counter() - t
    if f_rms < newton.POLISH_FROM:
        solvers["polish"] = newton.NewtonWorkspace(net, workspace=ws)
    if superlu:
        solvers["superlu"] = newton.NewtonWorkspace(net, workspace=ws, solver="superlu")
    load.apply(pos, box, eps0)
    fire_relax(pos, box, net, intact, opts, ws)
    strain = eps0 + d_eps
    affine = pos.copy()
    load.apply(affine, box, strain)
    pos = affine.copy()
    fire_relax(pos, box, net, intact, opts, ws)
    secant = pos - affine
    rows = {"fire": [], **{k: [] for k in solvers}}
    for _ in range(steps):
        strain += d_eps
        load.apply(pos, box, strain)
        affine = pos.copy()
        start = pos + secant
        a = start.copy()
        rows["fire"].append(_fire_row(a, box, net, intact, opts, ws))
        for key, nws in solvers.items():
            fn = newton.fire_then_newton if key == "polish" else newton.relax
            rows[key].append(_newton_row(fn, start.copy(), box, net, intact, opts, nws))
        secant = a - affine
        pos = a
    # one break, relaxed globally
    best, _, _ = max_ratio(pos, box, net, intact)
    intact[best] = False
    brk = {"fire": _fire_row(pos.copy(), box, net, intact, opts, ws),
           "newton": _newton_row(newton.relax, pos.copy(), box, net, intact, opts, solvers["newton"])}
    return rows, brk, symbolic


def _fmt(row, fire_s):
    f = f"{row['fact']:.1f}" + (f"+{row['failed']:.1f}" if row["failed"] else "")
    return (f"{row['s']:>8.3f} {f:>9} {row['fallback']:>6.0f} {fire_s / row['s']:>6.2f}"
            + ("" if row["ok"] else " NC"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256])
    ap.add_argument("--occupations", type=float, nargs="+", default=[0.65, 0.8])
    ap.add_argument("--tolerances", type=float, nargs="+", default=[1e-5, 1e-8])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--superlu", action="store_true")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.sizes, a.steps = [32, 64], 2
    print(f"# python benchmarks/newton.py  ({time.strftime('%Y-%m-%d')}; {platform.node()}, "
          f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})")
    print(f"# strain events: mean of {a.steps} steps; 'fact' = factorizations (+ failed), 'fb' = FIRE-fallback "
          "iterations, 'x' = FIRE seconds / this one's; NC = not converged; sym = symbolic analysis s (once)")
    cols = ["newton", "polish"] + (["superlu"] if a.superlu else [])
    head = (f"{'L':>5} {'p':>5} {'F_RMS':>7} {'sym':>5} | {'FIRE s':>8} {'its':>7} | "
            + " | ".join(f"{c + ' s':>8} {'fact':>9} {'fb':>6} {'x':>6}" for c in cols)
            + f" || break: {'FIRE s':>7} {'its':>6} | {'Newton s':>8} {'fact':>9} {'fb':>6} {'x':>6}")
    print(head)
    print("-" * len(head), flush=True)
    for L in a.sizes:
        for p in a.occupations:
            for tol in a.tolerances:
                rows, brk, sym = one(L, p, tol, a.steps, a.superlu)
                mean = {k: {f: float(np.mean([r[f] for r in v])) for f in v[0]} for k, v in rows.items() if v}
                for k, v in rows.items():
                    if v:
                        mean[k]["ok"] = all(r["ok"] for r in v)
                fs = mean["fire"]["s"]
                parts = [_fmt(mean[c], fs) if c in mean else f"{'-':>8} {'':>9} {'':>6} {'':>6}" for c in cols]
                print(f"{L:>5} {p:>5} {tol:>7.0e} {sym:>5.2f} | {fs:>8.3f} {mean['fire']['its']:>7.0f} | "
                      + " | ".join(parts)
                      + f" || break: {brk['fire']['s']:>7.3f} {brk['fire']['its']:>6.0f} | "
                      + _fmt(brk["newton"], brk["fire"]["s"]), flush=True)


if __name__ == "__main__":
    main()
