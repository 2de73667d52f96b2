"""Failure criteria: does the network still hold together across the load?"""

from __future__ import annotations

import numpy as np

from ._connectivity import connected, wraps


def spans(network, intact: np.ndarray, axis: int = 1) -> bool:
    """True while some cluster of intact bonds wraps the periodic box along
    ``axis`` (the loading direction, y).  The network has failed, "broken in
    two parts" in the paper's words, when this is False (SPEC §5.5).

    Connectivity is topological: it changes only when a bond breaks, so the
    protocol checks it after every break, never gated on the stress.
    """
    return bool(wraps(network.n_nodes, network.bonds, network.shifts, intact, axis))


def connects(network, intact: np.ndarray, group_a: np.ndarray, group_b: np.ndarray) -> bool:
    """True while a path of intact bonds joins node set ``group_a`` to
    ``group_b`` (the two walls of the ``affine-walls`` boundary)."""
    return bool(connected(network.n_nodes, network.bonds, intact,
                          np.asarray(group_a, dtype=np.int64), np.asarray(group_b, dtype=np.int64)))
