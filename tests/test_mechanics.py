"""Kernels against their NumPy references and against the physics."""

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from netfrac import mechanics
from netfrac.mechanics import _kernels, reference
from netfrac.minimize import FireOptions, relax
from netfrac.network import NetworkSpec, ThresholdSpec, build_network


def _random_state(net, seed, amplitude=0.1, broken_fraction=0.2):
    rng = np.random.default_rng(seed)
    pos = net.positions + amplitude * rng.standard_normal(net.positions.shape)
    intact = rng.random(net.N_in) > broken_fraction
    box = net.box.copy()
    box[1, 1] *= 1.0 + 0.05 * rng.random()
    return np.ascontiguousarray(pos), box, intact


# Small lattices of both dimensions (Bravais and not): (name, L).
SMALL_LATTICES = [("triangular", 4), ("triangular", 6), ("square", 3), ("square", 5), ("fcc", 2), ("cubic", 3)]

_thresholds = st.one_of(
    st.tuples(st.floats(0.005, 0.1), st.floats(0.01, 0.2)).map(lambda t: ThresholdSpec.uniform(t[0], t[0] + t[1])),
    st.tuples(st.floats(0.7, 5.0), st.floats(0.01, 0.2)).map(lambda t: ThresholdSpec.weibull(*t)),
)


