"""Failure criteria: does the network still hold together across the load?"""

from __future__ import annotations

import numpy as np

from ._connectivity import connected, rejoined, wraps


def spans(network, intact: np.ndarray, axis: int = 1) -> bool:
    """True while some cluster of intact bonds wraps the periodic box along
    ``axis`` (the loading direction, y).  The network has failed, "broken in
    two parts" in the paper's words, when this is False (docs/model.md §5, step 5).

    Connectivity is topological: it changes only when a bond breaks, so the
    protocol checks it after every break, never gated on the stress.
    """
    return bool(wraps(network.n_nodes, network.bonds, network.shifts, intact, axis))


def connects(network, intact: np.ndarray, group_a: np.ndarray, group_b: np.ndarray) -> bool:
    """True while a path of intact bonds joins node set ``group_a`` to
    ``group_b`` (the two walls of the ``affine-walls`` boundary)."""
    return bool(connected(network.n_nodes, network.bonds, intact,
                          np.asarray(group_a, dtype=np.int64), np.asarray(group_b, dtype=np.int64)))


class LocalRejoin:
    """A shortcut for the failure check after one break: if the broken bond's
    ends are still joined by a short path of intact bonds that makes no
    round trip through the periodic box (its image offset equals the bond's
    shift), nothing the failure criteria look at has changed (clusters and
    their windings), so the full check may be skipped.  Exact, not a
    heuristic: when no such path exists within ``depth`` hops the caller
    runs the full union-find.  Breadth-first search over at most a few
    hundred nodes instead of a pass over all bonds.
    """

    def __init__(self, network, depth: int = 12):
        self.network = network
        self.depth = depth
        self.adjacency = network.adjacency
        n = network.n_nodes
        self.hop = np.full(n, -1, np.int32)
        self.image = np.zeros((n, network.dim), np.int32)
        self.queue = np.empty(n, np.int32)

    def __call__(self, intact: np.ndarray, bond: int) -> bool:
        adj = self.adjacency
        return bool(rejoined(adj.start, adj.neighbour, adj.bond, self.network.bonds, self.network.shifts, intact,
                             int(bond), int(self.depth), self.hop, self.image, self.queue))
