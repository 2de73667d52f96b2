"""Every registered lattice: geometry, size rules, names, elasticity, percolation, CLI.

Elastic constants are in the standard convention (virial stress, C_abcd with
sigma_ab = C_abcd eps_cd); ``netfrac.mechanics.stress_tensor`` is the paper's,
the standard one divided by the dimension d, so the tests multiply it by d.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from click.testing import CliRunner

from netfrac.cli.main import main
from netfrac.errors import ParameterError
from netfrac.lattice import LATTICES, build_lattice, get_unit_cell
from netfrac.lattice.unitcell import LATTICE_ALIASES, _nearest_neighbour_bonds
from netfrac.mechanics import energy, stress_tensor
from netfrac.minimize import FireOptions, relax
from netfrac.network import NetworkSpec, build_network
from netfrac.network.network import bond_vectors_at_rest
from netfrac.protocol import spans

SQRT2, SQRT3 = math.sqrt(2.0), math.sqrt(3.0)

#: name -> (node count N(L), smallest valid L, step between valid L)
LATTICE_TABLE = {
    "triangular": (lambda L: L * L, 4, 2),
    "square": (lambda L: L * L, 3, 1),
    "diamond2d": (lambda L: L * L, 4, 2),
    "honeycomb": (lambda L: L * L, 4, 2),
    "honeycomb-x": (lambda L: L * L, 4, 2),
    "kagome": (lambda L: 3 * L * L // 4, 4, 4),
    "fcc": (lambda L: 4 * L**3, 2, 1),
    "diamond3d": (lambda L: 8 * L**3, 1, 1),
    "cubic": (lambda L: L**3, 3, 1),
}

#: a size well above the minimum for each lattice (small enough to stay fast in 3D)
LARGER = {"triangular": 10, "square": 7, "diamond2d": 10, "honeycomb": 10, "honeycomb-x": 10,
          "kagome": 12, "fcc": 4, "diamond3d": 3, "cubic": 5}


def test_the_table_covers_every_registered_lattice():
    assert set(LATTICE_TABLE) == set(LATTICES)


def _geometry_cases():
    for name, (_, minimum, _) in LATTICE_TABLE.items():
        yield name, minimum
        yield name, LARGER[name]


@pytest.mark.parametrize("name,L", list(_geometry_cases()))
def test_full_lattice_geometry(name, L):
    lat = build_lattice(name, L)
    uc = get_unit_cell(name)
    n_nodes = LATTICE_TABLE[name][0](L)
    assert lat.name == name and lat.dim == uc.dim and lat.z_max == uc.z_max
    assert lat.n_nodes == n_nodes == uc.n_nodes(L)
    assert lat.n_bonds * 2 == n_nodes * uc.z_max
    assert lat.n_bonds == uc.n_bonds(L)
    # every node has the full coordination z_max
    coordination = np.bincount(lat.bonds.ravel(), minlength=lat.n_nodes)
    assert np.all(coordination == uc.z_max)
    # every bond is a nearest-neighbour bond of unit length
    r = bond_vectors_at_rest(lat.box, lat.positions, lat.bonds, lat.shifts)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, rtol=0, atol=1e-12)
    # no bond listed twice (same nodes through the same image)
    keys = {(int(i), int(j), tuple(int(v) for v in s)) for (i, j), s in zip(lat.bonds, lat.shifts)}
    assert len(keys) == lat.n_bonds
    # no node pair joined twice through different images either
    assert len({(int(i), int(j)) for i, j in lat.bonds}) == lat.n_bonds
    # the stored shift is the minimum image: every other image is longer than a bond
    assert np.all(np.abs(lat.shifts) <= 1)
    for image in itertools.product((-1, 0, 1), repeat=lat.dim):
        if any(image):
            other = r + lat.box @ np.array(image, dtype=np.float64)
            assert np.all(np.linalg.norm(other, axis=1) > 1.0 + 1e-9)
    # canonical order: i < j, sorted by i; nodes row-major (z, then y, then x) inside the box
    assert np.all(lat.bonds[:, 0] < lat.bonds[:, 1])
    assert np.all(np.diff(lat.bonds[:, 0]) >= 0)
    assert lat.bonds.dtype == np.int32 and lat.shifts.dtype == np.int8
    order = np.lexsort(tuple(np.round(lat.positions[:, k], 9) for k in range(lat.dim)))
    np.testing.assert_array_equal(order, np.arange(lat.n_nodes))
    assert np.all(lat.positions >= 0) and np.all(lat.positions < np.diag(lat.box))


@pytest.mark.parametrize("name", sorted(LATTICE_TABLE))
def test_size_rule_is_the_smallest_safe_size(name):
    """The minimum L is the first whose box exceeds two bond lengths on every
    axis (the condition for unique minimum images); the next smaller size of
    the right parity would not."""
    uc = get_unit_cell(name)
    _, minimum, step = LATTICE_TABLE[name]

    def box_edges(L):
        return np.array(uc.cells_per_size(L)) * np.array(uc.cell)

    assert uc.size_rule(minimum) is None
    assert uc.size_rule(minimum + step) is None
    assert uc.size_rule(minimum - 1) is not None
    if step > 1:
        assert uc.size_rule(minimum + 1) is not None
        with pytest.raises(ParameterError, match="size"):
            build_lattice(name, minimum + 1)
    assert box_edges(minimum).min() > 2.0
    if minimum - step >= 1:
        assert box_edges(minimum - step).min() <= 2.0
    with pytest.raises(ParameterError, match="size"):
        build_lattice(name, minimum - 1)


@pytest.mark.parametrize("name", ["triangular", "square", "diamond2d", "honeycomb", "honeycomb-x", "kagome"])
def test_hand_written_bond_tables_are_all_nearest_neighbours(name):
    """The 2D bond tables agree with a brute-force search for unit distances."""
    uc = get_unit_cell(name)

    def canonical(bond):
        a, b, off = bond
        return (a, b, off) if (a, b) < (b, a) or (a == b and off > (0,) * len(off)) else (b, a, tuple(-o for o in off))

    table = [canonical(b) for b in uc.bonds]
    assert len(set(table)) == len(table)
    assert set(table) == set(_nearest_neighbour_bonds(uc.cell, uc.basis))
    basis = np.array(uc.basis)
    assert np.all(basis >= 0) and np.all(basis < np.array(uc.cell))


@pytest.mark.parametrize("alias,canonical", [
    ("TR", "triangular"), ("SQ", "square"), ("D2", "diamond2d"), ("HC", "honeycomb"),
    ("HC-X", "honeycomb-x"), ("FCC", "fcc"), ("D3", "diamond3d"), ("SC", "cubic"),
    ("Triangular", "triangular"), ("sq", "square"), (" Kagome ", "kagome"),
])
def test_aliases_and_case_resolve_to_the_canonical_name(alias, canonical):
    _, minimum, step = LATTICE_TABLE[canonical]
    L = minimum + step
    assert get_unit_cell(alias).name == canonical
    assert build_lattice(alias, L).name == canonical
    assert build_network(NetworkSpec(lattice=alias, size=L, occupation=1.0)).lattice == canonical


def test_every_alias_points_at_a_registered_lattice():
    assert set(LATTICE_ALIASES.values()) <= set(LATTICES)
    assert all(a == a.lower() and a not in LATTICES for a in LATTICE_ALIASES)


@pytest.mark.parametrize("name", ["pentagonal", "", "TRI", 3])
def test_unknown_lattice_names_the_parameter(name):
    with pytest.raises(ParameterError, match="lattice"):
        build_lattice(name, 8)


@pytest.mark.parametrize("name,along", [("honeycomb", 1), ("honeycomb-x", 0)])
def test_honeycomb_orientation(name, along):
    """One third of the honeycomb bonds lie exactly along the chosen axis,
    none along the other (there the bonds are at +-30 degrees)."""
    lat = build_lattice(name, 8)
    r = bond_vectors_at_rest(lat.box, lat.positions, lat.bonds, lat.shifts)
    across = 1 - along
    parallel = (np.abs(r[:, across]) < 1e-12) & np.isclose(np.abs(r[:, along]), 1.0, rtol=0, atol=1e-12)
    assert parallel.sum() == lat.n_bonds // 3
    assert not np.any(np.abs(r[:, along]) < 1e-12)
    # the other bonds make 60 degrees with the chosen axis
    np.testing.assert_allclose(np.abs(r[~parallel, along]), 0.5, rtol=0, atol=1e-12)


# --- elastic constants ------------------------------------------------------

def _strained_relaxed(name, L, F, f_rms=1e-10):
    """Undiluted network mapped by the deformation gradient F (positions and
    box), relaxed; returns (network, positions, box, intact, relax result)."""
    net = build_network(NetworkSpec(lattice=name, size=L, occupation=1.0))
    intact = np.ones(net.N_in, dtype=bool)
    positions = np.ascontiguousarray(net.positions @ F.T)
    box = np.ascontiguousarray(F @ net.box)
    res = relax(positions, box, net, intact, FireOptions(f_rms=f_rms))
    assert res.converged, res.message
    return net, positions, box, intact, res


def _cubic_stiffness(d, c11, c12, c44):
    """C_abcd of cubic (square in 2D) symmetry: C_aaaa = C11, C_aabb = C12,
    C_abab = C_abba = C44 (a != b), all others 0."""
    C = np.zeros((d,) * 4)
    for a in range(d):
        C[a, a, a, a] = c11
        for b in range(d):
            if a != b:
                C[a, a, b, b] = c12
                C[a, b, a, b] = C[a, b, b, a] = c44
    return C


def _mixed_deformation(d, scale):
    """Upper-triangular F = I + U with all components distinct (~scale).

    Upper triangular because the box matrix is (the LAMMPS convention the
    kernels read): F @ box stays upper triangular.  Its symmetric part is a
    general small strain; the rotation part does not change the stress at
    linear order.
    """
    U = np.triu(np.arange(1.0, d * d + 1.0).reshape(d, d)) * scale
    return np.eye(d) + U, 0.5 * (U + U.T)


# Born (affine) constants C_abcd = (1 / V) sum_bonds k l0^2 n_a n_b n_c n_d with
# k = l0 = 1; exact at p = 1 where every node is a centre of inversion (its
# bonds come in opposite pairs, so affine forces cancel node by node):
# - triangular: 1 node per area sqrt(3)/2, bonds at 0, 60, 120 degrees:
#   C11 = (2/sqrt3)(1 + 2/16) = 3 sqrt3/4, C12 = C44 = (2/sqrt3)(2 * 3/16) = sqrt3/4.
# - kagome: 6 nodes and 4 bonds per direction per cell of area 4 sqrt3, i.e.
#   half the bond density of the triangular lattice in each of the same three
#   directions: C11 = 3 sqrt3/8, C12 = C44 = sqrt3/8.
# - square: bonds along x and y, area 1 per node: C11 = 1, C12 = C44 = 0.
# - diamond2d: bonds along the diagonals (n_a^4 = n_x^2 n_y^2 = 1/4), area 1
#   per node: C11 = C12 = C44 = 1/2.
# - simple cubic: bonds along x, y, z, volume 1 per node: C11 = 1, C12 = C44 = 0.
# - fcc: volume a^3/4 = 1/sqrt2 per node, 6 bonds along (1,1,0)/sqrt2 and
#   permutations: C11 = sqrt2 (4/4) = sqrt2, C12 = C44 = sqrt2 (2/4) = 1/sqrt2.
BORN = {
    "triangular": (8, 3 * SQRT3 / 4, SQRT3 / 4, SQRT3 / 4),
    "kagome": (8, 3 * SQRT3 / 8, SQRT3 / 8, SQRT3 / 8),
    "square": (6, 1.0, 0.0, 0.0),
    "diamond2d": (8, 0.5, 0.5, 0.5),
    "cubic": (4, 1.0, 0.0, 0.0),
    "fcc": (3, SQRT2, 1 / SQRT2, 1 / SQRT2),
}


@pytest.mark.parametrize("name", sorted(BORN))
def test_affine_elastic_constants(name):
    L, c11, c12, c44 = BORN[name]
    d = get_unit_cell(name).dim
    F, eps = _mixed_deformation(d, 1e-6)
    net, positions, box, intact, _ = _strained_relaxed(name, L, F)
    sigma = d * stress_tensor(positions, box, net, intact)  # standard virial stress
    expected = np.einsum("abcd,cd->ab", _cubic_stiffness(d, c11, c12, c44), eps)
    # stress is linear in eps up to O(eps^2): relative deviations ~ 1e-5 here
    np.testing.assert_allclose(sigma, expected, rtol=0, atol=1e-4 * np.abs(expected).max())


# Honeycomb and 3D diamond (z = 3 < 4, z = 4 < 6) are not inversion-symmetric
# at their nodes, so the response is non-affine.  An internal displacement u of
# one sublattice changes the bond elongations by n_k . u; with the bond
# directions n_k summing to zero, every deviatoric strain can be absorbed
# (3 elongations, 2 unknowns, and one linear combination fixed by the trace;
# likewise 4 and 3 in 3D): the relaxed shear moduli are 0 and the relaxed
# stress is K tr(eps) I.  An isotropic strain eps = e I stretches every bond
# by t = e and the forces cancel (sum n_k = 0), so K is the Born value, from
# sigma_xx = (1 / V) sum t n_x^2 = d K e:
# - honeycomb: 6 bonds per cell of area 3 sqrt3 with sum n_x^2 = 3 (four at
#   +-30 degrees, 3/4 each; two along y): e / sqrt3 = 2 K e, K = 1 / (2 sqrt3).
# - diamond3d: 2 bonds per node of volume a^3 / 8 = 8 / (3 sqrt3), n_x^2 = 1/3:
#   e (2/3) (3 sqrt3 / 8) = e sqrt3 / 4 = 3 K e, K = sqrt3 / 12.
RELAXED_BULK = {
    "honeycomb": (8, 1 / (2 * SQRT3)),
    "honeycomb-x": (8, 1 / (2 * SQRT3)),
    "diamond3d": (2, SQRT3 / 12),
}


@pytest.mark.parametrize("name", sorted(RELAXED_BULK))
def test_non_affine_relaxed_stress_is_pure_pressure(name):
    L, K = RELAXED_BULK[name]
    d = get_unit_cell(name).dim
    F, eps = _mixed_deformation(d, 1e-6)
    net, positions, box, intact, res = _strained_relaxed(name, L, F)
    assert res.iterations > 0  # the affine state is not in equilibrium here
    sigma = d * stress_tensor(positions, box, net, intact)
    expected = K * np.trace(eps) * np.eye(d)
    np.testing.assert_allclose(sigma, expected, rtol=0, atol=1e-4 * np.abs(expected).max())


def test_triangular_uniaxial_stress_in_the_paper_convention():
    """SPEC §2: sigma = (3 sqrt3 / 8) eps for uniaxial strain in y (the
    standard C11 = 3 sqrt3/4 divided by d = 2); sigma_xx = lambda eps / 2."""
    e = 1e-5
    net, positions, box, intact, _ = _strained_relaxed("triangular", 8, np.diag([1.0, 1.0 + e]))
    s = stress_tensor(positions, box, net, intact)
    assert s[1, 1] == pytest.approx(3 * SQRT3 / 8 * e, rel=1e-4)
    assert s[0, 0] == pytest.approx(SQRT3 / 8 * e, rel=1e-4)
    assert abs(s[0, 1]) < 1e-12


@pytest.mark.parametrize("name,L", [("square", 6), ("honeycomb", 8)])
def test_relaxed_simple_shear_stress_vanishes(name, L):
    """Square (no diagonal bonds) and honeycomb (floppy under shear) carry no
    shear stress at linear order: sigma_xy = O(gamma^2) or less after relaxation."""
    gamma = 1e-4
    F = np.eye(2)
    F[0, 1] = gamma  # x -> x + gamma y
    net, positions, box, intact, _ = _strained_relaxed(name, L, F)
    s = 2 * stress_tensor(positions, box, net, intact)
    # a bond family along the shear would give C44 gamma ~ 1e-5
    assert abs(s[0, 1]) < 1e-3 * gamma


@pytest.mark.parametrize("name,L", [("triangular", 8), ("honeycomb", 8), ("fcc", 3)])
def test_stress_is_the_strain_derivative_of_the_energy(name, L):
    """Uniaxial stretch along y: V = V0 (1 + e), so the standard Cauchy stress
    is sigma_yy = (1 / V0) dE/de exactly (at finite strain too, which checks
    that the stress uses the current volume); E is the relaxed energy (by the
    envelope theorem relaxation does not add to dE/de)."""
    d = get_unit_cell(name).dim
    e, h = 1e-2, 1e-5

    def stretched(strain):
        F = np.eye(d)
        F[1, 1] += strain
        return _strained_relaxed(name, L, F, f_rms=1e-11)

    net, pos_p, box_p, intact, _ = stretched(e + h)
    E_plus = energy(pos_p, box_p, net, intact)
    _, pos_m, box_m, _, _ = stretched(e - h)
    E_minus = energy(pos_m, box_m, net, intact)
    _, pos, box, _, _ = stretched(e)
    dE_de = (E_plus - E_minus) / (2 * h)
    V0 = net.volume
    assert dE_de == pytest.approx(V0 * d * stress_tensor(pos, box, net, intact)[1, 1], rel=1e-6)


# --- geometric percolation --------------------------------------------------

@pytest.mark.parametrize("name,p_c", [
    ("square", 0.5),
    ("honeycomb", 1 - 2 * math.sin(math.pi / 18)),
    ("honeycomb-x", 1 - 2 * math.sin(math.pi / 18)),
])
def test_spanning_fraction_crosses_one_half_at_the_bond_percolation_threshold(name, p_c):
    """Exact bond-percolation thresholds (Sykes and Essam 1964): the fraction
    of networks whose intact bonds wrap the y direction rises through 1/2
    around p_c; at L = 24 the window p_c +- 0.06 is wide enough."""

    def spanning_fraction(p):
        hits = 0
        for seed in range(50):
            net = build_network(NetworkSpec(lattice=name, size=24, occupation=p, seed=seed))
            hits += spans(net, np.ones(net.N_in, dtype=bool))
        return hits / 50

    assert spanning_fraction(p_c - 0.06) < 0.5 < spanning_fraction(p_c + 0.06)


# --- command line -----------------------------------------------------------

def test_cli_lattices_table():
    res = CliRunner().invoke(main, ["lattices", "-L", "8"])
    assert res.exit_code == 0, res.output
    rows = {line.split()[0]: line.split() for line in res.output.splitlines()[1:]}
    assert set(rows) == set(LATTICES)
    tr = rows["triangular"]
    assert tr[1] == "TR" and tr[2:5] == ["2", "6", "0.6667"]
    assert tr[-2:] == ["64", "192"]
    assert rows["fcc"][-2:] == [str(4 * 8**3), str(4 * 8**3 * 6)]
    # kagome needs L divisible by 4: at L = 6 its row gives the reason instead
    res = CliRunner().invoke(main, ["lattices", "--size", "6"])
    line = next(ln for ln in res.output.splitlines() if ln.startswith("kagome"))
    assert "multiple of 4" in line
