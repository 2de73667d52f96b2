"""Lattices built from unit-cell descriptions.

A :class:`UnitCell` is an orthorhombic cell with a basis of nodes and a list of
nearest-neighbour bonds ``(a, b, offset)``: the node of basis ``a`` in cell
``c`` is bonded to the node of basis ``b`` in cell ``c + offset``.  Replicating
the cell on a periodic grid gives a :class:`LatticeGraph`: node positions in a
periodic box and bonds ``(i, j, shift)``, where ``shift`` is the periodic image
of ``j`` seen from ``i`` in units of the box vectors, so the bond vector is
``r_ij = x_j + H @ shift - x_i`` with ``H`` the box matrix.

Nodes are numbered row by row (sorted by z, then y, then x) and bonds sorted by
their first node, so that a pass over the bonds touches node memory almost
sequentially (memory locality is what bounds the force kernel).

Adding a lattice is adding one factory to :data:`LATTICES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import ParameterError


@dataclass(frozen=True)
class UnitCell:
    """An orthorhombic unit cell with a basis and its nearest-neighbour bonds.

    Attributes
    ----------
    name : lattice name (as used on the command line).
    cell : (d,) cell edge lengths.
    basis : (nb, d) Cartesian basis positions inside the cell.
    bonds : tuples ``(a, b, offset)``; each lattice bond listed exactly once.
    z_max : coordination number of the undiluted lattice.
    cells_per_size : maps the user's size L to the number of cells along each
        axis (SPEC §1 fixes how many nodes "L" means for each lattice).
    size_rule : checks L and returns an error message, or ``None`` if L is fine.
    """

    name: str
    cell: tuple[float, ...]
    basis: tuple[tuple[float, ...], ...]
    bonds: tuple[tuple[int, int, tuple[int, ...]], ...]
    z_max: int
    cells_per_size: Callable[[int], tuple[int, ...]] = field(repr=False)
    size_rule: Callable[[int], str | None] = field(repr=False)

    @property
    def dim(self) -> int:
        return len(self.cell)

    @property
    def p_iso(self) -> float:
        """Maxwell isostatic occupation p_iso = 2 d / z_max."""
        return 2.0 * self.dim / self.z_max


@dataclass(frozen=True)
class LatticeGraph:
    """An undiluted periodic lattice: geometry only.

    ``box`` is the (d, d) box matrix whose columns are the box vectors;
    ``positions`` (N, d) float64 lie inside the box; ``bonds`` (M, 2) int32;
    ``shifts`` (M, d) int8 periodic image of the second node seen from the first.
    """

    name: str
    size: int
    box: np.ndarray
    positions: np.ndarray
    bonds: np.ndarray
    shifts: np.ndarray
    z_max: int

    @property
    def dim(self) -> int:
        return self.positions.shape[1]

    @property
    def n_nodes(self) -> int:
        return self.positions.shape[0]

    @property
    def n_bonds(self) -> int:
        return self.bonds.shape[0]


def _even_at_least(minimum: int) -> Callable[[int], str | None]:
    def rule(L: int) -> str | None:
        if L < minimum:
            return f"must be at least {minimum} (got {L})"
        if L % 2:
            return f"must be even for this lattice (got {L})"
        return None

    return rule


def _triangular() -> UnitCell:
    # Rectangular cell of two rows: row 0 at y = 0, row 1 at y = sqrt(3)/2
    # shifted by 1/2, so L x L nodes need L/2 cells along y (L even).
    h = math.sqrt(3.0) / 2.0
    return UnitCell(
        name="triangular",
        cell=(1.0, 2.0 * h),
        basis=((0.0, 0.0), (0.5, h)),
        bonds=(
            (0, 0, (1, 0)),
            (0, 1, (0, 0)),
            (0, 1, (-1, 0)),
            (1, 1, (1, 0)),
            (1, 0, (0, 1)),
            (1, 0, (1, 1)),
        ),
        z_max=6,
        cells_per_size=lambda L: (L, L // 2),
        size_rule=_even_at_least(4),
    )


#: Registered lattices: name -> factory of its :class:`UnitCell`.
LATTICES: dict[str, Callable[[], UnitCell]] = {
    "triangular": _triangular,
}


def get_unit_cell(name: str) -> UnitCell:
    try:
        return LATTICES[name]()
    except KeyError:
        raise ParameterError(
            "lattice", f"unknown lattice {name!r}; known: {', '.join(sorted(LATTICES))}"
        ) from None


def build_lattice(name: str, size: int) -> LatticeGraph:
    """Replicate the unit cell of lattice ``name`` for the user size ``size`` (L)."""
    uc = get_unit_cell(name)
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ParameterError("size", f"must be an integer (got {size!r})")
    size = int(size)
    msg = uc.size_rule(size)
    if msg:
        raise ParameterError("size", f"L {msg}")

    d = uc.dim
    ncell = np.array(uc.cells_per_size(size), dtype=np.int64)
    cell = np.array(uc.cell, dtype=np.float64)
    basis = np.array(uc.basis, dtype=np.float64)
    nb = basis.shape[0]

    # All cell indices, C order over axes (x fastest after the transpose below).
    grids = np.meshgrid(*[np.arange(n) for n in ncell], indexing="ij")
    cells = np.stack([g.ravel() for g in grids], axis=1)  # (ncells, d)
    ncells = cells.shape[0]
    pos = (cells[:, None, :] * cell[None, None, :] + basis[None, :, :]).reshape(-1, d)

    # Row-major node order: sort by the last coordinate first (z, y, then x).
    keys = tuple(np.round(pos[:, k], 9) for k in range(d))
    order = np.lexsort(keys)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    positions = np.ascontiguousarray(pos[order])

    def node_id(c: np.ndarray, a: int) -> np.ndarray:
        flat = np.ravel_multi_index(tuple(c.T), tuple(ncell))
        return rank[flat * nb + a]

    bi, bj, bs = [], [], []
    for a, b, off in uc.bonds:
        target = cells + np.array(off, dtype=np.int64)
        shift = np.floor_divide(target, ncell)
        wrapped = target - shift * ncell
        bi.append(node_id(cells, a))
        bj.append(node_id(wrapped, b))
        bs.append(shift)
    i = np.concatenate(bi)
    j = np.concatenate(bj)
    s = np.concatenate(bs)
    # Orient every bond from the lower to the higher node id, then sort.
    flip = i > j
    i[flip], j[flip] = j[flip], i[flip].copy()
    s[flip] = -s[flip]
    order_b = np.lexsort((j, i))
    bonds = np.ascontiguousarray(np.stack([i[order_b], j[order_b]], axis=1).astype(np.int32))
    shifts = np.ascontiguousarray(s[order_b].astype(np.int8))
    box = np.diag(ncell * cell).astype(np.float64)
    assert bonds.shape[0] == ncells * len(uc.bonds)
    return LatticeGraph(
        name=uc.name,
        size=size,
        box=box,
        positions=positions,
        bonds=bonds,
        shifts=shifts,
        z_max=uc.z_max,
    )
