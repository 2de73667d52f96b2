"""Memory per bond of a run's working set, and peak memory to build a network.

    python benchmarks/memory.py [L ...]       (default: 1024 2048)

Builds the network (p = 0.65), the protocol state and the minimizer's work
arrays, and reports the bytes they hold per bond and the process's peak
resident memory (which includes the lattice construction temporaries).
"""

from __future__ import annotations

import resource
import sys
import time

from netfrac.minimize.fire import Workspace
from netfrac.network import NetworkSpec, build_network
from netfrac.protocol import ProtocolState


def nbytes(*arrays) -> int:
    return sum(a.nbytes for a in arrays if a is not None)


def main(sizes):
    print(f"{'L':>6} {'bonds':>10} {'network B/bond':>15} {'run state B/bond':>17} {'total GB':>9} {'peak RSS GB':>12} {'build s':>8}")
    for L in sizes:
        t = time.perf_counter()
        net = build_network(NetworkSpec(size=L, occupation=0.65, seed=1))
        built = time.perf_counter() - t
        st = ProtocolState.at_rest(net)
        ws = Workspace(net)
        m = net.N_in
        network = nbytes(net.box, net.positions, net.bonds, net.shifts, net.rest_length, net.threshold,
                         net.metadata.get("lattice_bond_id"))
        # the protocol keeps: state, a saved copy, the affine start and the secant (4 node arrays)
        state = nbytes(st.positions, st.box, st.intact, ws.velocities, ws.forces, ws.inv_rest) + 3 * st.positions.nbytes
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
        print(f"{L:>6} {m:>10} {network / m:>15.1f} {state / m:>17.1f} {(network + state) / 1e9:>9.2f} {peak:>12.2f} {built:>8.1f}", flush=True)
        del net, st, ws


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1024, 2048])
