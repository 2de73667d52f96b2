"""Energy minimization behind one result type (docs/model.md §4)."""

from .fire import FireOptions, RelaxResult, relax

__all__ = ["FireOptions", "RelaxResult", "relax"]
