"""The :class:`Network` record: the arrays the kernels work on."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import NamedTuple

import numpy as np


class Adjacency(NamedTuple):
    """Both-way node-bond adjacency in CSR form (:attr:`Network.adjacency`).

    Node u's entries are ``start[u]:start[u + 1]`` (``start`` int64, length
    N + 1); each entry is a ``neighbour`` (int32) and the ``bond`` (int32)
    joining u to it.  Every bond appears once from each end.  A tuple, so
    ``start, neighbour, bond = network.adjacency`` keeps working.
    """

    start: np.ndarray
    neighbour: np.ndarray
    bond: np.ndarray


#: Boundary conditions (docs/model.md §3).  "periodic": periodic in every direction;
#: "free-x": no bond crosses the x boundary; "constant-area": periodic, with
#: the transverse box shrinking to keep the area (volume) constant;
#: "affine-walls": no bond crosses y, the bottom and top rows of nodes are
#: walls that move affinely in y and are free in x (Zhang et al. 2017).
BOUNDARIES = ("periodic", "free-x", "constant-area", "affine-walls")


@dataclass(frozen=True)
class Network:
    """A spring network in a periodic box (docs/model.md §1).

    All arrays are contiguous with fixed dtypes, so every kernel is compiled
    for one signature only:

    ========================  ===============  ===============================
    ``box``                   (d, d) float64   box matrix, columns = box vectors
    ``positions``             (N, d) float64   node positions at rest
    ``bonds``                 (M, 2) int32     node pairs (i, j), sorted by i
    ``shifts``                (M, d) int8      image of j seen from i
    ``rest_length``           (M,) float64     l0 of each spring
    ``threshold``             (M,) float64     rupture threshold lambda_i
    ========================  ===============  ===============================

    Bonds are in canonical order: i < j for every bond, sorted by i (then j),
    see :func:`canonical_bond_order`.  The minimizer's fused force kernel
    relies on it, and it keeps a pass over the bonds walking node memory in
    order.  Only the bonds kept by the dilution are stored (removed bonds cost no
    memory traffic).  ``lattice`` and ``n_lattice_bonds`` (N_max) describe
    where the network came from; ``N_in`` is the number of bonds at rest.

    The box is upper triangular (LAMMPS convention: its columns are the box
    vectors, so the strictly lower triangle is zero) and every threshold is
    positive and finite; ValueError otherwise.  Two networks are equal when
    all their arrays are equal (``np.array_equal``) and their attributes
    (``lattice``, ``size``, ``z_max``, ``n_lattice_bonds``, ``boundary``;
    not ``metadata``) are; the hash is consistent with that equality.
    """

    box: np.ndarray
    positions: np.ndarray
    bonds: np.ndarray
    shifts: np.ndarray
    rest_length: np.ndarray
    threshold: np.ndarray
    lattice: str = "custom"
    size: int = 0
    z_max: int = 0
    n_lattice_bonds: int = 0
    boundary: str = "periodic"
    metadata: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        d = self.box.shape[0]
        checks = [
            (self.box, (d, d), np.float64),
            (self.positions, (self.positions.shape[0], d), np.float64),
            (self.bonds, (self.bonds.shape[0], 2), np.int32),
            (self.shifts, (self.bonds.shape[0], d), np.int8),
            (self.rest_length, (self.bonds.shape[0],), np.float64),
            (self.threshold, (self.bonds.shape[0],), np.float64),
        ]
        for arr, shape, dtype in checks:
            if arr.shape != shape or arr.dtype != dtype or not arr.flags.c_contiguous:
                raise ValueError(
                    f"network array of shape {arr.shape} / {arr.dtype} does not match {shape} / {np.dtype(dtype)}"
                )

        if np.any(np.tril(self.box, -1) != 0):
            raise ValueError(
                f"box: must be upper triangular (columns are the box vectors, LAMMPS convention), "
                f"got {self.box.tolist()}"
            )
        t = self.threshold
        bad = ~((t > 0) & (t < np.inf))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"threshold: every rupture threshold must be positive and finite; "
                f"{int(bad.sum())} of {t.size} are not (bond {k}: {t[k]})"
            )

        i, j = self.bonds[:, 0], self.bonds[:, 1]
        if self.N_in and (np.any(i >= j) or np.any(np.diff(i) < 0) or i[0] < 0 or j.max() >= self.n_nodes):
            raise ValueError("bonds must be in canonical order (i < j, sorted by i); see canonical_bond_order")

    def __eq__(self, other):
        if other is self:
            return True
        if type(other) is not type(self):
            return NotImplemented
        for f in fields(self):
            if not f.compare:
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    def __hash__(self):
        # consistent with __eq__: equal networks have equal attributes,
        # shapes and (same shape, same summation order) equal sums; the
        # thresholds are positive and finite, so no -0.0 or NaN can differ
        return hash((
            self.lattice, self.size, self.z_max, self.n_lattice_bonds, self.boundary,
            self.box.shape, self.positions.shape, self.bonds.shape,
            int(self.bonds.sum(dtype=np.int64)), int(self.shifts.sum(dtype=np.int64)),
            float(self.threshold.sum()),
        ))

    @cached_property
    def bond_start(self) -> np.ndarray:
        """CSR offsets: the bonds whose first node is i are bond_start[i]:bond_start[i+1]."""
        return np.searchsorted(self.bonds[:, 0], np.arange(self.n_nodes + 1)).astype(np.int64)

    @cached_property
    def adjacency(self) -> "Adjacency":
        """Both-way bond adjacency in CSR form, an :class:`Adjacency`
        ``(start, neighbour, bond)``: node u's entries are
        ``start[u]:start[u + 1]``, each a neighbour and the bond joining them
        (every bond appears once from each end)."""
        m = self.N_in
        i = self.bonds[:, 0].astype(np.int64)
        j = self.bonds[:, 1].astype(np.int64)
        ends = np.concatenate([i, j])
        order = np.argsort(ends, kind="stable")
        neighbour = np.concatenate([j, i])[order].astype(np.int32)
        bond = np.concatenate([np.arange(m), np.arange(m)])[order].astype(np.int32)
        start = np.zeros(self.n_nodes + 1, np.int64)
        np.cumsum(np.bincount(ends, minlength=self.n_nodes), out=start[1:])
        return Adjacency(start, neighbour, bond)

    @cached_property
    def walls(self) -> tuple[np.ndarray, np.ndarray]:
        """(bottom, top) node ids: the rows of smallest and largest y at rest
        (the walls of the ``affine-walls`` boundary)."""
        y = self.positions[:, 1]
        tol = 1e-6
        return np.flatnonzero(y < y.min() + tol), np.flatnonzero(y > y.max() - tol)

    @property
    def dim(self) -> int:
        return self.box.shape[0]

    @property
    def n_nodes(self) -> int:
        return self.positions.shape[0]

    @property
    def N_in(self) -> int:
        """Number of intact bonds at rest, N_in."""
        return self.bonds.shape[0]

    @property
    def volume(self) -> float:
        return float(abs(np.linalg.det(self.box)))

    @property
    def mean_threshold(self) -> float:
        return float(self.threshold.mean()) if self.N_in else float("nan")


def bond_vectors_at_rest(box: np.ndarray, positions: np.ndarray, bonds: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """Bond vectors r_ij = x_j + H s_ij - x_i (NumPy; for construction and tests)."""
    return positions[bonds[:, 1]] + shifts.astype(np.float64) @ box.T - positions[bonds[:, 0]]


def canonical_bond_order(bonds: np.ndarray, shifts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orient every bond from the lower to the higher node id (negating its
    image shift when flipped) and sort by (i, j), stably.

    Returns ``(order, bonds, shifts)``: ``order[k]`` is the input index of
    output bond k, so per-bond data given in input order is ``data[order]``.
    Raises ValueError for a bond joining a node to itself.
    """
    bonds = np.array(bonds, dtype=np.int64)
    shifts = np.array(shifts, dtype=np.int64)
    if np.any(bonds[:, 0] == bonds[:, 1]):
        raise ValueError("a bond joins a node to its own periodic image")
    flip = bonds[:, 0] > bonds[:, 1]
    bonds[flip] = bonds[flip][:, ::-1]
    shifts[flip] = -shifts[flip]
    order = np.lexsort((bonds[:, 1], bonds[:, 0]))
    return (
        order,
        np.ascontiguousarray(bonds[order].astype(np.int32)),
        np.ascontiguousarray(shifts[order].astype(np.int8)),
    )
