"""Kernels against their NumPy references and against the physics."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from netfrac import mechanics
from netfrac.mechanics import reference
from netfrac.network import NetworkSpec, build_network


def _random_state(net, seed, amplitude=0.1, broken_fraction=0.2):
    rng = np.random.default_rng(seed)
    pos = net.positions + amplitude * rng.standard_normal(net.positions.shape)
    intact = rng.random(net.N_in) > broken_fraction
    box = net.box.copy()
    box[1, 1] *= 1.0 + 0.05 * rng.random()
    return np.ascontiguousarray(pos), box, intact


@given(seed=st.integers(0, 10_000), p=st.floats(0.4, 1.0))
def test_kernels_equal_numpy_references(seed, p):
    net = build_network(NetworkSpec(size=8, occupation=p, seed=seed))
    pos, box, intact = _random_state(net, seed)
    assert mechanics.energy(pos, box, net, intact) == pytest.approx(reference.energy(pos, box, net, intact), rel=1e-12)
    e, f = mechanics.energy_forces(pos, box, net, intact)
    assert e == pytest.approx(reference.energy(pos, box, net, intact), rel=1e-12)
    np.testing.assert_allclose(f, reference.forces(pos, box, net, intact), rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(
        mechanics.stress_tensor(pos, box, net, intact), reference.stress_tensor(pos, box, net, intact), rtol=1e-11, atol=1e-15
    )
    np.testing.assert_allclose(
        mechanics.bond_strains(pos, box, net, intact), reference.bond_strains(pos, box, net, intact), rtol=1e-12, atol=1e-15
    )
    b1, r1, n1 = mechanics.max_ratio(pos, box, net, intact)
    b2, r2, n2 = reference.max_ratio(pos, box, net, intact)
    assert (b1, n1) == (b2, n2)
    assert r1 == pytest.approx(r2, rel=1e-12)


def test_forces_are_minus_energy_gradient(make_network):
    net = make_network(size=6, occupation=0.8, seed=4)
    pos, box, intact = _random_state(net, 4)
    _, f = mechanics.energy_forces(pos, box, net, intact)
    h = 1e-6
    num = np.zeros_like(pos)
    for a in range(pos.shape[0]):
        for k in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[a, k] += h
            p2[a, k] -= h
            num[a, k] = -(mechanics.energy(p1, box, net, intact) - mechanics.energy(p2, box, net, intact)) / (2 * h)
    np.testing.assert_allclose(f, num, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("a, b", [(1, 1), (0, 0), (0, 1)])
def test_virial_stress_is_strain_derivative_of_energy(make_network, a, b):
    """sigma_ab = (1 / (d V)) dE/d eps_ab for an affine deformation
    x -> (1 + eps e_a e_b^T) x of nodes and box (the paper's 1/d convention;
    positive in tension, so +dE/d eps).  Off-diagonal: simple shear."""
    net = make_network(size=6, occupation=0.75, seed=7)
    pos, box, intact = _random_state(net, 7)

    def strained_energy(eps):
        m = np.eye(2)
        m[a, b] += eps
        return mechanics.energy(np.ascontiguousarray(pos @ m.T), m @ box, net, intact)

    h = 1e-6
    de = (strained_energy(h) - strained_energy(-h)) / (2 * h)
    volume = abs(np.linalg.det(box))
    sigma = mechanics.stress_tensor(pos, box, net, intact)
    assert sigma[a, b] == pytest.approx(de / (2 * volume), rel=1e-6)


def test_sum_of_forces_vanishes_and_translation_invariance(make_network):
    net = make_network(size=8, occupation=0.7, seed=11)
    pos, box, intact = _random_state(net, 11)
    e, f = mechanics.energy_forces(pos, box, net, intact)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)
    shifted = pos + np.array([0.37, -1.91])
    e2, f2 = mechanics.energy_forces(shifted, box, net, intact)
    assert e2 == pytest.approx(e, rel=1e-12)
    np.testing.assert_allclose(f2, f, atol=1e-12)


@pytest.mark.parametrize("eps", [0.0, 1e-4, 0.01, 0.03, 0.1])
def test_undiluted_affine_stress_is_analytic(make_network, eps):
    """SPEC §2: sigma = (2/sqrt 3) t (3/4)(1+eps)/l, l = sqrt(1/4 + 3/4 (1+eps)^2)."""
    net = make_network(size=8, occupation=1.0)
    box = net.box.copy()
    box[1, 1] *= 1 + eps
    pos = net.positions.copy()
    pos[:, 1] *= 1 + eps
    intact = np.ones(net.N_in, bool)
    l = np.sqrt(0.25 + 0.75 * (1 + eps) ** 2)
    expected = 2 / np.sqrt(3) * (l - 1) * 0.75 * (1 + eps) / l
    got = mechanics.stress(pos, box, net, intact)
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-15)
    # affine state of the perfect lattice is already in equilibrium
    _, f = mechanics.energy_forces(pos, box, net, intact)
    assert np.abs(f).max() < 1e-12
    if eps > 0:
        # small-strain modulus: sigma ~ (3 sqrt 3 / 8) eps
        assert got / eps == pytest.approx(3 * np.sqrt(3) / 8, rel=3 * eps)


def test_max_ratio_ties_go_to_lowest_bond_index(make_chains):
    # two identical chains: bonds with bit-identical vectors tie exactly
    net = make_chains([2.0, 7.0], 4, 0.05)
    pos = net.positions.copy()
    box = net.box.copy()
    box[1, 1] *= 1.1
    pos[:, 1] *= 1.1
    intact = np.ones(net.N_in, bool)
    s = mechanics.bond_strains(pos, box, net, intact)
    best, r, n_over = mechanics.max_ratio(pos, box, net, intact)
    ties = np.flatnonzero(s == s.max())
    assert len(ties) >= 2
    assert best == ties[0]
    assert n_over == net.N_in
    intact[best] = False
    assert mechanics.max_ratio(pos, box, net, intact)[0] == ties[1]


def test_compressed_bonds_never_count_as_over_threshold(make_chains):
    net = make_chains([2.0], 4, 0.01)
    pos = net.positions.copy()
    box = net.box.copy()
    box[1, 1] *= 0.9
    pos[:, 1] *= 0.9
    best, r, n_over = mechanics.max_ratio(pos, box, net, np.ones(net.N_in, bool))
    assert n_over == 0 and r < 0
