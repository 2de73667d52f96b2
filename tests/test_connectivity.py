"""Failure detection on hand-built networks."""

import numpy as np
import pytest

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


@pytest.mark.parametrize("lattice,boundary,dim_size", [("triangular", "periodic", 10), ("triangular", "free-x", 10),
                                                       ("square", "affine-walls", 10), ("fcc", "periodic", 4),
                                                       ("honeycomb", "periodic", 12)])
def test_local_rejoin_never_hides_a_change_of_the_failure_criterion(lattice, boundary, dim_size):
    # break random bonds one at a time down to failure; whenever the local
    # shortcut says "rejoined", the full criterion must not have changed
    from netfrac.network import NetworkSpec, build_network
    from netfrac.protocol.connectivity import LocalRejoin
    from netfrac.protocol.loading import make_loading

    net = build_network(NetworkSpec(lattice=lattice, size=dim_size, occupation=0.9, seed=3, boundary=boundary))
    loading = make_loading("uniaxial", net)
    intact = np.ones(net.N_in, bool)
    rejoin = LocalRejoin(net, depth=8)
    rng = np.random.default_rng(0)
    before = loading.spans(intact)
    n_shortcut = n_changed = 0
    for b in rng.permutation(net.N_in):
        intact[b] = False
        after = loading.spans(intact)
        if rejoin(intact, b):
            n_shortcut += 1
            assert after == before
        n_changed += after != before
        before = after
        if not after:
            break
    assert n_shortcut > 10 and n_changed == 1
    assert (rejoin.hop == -1).all()
