"""Failure detection on hand-built networks."""

import numpy as np

from netfrac.network import NetworkSpec, build_network
from netfrac.protocol import spans


def test_spanning_chain_that_is_cut(make_chains):
    net = make_chains([3.0], 5, 0.1)
    intact = np.ones(net.N_in, bool)
    assert spans(net, intact)
    for b in range(net.N_in):
        cut = intact.copy()
        cut[b] = False
        assert not spans(net, cut)


def test_two_chains_one_cut_still_spans(make_chains):
    net = make_chains([2.0, 6.0], 4, 0.1)
    intact = np.ones(net.N_in, bool)
    intact[1] = False
    assert spans(net, intact)
    intact[6] = False
    assert not spans(net, intact)


def test_floppy_but_connected_network_has_not_failed(make_chains):
    # a single chain has zero rigidity (floppy transverse modes) and still spans
    net = make_chains([1.0], 6, 0.1)
    assert spans(net, np.ones(net.N_in, bool))
    # a sparse diluted network far below rigidity but above geometric percolation
    found = 0
    for seed in range(20):
        sparse = build_network(NetworkSpec(size=16, occupation=0.5, seed=seed))
        found += spans(sparse, np.ones(sparse.N_in, bool))
    assert found >= 15


def test_cluster_wrapping_only_x_does_not_span_y():
    # horizontal rows only: the triangular lattice's horizontal bonds wrap x, never y
    net = build_network(NetworkSpec(size=8, occupation=1.0))
    r = net.positions[net.bonds[:, 1]] + net.shifts @ net.box.T - net.positions[net.bonds[:, 0]]
    horizontal = np.abs(r[:, 1]) < 1e-9
    assert not spans(net, horizontal)
    assert spans(net, horizontal, axis=0)
    assert spans(net, np.ones(net.N_in, bool))


def test_spanning_probability_crosses_half_near_bond_percolation():
    """Triangular bond percolation: p_g = 2 sin(pi/18) = 0.3473."""
    def fraction(p, n=60, L=24):
        return np.mean([spans(net, np.ones(net.N_in, bool))
                        for net in (build_network(NetworkSpec(size=L, occupation=p, seed=s)) for s in range(n))])

    assert fraction(0.30) < 0.5 < fraction(0.40)
