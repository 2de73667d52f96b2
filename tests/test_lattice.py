import numpy as np
import pytest

from netfrac.errors import ParameterError
from netfrac.lattice import build_lattice
from netfrac.network.network import bond_vectors_at_rest


@pytest.mark.parametrize("L", [4, 6, 16])
def test_triangular_geometry(L):
    lat = build_lattice("triangular", L)
    assert lat.n_nodes == L * L
    # 3 bonds per node (z_max / 2)
    assert lat.n_bonds == 3 * L * L
    coordination = np.bincount(lat.bonds.ravel(), minlength=lat.n_nodes)
    assert np.all(coordination == 6)
    r = bond_vectors_at_rest(lat.box, lat.positions, lat.bonds, lat.shifts)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, rtol=0, atol=1e-12)
    # the box: L x L sqrt(3)/2
    np.testing.assert_allclose(np.diag(lat.box), [L, L * np.sqrt(3) / 2])
    # positions inside the box
    assert np.all(lat.positions >= 0) and np.all(lat.positions < np.diag(lat.box))


def test_no_duplicate_bonds_and_consistent_images():
    lat = build_lattice("triangular", 6)
    assert np.all(lat.bonds[:, 0] < lat.bonds[:, 1])
    key = {(int(i), int(j), tuple(int(v) for v in s)) for (i, j), s in zip(lat.bonds, lat.shifts)}
    assert len(key) == lat.n_bonds
    # the stored shift is the minimum image: |r| = 1 and no other image is as short
    r = bond_vectors_at_rest(lat.box, lat.positions, lat.bonds, lat.shifts)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            if dx == dy == 0:
                continue
            other = r + lat.box @ np.array([dx, dy], float)
            assert np.all(np.linalg.norm(other, axis=1) > 1.5)


def test_bond_directions_are_the_three_lattice_directions():
    lat = build_lattice("triangular", 8)
    r = bond_vectors_at_rest(lat.box, lat.positions, lat.bonds, lat.shifts)
    # fold the direction to [0, pi)
    angle = np.mod(np.degrees(np.arctan2(r[:, 1], r[:, 0])), 180.0)
    counts = {a: int(np.sum(np.isclose(angle, a, atol=1e-9))) for a in (0.0, 60.0, 120.0)}
    assert counts == {0.0: lat.n_nodes, 60.0: lat.n_nodes, 120.0: lat.n_nodes}


def test_nodes_are_row_major_and_bonds_sorted():
    lat = build_lattice("triangular", 8)
    y = lat.positions[:, 1]
    assert np.all(np.diff(y) >= 0)
    assert np.all(np.diff(lat.bonds[:, 0]) >= 0)


@pytest.mark.parametrize("L", [3, 7, 2, 0, -4])
def test_bad_sizes_name_the_parameter(L):
    with pytest.raises(ParameterError, match="size"):
        build_lattice("triangular", L)


def test_unknown_lattice():
    with pytest.raises(ParameterError, match="lattice"):
        build_lattice("pentagonal", 8)
