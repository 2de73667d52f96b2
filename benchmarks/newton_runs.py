"""Whole runs with FIRE, Newton and polish strain steps, side by side (issue 16).

    python benchmarks/newton_runs.py                                  # L = 64, p = 0.8, F_RMS = 1e-5 and 1e-8
    python benchmarks/newton_runs.py --sizes 128 --tolerances 1e-8 --seeds 1
    python benchmarks/newton_runs.py --occupations 0.65 --minimizers fire newton

Each run (triangular, lambda = 0.03, uniaxial, periodic; campaign-style
seeds 1, 2, ...) is made once per strain minimizer in the same process, one
after the other; breaks are relaxed by FIRE in all of them.  Printed per
run: wall seconds, relaxations, iterations (FIRE iterations plus Newton
steps), N_f and sigma_c (the same network: equal where the minimizers find
the same states), and FIRE's seconds over each other's.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from netfrac.minimize import FireOptions
from netfrac.network import NetworkSpec, build_network
from netfrac.protocol import ProtocolOptions, ProtocolState
from netfrac.protocol.quasistatic import quasistatic
from netfrac.protocol.records import BreakRecord, EndRecord, StepRecord


def run(net, minimizer, f_rms):
    opts = ProtocolOptions(strain_minimizer=minimizer, fire=FireOptions(f_rms=f_rms))
    st = ProtocolState.at_rest(net)
    t = time.perf_counter()
    n_f, sigma_c, end = 0, 0.0, None
    for r in quasistatic(net, opts, st):
        if isinstance(r, BreakRecord):
            n_f += 1
        elif isinstance(r, StepRecord):
            sigma_c = max(sigma_c, r.stress_pre)
        elif isinstance(r, EndRecord):
            end = r.status
    return dict(s=time.perf_counter() - t, relaxations=st.relaxations, iterations=st.iterations, n_f=n_f,
                sigma_c=sigma_c, end=end)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[64])
    ap.add_argument("--occupations", type=float, nargs="+", default=[0.8])
    ap.add_argument("--tolerances", type=float, nargs="+", default=[1e-5, 1e-8])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--minimizers", nargs="+", default=["fire", "newton", "polish"])
    a = ap.parse_args()
    print(f"# python benchmarks/newton_runs.py  ({time.strftime('%Y-%m-%d')}; {platform.node()}, "
          f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})")
    head = (f"{'L':>5} {'p':>5} {'F_RMS':>7} {'seed':>4} | "
            + " | ".join(f"{m + ' s':>9} {'relax':>6} {'its':>9} {'N_f':>5} {'sigma_c':>9} {'x':>5}"
                         for m in a.minimizers))
    print(head)
    print("-" * len(head), flush=True)
    for L in a.sizes:
        for p in a.occupations:
            for tol in a.tolerances:
                for seed in range(1, a.seeds + 1):
                    net = build_network(NetworkSpec(size=L, occupation=p, seed=seed))
                    rows = {}
                    for m in a.minimizers:
                        if m == "polish" and tol >= 1e-5:
                            continue  # polish is FIRE alone there
                        rows[m] = run(net, m, tol)
                    ref = rows[a.minimizers[0]]["s"]
                    parts = []
                    for m in a.minimizers:
                        if m not in rows:
                            parts.append(f"{'-':>9} {'':>6} {'':>9} {'':>5} {'':>9} {'':>5}")
                            continue
                        r = rows[m]
                        parts.append(f"{r['s']:>9.1f} {r['relaxations']:>6} {r['iterations']:>9} {r['n_f']:>5} "
                                     f"{r['sigma_c']:>9.3e} {ref / r['s']:>5.2f}"
                                     + ("" if r["end"] == "completed" else f" {r['end']}"))
                    print(f"{L:>5} {p:>5} {tol:>7.0e} {seed:>4} | " + " | ".join(parts), flush=True)


if __name__ == "__main__":
    main()
