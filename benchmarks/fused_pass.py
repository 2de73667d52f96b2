"""The passes over the bonds after a relaxation: separate against fused (issue 16).

    python benchmarks/fused_pass.py            # L = 256, 1024 (p = 0.65)

After every relaxation the protocol reads the stress and the top ratio r =
s / lambda; after a break relaxed in an active region it also checks the
forces of the whole network.  Before, each was its own pass over the bonds
(``energy_forces``, ``stress_tensor``, ``max_ratio``); now one pass gives
them (``mechanics.bond_summary``, bit-identical).  One process,
the same stretched, noisy state; milliseconds of wall time, the best of 15 (the
least disturbed by other work on a shared machine).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from netfrac import mechanics
from netfrac.network import NetworkSpec, build_network


def main():
    print(f"# python benchmarks/fused_pass.py  ({time.strftime('%Y-%m-%d')}; {platform.node()}, "
          f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})")
    print(f"{'L':>5} {'bonds':>8} | {'check+stress+ratio: separate ms':>32} {'fused ms':>9} {'x':>5} | "
          f"{'stress+ratio: separate ms':>26} {'fused ms':>9} {'x':>5}")
    for L in (256, 1024):
        net = build_network(NetworkSpec(size=L, occupation=0.65, seed=1))
        rng = np.random.default_rng(0)
        pos = np.ascontiguousarray(net.positions * [1, 1.01] + 1e-3 * rng.standard_normal(net.positions.shape))
        box = np.ascontiguousarray(net.box * [1, 1.01])
        intact = np.ones(net.N_in, bool)
        f = np.empty_like(pos)
        sep, fus, two, one = [], [], [], []
        for k in range(16):
            t = time.perf_counter()
            mechanics.energy_forces(pos, box, net, intact, f)
            np.einsum("ij,ij->i", f, f)
            mechanics.stress_tensor(pos, box, net, intact)
            mechanics.max_ratio(pos, box, net, intact)
            t1 = time.perf_counter()
            mechanics.bond_summary(pos, box, net, intact, f)
            np.einsum("ij,ij->i", f, f)
            t2 = time.perf_counter()
            mechanics.stress_tensor(pos, box, net, intact)
            mechanics.max_ratio(pos, box, net, intact)
            t3 = time.perf_counter()
            mechanics.bond_summary(pos, box, net, intact)
            t4 = time.perf_counter()
            if k:  # the first round compiles
                sep.append(t1 - t)
                fus.append(t2 - t1)
                two.append(t3 - t2)
                one.append(t4 - t3)
        m = lambda x: 1e3 * float(np.min(x))  # noqa: E731
        print(f"{L:>5} {net.N_in:>8} | {m(sep):>32.1f} {m(fus):>9.1f} {m(sep) / m(fus):>5.2f} | "
              f"{m(two):>26.1f} {m(one):>9.1f} {m(two) / m(one):>5.2f}", flush=True)


if __name__ == "__main__":
    main()
