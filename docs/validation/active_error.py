"""Bond-strain error of the active-region relaxation against an exactly
relaxed state (issue 3), beside global FIRE's own error.

    python docs/validation/active_error.py [L] [p] [n_breaks] > docs/validation/active/error_L{L}_p{p}.txt

From a network relaxed at 2 % uniaxial strain (triangular, lambda = 0.03,
seed 1), breaks the most overstretched bond n_breaks times; after each
break the state is relaxed (a) globally and (b) by the active region
(radius L / 8, default bound 10 F_RMS, fallback beyond half the nodes),
both with the paper's criterion at F_RMS = 1e-5, and (c) polished to
max |F| = 1e-10 from (a).  Prints the largest and median bond-strain
differences |s - s_exact| over the intact bonds, whether the next bond to
break agrees with the exact state, and the cost (bond x iterations).  The
global run's state is carried to the next break.
"""

from __future__ import annotations

import sys

import numpy as np

from netfrac.mechanics import bond_strains, max_ratio
from netfrac.minimize import FireOptions, relax
from netfrac.minimize.active import ActiveRegion, ActiveRegionOptions
from netfrac.minimize.fire import Workspace, polish
from netfrac.network import NetworkSpec, ThresholdSpec, build_network


def main(L=128, p=0.65, n_breaks=8, eps=0.02):
    net = build_network(NetworkSpec(size=L, occupation=p, seed=1, threshold=ThresholdSpec.constant(0.03)))
    fire = FireOptions()
    ws = Workspace(net)
    pos = net.positions.copy()
    box = net.box.copy()
    pos[:, 1] *= 1 + eps
    box[1, 1] *= 1 + eps
    intact = np.ones(net.N_in, bool)
    relax(pos, box, net, intact, fire, ws)
    region = ActiveRegion(net, ActiveRegionOptions(radius=max(L // 8, 1), max_fraction=0.5), Workspace(net))
    print(f"# L = {L}, p = {p}, {net.N_in} bonds, {net.n_nodes} nodes, strain {eps}, F_RMS 1e-5 (RMS and max)")
    print("| break | max err global | max err active | median err global | median err active "
          "| next bond global/active = exact | active: region nodes, fallback | cost active / global |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for k in range(n_breaks):
        bond = max_ratio(pos, box, net, intact)[0]
        intact[bond] = False
        start = pos.copy()
        bi0 = region.stats.bond_iterations
        fb0 = region.stats.global_fallbacks
        rn0 = region.stats.region_nodes
        active = start.copy()
        region.relax(active, box, intact, bond, fire)
        res = relax(pos, box, net, intact, fire, ws)
        exact = pos.copy()
        polish(exact, box, net, intact)
        s_exact = bond_strains(exact, box, net, intact)[intact]
        e_g = np.abs(bond_strains(pos, box, net, intact)[intact] - s_exact)
        e_a = np.abs(bond_strains(active, box, net, intact)[intact] - s_exact)
        nb = [max_ratio(x, box, net, intact)[0] for x in (exact, pos, active)]
        cost = (region.stats.bond_iterations - bi0) / (res.iterations * np.count_nonzero(intact))
        fallback = region.stats.global_fallbacks - fb0
        rows.append((e_g.max(), e_a.max(), np.median(e_g), np.median(e_a), cost))
        print(f"| {k + 1} | {e_g.max():.2e} | {e_a.max():.2e} | {np.median(e_g):.2e} | {np.median(e_a):.2e} "
              f"| {nb[1] == nb[0]}/{nb[2] == nb[0]} | {region.stats.region_nodes - rn0 if not fallback else '-'}, "
              f"{'yes' if fallback else 'no'} | {cost:.3f} |", flush=True)
    r = np.array(rows)
    print(f"\nmedians over breaks: max err global {np.median(r[:, 0]):.2e}, active {np.median(r[:, 1]):.2e} "
          f"(ratio {np.median(r[:, 1] / r[:, 0]):.2f}); median err global {np.median(r[:, 2]):.2e}, "
          f"active {np.median(r[:, 3]):.2e}; cost ratio {np.median(r[:, 4]):.3f}")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 128, float(args[1]) if len(args) > 1 else 0.65,
         int(args[2]) if len(args) > 2 else 8)
