"""Newton vs FIRE for the relaxation after a strain increment (issue 16).

    python benchmarks/newton.py                 # L = 64, 128, 256; p = 0.65, 0.8; F_RMS = 1e-5, 1e-8
    python benchmarks/newton.py --sizes 512 --occupations 0.65
    python benchmarks/newton.py --quick         # L = 32, 64 (smoke test)

For each (L, p, F_RMS): a triangular network (seed 1, lambda = 0.03,
uniaxial, periodic) is strained to eps0 = 0.01 and relaxed with FIRE to
F_RMS; then ``--steps`` strain increments of 1e-3 follow as the protocol
makes them (affine map plus the secant predictor's last non-affine
displacement).  Each increment is relaxed from the same start, in the same
process, by

- FIRE as the protocol runs it (dt0 = 0.04, dt_max = 0.4);
- FIRE started at dt0 = dt_max = 0.4 (the "start near dt_max" idea; not a default);
- Newton (netfrac.minimize.newton: exact Hessian, SuperLU, LM shift, line search),

and the chain continues from FIRE's relaxed state.  Printed per strain
step (mean over the steps): seconds, FIRE iterations, Newton steps
(= factorizations = solves) and FIRE-fallback iterations, and the ratio
FIRE seconds / Newton seconds.  No bond is broken.  Seconds are wall time
on whatever machine runs it (shared machines are noisy: compare columns
of one row, not rows of different runs).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from netfrac.minimize import FireOptions, newton
from netfrac.minimize.fire import Workspace, relax as fire_relax
from netfrac.network import NetworkSpec, build_network
from netfrac.protocol.loading import make_loading


def one(L, p, f_rms, steps, eps0=0.01, d_eps=1e-3):
    net = build_network(NetworkSpec(size=L, occupation=p, seed=1))
    intact = np.ones(net.N_in, bool)
    load = make_loading("uniaxial", net)
    pos = net.positions.copy()
    box = net.box.copy()
    opts = FireOptions(f_rms=f_rms, max_iter=10_000_000)
    fast = FireOptions(f_rms=f_rms, max_iter=10_000_000, dt0=0.4, dt_max=0.4)
    ws = Workspace(net)
    nws = newton.NewtonWorkspace(net)
    load.apply(pos, box, eps0)
    fire_relax(pos, box, net, intact, opts, ws)
    # one increment to seed the secant predictor
    strain = eps0
    affine = pos.copy()
    load.apply(affine, box, strain + d_eps)
    start_pos = affine.copy()
    fire_relax(start_pos, box, net, intact, opts, ws)
    secant = start_pos - affine
    pos = start_pos
    strain += d_eps
    rows = {"fire": [], "fire_fast": [], "newton": []}
    for _ in range(steps):
        strain += d_eps
        load.apply(pos, box, strain)
        affine = pos.copy()
        start = pos + secant
        a = start.copy()
        t = time.perf_counter()
        r = fire_relax(a, box, net, intact, opts, ws)
        rows["fire"].append((time.perf_counter() - t, r.iterations, r.converged))
        b = start.copy()
        t = time.perf_counter()
        r = fire_relax(b, box, net, intact, fast, ws)
        rows["fire_fast"].append((time.perf_counter() - t, r.iterations, r.converged))
        c = start.copy()
        s0 = newton.NewtonStats(**vars(nws.stats))
        t = time.perf_counter()
        r = newton.relax(c, box, net, intact, opts, nws)
        s1 = nws.stats
        rows["newton"].append((time.perf_counter() - t, s1.factorizations - s0.factorizations,
                               s1.solves - s0.solves, s1.fire_iterations - s0.fire_iterations, r.converged,
                               s1.seconds_factorizing - s0.seconds_factorizing))
        secant = a - affine
        pos = a
    return net, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256])
    ap.add_argument("--occupations", type=float, nargs="+", default=[0.65, 0.8])
    ap.add_argument("--tolerances", type=float, nargs="+", default=[1e-5, 1e-8])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.sizes, a.steps = [32, 64], 2
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}; seconds are wall time per strain step (mean of {a.steps})")
    head = (f"{'L':>5} {'p':>5} {'F_RMS':>7} | {'FIRE s':>8} {'its':>7} | {'FIRE dt0=0.4 s':>14} {'its':>7} | "
            f"{'Newton s':>8} {'fact':>5} {'solves':>6} {'fallback its':>12} {'fact s':>7} | {'FIRE/Newton':>11}")
    print(head)
    print("-" * len(head), flush=True)
    for L in a.sizes:
        for p in a.occupations:
            for tol in a.tolerances:
                net, rows = one(L, p, tol, a.steps)
                m = lambda key, k: float(np.mean([row[k] for row in rows[key]]))  # noqa: E731
                ok = all(row[-1] if key != "newton" else row[4] for key in rows for row in rows[key])
                print(f"{L:>5} {p:>5} {tol:>7.0e} | {m('fire', 0):>8.3f} {m('fire', 1):>7.0f} | "
                      f"{m('fire_fast', 0):>14.3f} {m('fire_fast', 1):>7.0f} | {m('newton', 0):>8.3f} "
                      f"{m('newton', 1):>5.1f} {m('newton', 2):>6.1f} {m('newton', 3):>12.0f} {m('newton', 5):>7.3f} | "
                      f"{m('fire', 0) / m('newton', 0):>11.2f}" + ("" if ok else "  (NOT CONVERGED)"), flush=True)


if __name__ == "__main__":
    main()
