"""Failure criterion: does a cluster of intact bonds still span the load axis?"""

from __future__ import annotations

import numpy as np

from ._connectivity import wraps


def spans(network, intact: np.ndarray, axis: int = 1) -> bool:
    """True while some cluster of intact bonds wraps the periodic box along
    ``axis`` (the loading direction, y).  The network has failed, "broken in
    two parts" in the paper's words, when this is False (SPEC §5.5).

    Connectivity is topological: it changes only when a bond breaks, so the
    protocol checks it after every break, never gated on the stress.
    """
    return bool(wraps(network.n_nodes, network.bonds, network.shifts, intact, axis))
