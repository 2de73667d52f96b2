"""Energy, forces and stress of a spring network (docs/model.md §2)."""

from .springs import (
    bond_ratio,
    bond_strains,
    energy,
    energy_forces,
    max_ratio,
    stress,
    stress_tensor,
)

__all__ = ["bond_ratio", "bond_strains", "energy", "energy_forces", "max_ratio", "stress", "stress_tensor"]
