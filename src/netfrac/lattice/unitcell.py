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

Registered lattices (:data:`LATTICES`; nodes N for the user size L):

==============  ======  =====  ========  ==========================
name            alias   z_max  N         L
==============  ======  =====  ========  ==========================
triangular      TR      6      L^2       even, >= 4
square          SQ      4      L^2       >= 3
diamond2d       D2      4      L^2       even, >= 4
honeycomb       HC      3      L^2       even, >= 4 (bonds along y)
honeycomb-x     HC-X    3      L^2       even, >= 4 (bonds along x)
kagome                  4      3 L^2/4   multiple of 4
fcc             FCC     12     4 L^3     >= 2
diamond3d       D3      4      8 L^3     >= 1
cubic           SC      6      L^3       >= 3
==============  ======  =====  ========  ==========================

Names are looked up case-insensitively, aliases included
(:data:`LATTICE_ALIASES`); the canonical name is what a
:class:`LatticeGraph` stores.  Adding a lattice is adding one factory to
:data:`LATTICES`.
"""

from __future__ import annotations

import itertools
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
        axis (docs/model.md §1 fixes how many nodes "L" means for each lattice).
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

    def n_cells(self, L: int) -> int:
        """Number of unit cells of the lattice of size L."""
        return math.prod(self.cells_per_size(L))

    def n_nodes(self, L: int) -> int:
        """Number of nodes N of the lattice of size L (without building it)."""
        return self.n_cells(L) * len(self.basis)

    def n_bonds(self, L: int) -> int:
        """Number of bonds N_max = N z_max / 2 of the undiluted lattice of size L."""
        return self.n_cells(L) * len(self.bonds)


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


def _size_rule(minimum: int, multiple: int = 1) -> Callable[[int], str | None]:
    """A size rule: L >= ``minimum`` and L a multiple of ``multiple``.

    Each lattice's ``minimum`` is the smallest L whose box exceeds twice the
    bond length along every axis: below that a bond can join a node to its
    own image or two bonds can join the same pair of nodes through different
    images, and the stored shift is no longer the unique minimum image.
    """

    def rule(L: int) -> str | None:
        if L < minimum:
            return f"must be at least {minimum} (got {L})"
        if L % multiple:
            kind = "even" if multiple == 2 else f"a multiple of {multiple}"
            return f"must be {kind} for this lattice (got {L})"
        return None

    return rule


def _nearest_neighbour_bonds(
    cell: tuple[float, ...], basis: tuple[tuple[float, ...], ...], distance: float = 1.0
) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
    """All bonds of length ``distance`` between basis nodes of neighbouring
    cells, each listed once as ``(a, b, offset)``.

    Used for the 3D cells, whose bond tables (24 entries for FCC) are error-prone
    to write by hand.  A bond and its reverse ``(b, a, -offset)`` are the same
    bond: the one kept has a < b, or a == b and the first nonzero offset
    component positive.  Offsets in {-1, 0, 1} suffice because every cell edge
    is at least ``distance`` and the basis lies inside the cell.
    """
    c = np.asarray(cell, dtype=np.float64)
    x = np.asarray(basis, dtype=np.float64)
    d = c.size
    found = []
    for a in range(len(x)):
        for b in range(a, len(x)):
            for off in itertools.product((-1, 0, 1), repeat=d):
                if a == b and off <= (0,) * d:
                    continue  # the self-image (0) or the reverse of a kept bond
                r = x[b] + np.asarray(off) * c - x[a]
                if abs(np.linalg.norm(r) - distance) < 1e-9:
                    found.append((a, b, tuple(off)))
    return tuple(found)


def _swap_xy(uc: UnitCell, name: str) -> UnitCell:
    """``uc`` with the x and y axes exchanged (a 2D cell mirrored about the
    diagonal; for the honeycomb this is the 90-degree rotation of the lattice).
    The cell counts per axis are exchanged too, so the box is mirrored as a whole."""
    counts = uc.cells_per_size
    return UnitCell(
        name=name,
        cell=(uc.cell[1], uc.cell[0]),
        basis=tuple((y, x) for x, y in uc.basis),
        bonds=tuple((a, b, (off[1], off[0])) for a, b, off in uc.bonds),
        z_max=uc.z_max,
        cells_per_size=lambda L: tuple(reversed(counts(L))),
        size_rule=uc.size_rule,
    )


def _triangular() -> UnitCell:
    """Triangular lattice (TR), z_max = 6: L x L nodes, L even, L >= 4.

    Rectangular cell 1 x sqrt(3) with two nodes, (0, 0) and (1/2, sqrt(3)/2):
    rows at spacing sqrt(3)/2, odd rows shifted by 1/2.  L x L/2 cells, box
    L x L sqrt(3)/2 (docs/model.md §1).
    """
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
        size_rule=_size_rule(4, 2),
    )


def _square() -> UnitCell:
    """Square lattice (SQ), z_max = 4: L x L nodes, L >= 3.

    Unit cell 1 x 1 with one node at the origin; bonds along x and y, so one
    bond family lies along the load axis.  L x L cells, box L x L.
    """
    return UnitCell(
        name="square",
        cell=(1.0, 1.0),
        basis=((0.0, 0.0),),
        bonds=((0, 0, (1, 0)), (0, 0, (0, 1))),
        z_max=4,
        cells_per_size=lambda L: (L, L),
        size_rule=_size_rule(3),
    )


def _diamond2d() -> UnitCell:
    """2D diamond lattice (D2): the square lattice rotated by 45 degrees,
    z_max = 4.  L x L nodes, L even, L >= 4.

    Square cell of edge sqrt(2) with two nodes, (0, 0) and
    (sqrt(2)/2, sqrt(2)/2); every bond lies along a diagonal.  A row of
    constant y holds one node per cell at spacing sqrt(2), and rows are
    sqrt(2)/2 apart, so L nodes per row and L rows take L x L/2 cells:
    box L sqrt(2) x L / sqrt(2) (like the triangular lattice, L counts the
    nodes of a row and the rows).
    """
    s = math.sqrt(2.0)
    h = s / 2.0
    return UnitCell(
        name="diamond2d",
        cell=(s, s),
        basis=((0.0, 0.0), (h, h)),
        # the four diagonal neighbours of the corner node are centre nodes
        bonds=(
            (0, 1, (0, 0)),
            (0, 1, (-1, 0)),
            (0, 1, (0, -1)),
            (0, 1, (-1, -1)),
        ),
        z_max=4,
        cells_per_size=lambda L: (L, L // 2),
        size_rule=_size_rule(4, 2),
    )


def _honeycomb() -> UnitCell:
    """Honeycomb lattice (HC), z_max = 3, one bond family parallel to y (the
    load axis).  L x L nodes, L even, L >= 4.

    Rectangular cell sqrt(3) x 3 with four nodes: (0, 0), (sqrt(3)/2, 1/2),
    (sqrt(3)/2, 3/2), (0, 2); the bonds 0-3 (through the y boundary of the
    cell) and 1-2 are vertical, the other four at +-30 degrees from x.
    L/2 x L/2 cells, box (sqrt(3)/2) L x (3/2) L.
    """
    r = math.sqrt(3.0) / 2.0
    return UnitCell(
        name="honeycomb",
        cell=(2.0 * r, 3.0),
        basis=((0.0, 0.0), (r, 0.5), (r, 1.5), (0.0, 2.0)),
        bonds=(
            (0, 3, (0, -1)),
            (0, 1, (0, 0)),
            (0, 1, (-1, 0)),
            (1, 2, (0, 0)),
            (2, 3, (0, 0)),
            (2, 3, (1, 0)),
        ),
        z_max=3,
        cells_per_size=lambda L: (L // 2, L // 2),
        size_rule=_size_rule(4, 2),
    )


def _honeycomb_x() -> UnitCell:
    """Honeycomb lattice with one bond family parallel to x (HC rotated by 90
    degrees), z_max = 3.  L x L nodes, L even, L >= 4.

    Rectangular cell 3 x sqrt(3) with four nodes: (0, 0), (1/2, sqrt(3)/2),
    (3/2, sqrt(3)/2), (2, 0).  L/2 x L/2 cells, box (3/2) L x (sqrt(3)/2) L.
    """
    return _swap_xy(_honeycomb(), "honeycomb-x")


def _kagome() -> UnitCell:
    """Kagome lattice, z_max = 4 (isostatic in 2D): 3 L^2 / 4 nodes, L a
    multiple of 4, L >= 4.

    Rectangular cell 2 x 2 sqrt(3) with six nodes: (0, 0), (1, 0),
    (1/2, sqrt(3)/2), (0, sqrt(3)), (1, sqrt(3)), (3/2, 3 sqrt(3)/2).  Full
    lines of nodes at spacing 1 run along 0, 60 and 120 degrees; every node
    sits on two of them.  L/2 x L/4 cells, box L x L sqrt(3)/2: the box of the
    triangular lattice of the same L, with a quarter of its nodes removed, so
    N = 3 L^2 / 4 and 3 L^2 / 2 bonds.
    """
    h = math.sqrt(3.0) / 2.0
    return UnitCell(
        name="kagome",
        cell=(2.0, 4.0 * h),
        basis=((0.0, 0.0), (1.0, 0.0), (0.5, h), (0.0, 2.0 * h), (1.0, 2.0 * h), (1.5, 3.0 * h)),
        bonds=(
            # horizontal lines at y = 0 and y = sqrt(3)
            (0, 1, (0, 0)),
            (1, 0, (1, 0)),
            (3, 4, (0, 0)),
            (4, 3, (1, 0)),
            # the up-triangle 0-1-2 and the down-triangle 2-3-4
            (0, 2, (0, 0)),
            (1, 2, (0, 0)),
            (2, 3, (0, 0)),
            (2, 4, (0, 0)),
            # node 5 joins the line at y = sqrt(3) below and y = 2 sqrt(3) above
            (4, 5, (0, 0)),
            (3, 5, (-1, 0)),
            (5, 1, (0, 1)),
            (5, 0, (1, 1)),
        ),
        z_max=4,
        cells_per_size=lambda L: (L // 2, L // 4),
        size_rule=_size_rule(4, 4),
    )


def _fcc() -> UnitCell:
    """Face-centred cubic lattice (FCC), z_max = 12: 4 L^3 nodes, L >= 2.

    Cubic cell of edge sqrt(2) (nearest-neighbour distance 1) with four
    nodes, the corner (0, 0, 0) and the face centres (a/2, a/2, 0),
    (a/2, 0, a/2), (0, a/2, a/2).  L^3 cells, box L sqrt(2) on each side.
    """
    a = math.sqrt(2.0)
    h = a / 2.0
    cell = (a, a, a)
    basis = ((0.0, 0.0, 0.0), (h, h, 0.0), (h, 0.0, h), (0.0, h, h))
    return UnitCell(
        name="fcc",
        cell=cell,
        basis=basis,
        bonds=_nearest_neighbour_bonds(cell, basis),
        z_max=12,
        cells_per_size=lambda L: (L, L, L),
        size_rule=_size_rule(2),
    )


def _diamond3d() -> UnitCell:
    """3D diamond lattice (D3), z_max = 4: 8 L^3 nodes, L >= 1.

    Cubic cell of edge a = 4 / sqrt(3) (nearest-neighbour distance
    a sqrt(3) / 4 = 1) with eight nodes: the FCC basis and the same shifted by
    (a/4, a/4, a/4); each node has four tetrahedral neighbours of the other
    sublattice.  L^3 cells, box L a on each side (a = 2.31 > 2 already
    separates every bond from its images at L = 1).
    """
    a = 4.0 / math.sqrt(3.0)
    h, q = a / 2.0, a / 4.0
    fcc = ((0.0, 0.0, 0.0), (h, h, 0.0), (h, 0.0, h), (0.0, h, h))
    basis = fcc + tuple((x + q, y + q, z + q) for x, y, z in fcc)
    cell = (a, a, a)
    return UnitCell(
        name="diamond3d",
        cell=cell,
        basis=basis,
        bonds=_nearest_neighbour_bonds(cell, basis),
        z_max=4,
        cells_per_size=lambda L: (L, L, L),
        size_rule=_size_rule(1),
    )


def _cubic() -> UnitCell:
    """Simple cubic lattice (SC), z_max = 6: L^3 nodes, L >= 3.

    Unit cube with one node at the origin; bonds along x, y and z.  L^3
    cells, box L on each side.
    """
    return UnitCell(
        name="cubic",
        cell=(1.0, 1.0, 1.0),
        basis=((0.0, 0.0, 0.0),),
        bonds=((0, 0, (1, 0, 0)), (0, 0, (0, 1, 0)), (0, 0, (0, 0, 1))),
        z_max=6,
        cells_per_size=lambda L: (L, L, L),
        size_rule=_size_rule(3),
    )


#: Registered lattices: canonical name -> factory of its :class:`UnitCell`.
LATTICES: dict[str, Callable[[], UnitCell]] = {
    "triangular": _triangular,
    "square": _square,
    "diamond2d": _diamond2d,
    "honeycomb": _honeycomb,
    "honeycomb-x": _honeycomb_x,
    "kagome": _kagome,
    "fcc": _fcc,
    "diamond3d": _diamond3d,
    "cubic": _cubic,
}

#: Other accepted names (lower case) -> canonical name: the reference paper's
#: abbreviations and a few spellings.  Lookup is case-insensitive.
LATTICE_ALIASES: dict[str, str] = {
    "tr": "triangular",
    "sq": "square",
    "d2": "diamond2d",
    "hc": "honeycomb",
    "hc-x": "honeycomb-x",
    "d3": "diamond3d",
    "sc": "cubic",
}


def canonical_lattice_name(name: str) -> str:
    """The canonical name of lattice ``name`` (case-insensitive, aliases resolved).

    Raises :class:`~netfrac.errors.ParameterError` for an unknown name.
    """
    if not isinstance(name, str):
        raise ParameterError("lattice", f"must be a name (got {name!r})")
    key = name.strip().lower()
    key = LATTICE_ALIASES.get(key, key)
    if key not in LATTICES:
        known = ", ".join(list(LATTICES) + [a.upper() for a in LATTICE_ALIASES])
        raise ParameterError("lattice", f"unknown lattice {name!r}; known: {known}")
    return key


def get_unit_cell(name: str) -> UnitCell:
    """The :class:`UnitCell` of lattice ``name`` (a canonical name or an alias,
    any case); its ``name`` is the canonical one."""
    return LATTICES[canonical_lattice_name(name)]()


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