@st.composite
def kernel_states(draw):
    """A diluted network (2D or 3D, random thresholds) in a tilted, stretched
    box: box = M box0 with M upper triangular (every off-diagonal entry drawn,
    so every tilt term of the bond vector is exercised), nodes mapped by M and
    displaced at random, some bonds broken."""
    name, size = draw(st.sampled_from(SMALL_LATTICES))
    net = build_network(
        NetworkSpec(
            lattice=name,
            size=size,
            occupation=draw(st.floats(0.4, 1.0)),
            threshold=draw(_thresholds),
            seed=draw(st.integers(0, 10_000)),
        )
    )
    d = net.dim
    m = np.eye(d)
    for a in range(d):
        m[a, a] = draw(st.floats(0.85, 1.15))
        for b in range(a + 1, d):
            m[a, b] = draw(st.one_of(st.floats(-0.5, -0.02), st.floats(0.02, 0.5)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    amplitude = draw(st.floats(0.01, 0.15))
    pos = np.ascontiguousarray(net.positions @ m.T + amplitude * rng.standard_normal(net.positions.shape))
    box = np.ascontiguousarray(m @ net.box)
    intact = rng.random(net.N_in) >= draw(st.floats(0.0, 0.5))
    intact[rng.integers(net.N_in)] = True  # at least one intact bond
    return net, pos, box, intact


@settings(max_examples=60)
@given(state=kernel_states())
def test_kernels_equal_numpy_references(state):
    """Every kernel against its NumPy reference on 2D and 3D lattices, tilted
    boxes (all upper-triangular entries), random thresholds and broken bonds.

    Catches: a wrong sign or a missing tilt term (box[0, 1], box[0, 2],
    box[1, 2]) in ``bond_vector`` or in the minimizer's ``add_forces``; a
    broken bond counted; a lost z component; max_ratio's argmax taken over
    strains instead of strain/threshold ratios (thresholds are not constant),
    or n_over counting strains instead of ratios above 1.
    """
    net, pos, box, intact = state
    event(f"{net.lattice} ({net.dim}D)")
    e_ref = reference.energy(pos, box, net, intact)
    f_ref = reference.forces(pos, box, net, intact)
    assert net.threshold.min() < net.threshold.max()
    assert box[0, 1] != 0 and np.allclose(box, np.triu(box))
    assert mechanics.energy(pos, box, net, intact) == pytest.approx(e_ref, rel=1e-12)
    e, f = mechanics.energy_forces(pos, box, net, intact)
    assert e == pytest.approx(e_ref, rel=1e-12)
    np.testing.assert_allclose(f, f_ref, rtol=1e-11, atol=1e-13)
    # the minimizer's hot force kernel (adds to a zeroed array; 1/l0 given)
    f_hot = np.zeros_like(pos)
    _kernels.add_forces(pos, box, net.bonds, net.shifts, 1.0 / net.rest_length, intact, f_hot)
    np.testing.assert_allclose(f_hot, f_ref, rtol=1e-10, atol=1e-13)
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


def test_max_ratio_with_no_intact_bond(make_network):
    net = make_network(size=4, occupation=1.0)
    intact = np.zeros(net.N_in, bool)
    assert mechanics.max_ratio(net.positions, net.box, net, intact) == (-1, -np.inf, 0)
    assert reference.max_ratio(net.positions, net.box, net, intact) == (-1, -np.inf, 0)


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


# Bravais lattices (one node per cell): every node has the same bonds, so an
# affine map of the perfect lattice leaves every node in equilibrium.  The
# bond families (one bond per node each) at rest, written down by hand.
_R2 = 1 / np.sqrt(2)
_H3 = np.sqrt(3) / 2
BRAVAIS_FAMILIES = {
    ("triangular", 6): [(1, 0), (0.5, _H3), (-0.5, _H3)],
    ("square", 4): [(1, 0), (0, 1)],
    ("fcc", 2): [(_R2, _R2, 0), (_R2, -_R2, 0), (_R2, 0, _R2), (_R2, 0, -_R2), (0, _R2, _R2), (0, _R2, -_R2)],
    ("cubic", 3): [(1, 0, 0), (0, 1, 0), (0, 0, 1)],
}


def _affine_map(d, mode, amount):
    """x -> M x: simple shear x_a += amount x_b (mode (a, b), a < b: a box
    tilt), or uniaxial strain along y (mode "uniaxial")."""
    m = np.eye(d)
    if mode == "uniaxial":
        m[1, 1] += amount
    else:
        m[mode] = amount
    return m


BRAVAIS_CASES = [
    pytest.param(lattice, mode, amount, id=f"{lattice[0]}-{'uniaxial' if mode == 'uniaxial' else 'shear%d%d' % mode}-{amount}")
    for lattice in BRAVAIS_FAMILIES
    for mode, amount in [((0, 1), 0.07), ((0, 1), -0.2), ("uniaxial", 0.05), ("uniaxial", -0.03)]
    + ([((0, 2), 0.11), ((1, 2), -0.13)] if len(BRAVAIS_FAMILIES[lattice][0]) == 3 else [])
]


@pytest.mark.parametrize("lattice, mode, amount", BRAVAIS_CASES)
def test_affine_state_of_a_bravais_lattice_is_relaxed_with_the_analytic_energy(lattice, mode, amount):
    """Perfect Bravais lattice under affine simple shear (every box tilt
    entry in 3D) or uniaxial strain: the energy and the stress tensor equal
    N sum_families (1/2)(|M r| - 1)^2 and (N / d V) sum t (M r)(M r)^T / |M r|
    from the hand-written bond families, the forces vanish, and FIRE (both
    variants) takes zero iterations and leaves the state bit-identical.

    Catches: a sign flip or a dropped tilt term in ``bond_vector`` (energy,
    stress) or in the minimizer's ``add_forces`` (FIRE moves the nodes);
    a tilt applied through the wrong shift component.
    """
    name, size = lattice
    net = build_network(NetworkSpec(lattice=name, size=size, occupation=1.0))
    d = net.dim
    m = _affine_map(d, mode, amount)
    pos = np.ascontiguousarray(net.positions @ m.T)
    box = np.ascontiguousarray(m @ net.box)
    intact = np.ones(net.N_in, bool)
    n = net.n_nodes
    assert net.N_in == n * len(BRAVAIS_FAMILIES[lattice])

    r = np.array(BRAVAIS_FAMILIES[lattice], dtype=np.float64) @ m.T
    l = np.sqrt(np.sum(r * r, axis=1))
    expected_energy = n * np.sum(0.5 * (l - 1.0) ** 2)
    expected_stress = n * np.einsum("f,fa,fb->ab", (l - 1.0) / l, r, r) / (d * np.prod(np.diag(box)))
    if name == "triangular" and mode == (0, 1):
        # the three family lengths in closed form: 1 and sqrt(1 +- (sqrt 3 / 2) g + (3/4) g^2)
        g = amount
        closed = [1.0, np.sqrt(1 + _H3 * g + 0.75 * g * g), np.sqrt(1 - _H3 * g + 0.75 * g * g)]
        np.testing.assert_allclose(l, closed, rtol=1e-14)

    assert mechanics.energy(pos, box, net, intact) == pytest.approx(expected_energy, rel=1e-10)
    np.testing.assert_allclose(mechanics.stress_tensor(pos, box, net, intact), expected_stress, rtol=1e-9, atol=1e-14)
    _, f = mechanics.energy_forces(pos, box, net, intact)
    assert np.abs(f).max() < 1e-12
    f_hot = np.zeros_like(pos)
    _kernels.add_forces(pos, box, net.bonds, net.shifts, 1.0 / net.rest_length, intact, f_hot)
    assert np.abs(f_hot).max() < 1e-12
    for variant in (1, 2):
        relaxed = pos.copy()
        res = relax(relaxed, box, net, intact, FireOptions(f_rms=1e-11, variant=variant))
        assert res.converged and res.iterations == 0
        assert np.array_equal(relaxed, pos)
        assert res.energy == pytest.approx(expected_energy, rel=1e-10)
        assert res.max_force < 1e-11


@pytest.mark.parametrize("lattice, L", [("triangular", 6), ("fcc", 2), ("chains", 4)])
def test_bond_summary_is_the_separate_passes_bit_for_bit(lattice, L, make_chains):
    """The fused pass the protocol reads after every relaxation
    (:func:`mechanics.bond_summary`) gives exactly (==, not approx) the
    stress of :func:`stress_tensor`, the triple of :func:`max_ratio` and the
    energy and forces of :func:`energy_forces`, in 2D and 3D on a noisy
    stretched state with broken bonds, and on two identical stretched chains
    whose bonds tie exactly (lowest index wins); and matches the NumPy
    references.  Without forces it leaves no energy (nan).

    Catches: ``>=`` for ``>`` in the fused argmax (the last of the tied
    bonds: fails the chains); the virial's xy term summed as c * rx * rx
    (stress off); the forces not zeroed at the start (7s left in them).
    """
    if lattice == "chains":
        net = make_chains([2.0, 7.0], L, 0.05)
        pos = np.ascontiguousarray(net.positions * [1.0, 1.1])
        box = net.box.copy()
        box[1, 1] *= 1.1
        intact = np.ones(net.N_in, bool)
        s = mechanics.bond_strains(pos, box, net, intact)
        assert np.count_nonzero(s == s.max()) >= 2
    else:
        net = build_network(NetworkSpec(lattice=lattice, size=L, occupation=1.0, seed=3))
        pos, box, intact = _random_state(net, 5)
    forces = np.full_like(pos, 7.0)
    s = mechanics.bond_summary(pos, box, net, intact, forces)
    e, f = mechanics.energy_forces(pos, box, net, intact)
    assert np.array_equal(s.stress, mechanics.stress_tensor(pos, box, net, intact))
    assert (s.bond, s.r_max, s.n_over) == mechanics.max_ratio(pos, box, net, intact)
    assert s.energy == e and np.array_equal(forces, f)
    assert (s.bond, s.n_over) == reference.max_ratio(pos, box, net, intact)[::2]
    np.testing.assert_allclose(s.stress, reference.stress_tensor(pos, box, net, intact), rtol=1e-12, atol=1e-15)
    bare = mechanics.bond_summary(pos, box, net, intact)
    assert np.isnan(bare.energy) and np.array_equal(bare.stress, s.stress) and bare.bond == s.bond
