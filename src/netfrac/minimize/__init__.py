"""Energy minimization behind one result type (SPEC §4)."""

from .fire import FireOptions, RelaxResult, relax

__all__ = ["FireOptions", "RelaxResult", "relax"]
