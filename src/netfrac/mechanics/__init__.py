"""Energy, forces and stress of a spring network (SPEC §2)."""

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
