"""Lattice geometry: unit cells, replication, bond lists with image shifts.

Geometry only; no physics, no randomness.  See :mod:`netfrac.lattice.unitcell`.
"""

from .unitcell import LATTICES, LatticeGraph, UnitCell, build_lattice, canonical_lattice_name, get_unit_cell

__all__ = ["canonical_lattice_name", "LATTICES", "LatticeGraph", "UnitCell", "build_lattice", "get_unit_cell"]
