"""Records the protocol emits (docs/model.md §5), one dataclass per kind.

Field names are the paper's quantities; the run file stores each field as one
column, so these classes are also the schema of ``/records`` in the run file.
"""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class StepRecord:
    """One accepted strain step.

    strain:      eps after the step.
    stress_pre:  sigma of the relaxed state right after the strain increment,
                 before any bond broke at this strain.
    stress:      sigma after the avalanche at this strain has ended (equal to
                 ``stress_pre`` when nothing broke).  (strain, stress) is
                 "the per-step curve".
    energy:      elastic energy H of the final relaxed state at this strain.
    n_broken:    bonds broken so far (cumulative).
    iterations:  minimizer iterations of the accepted strain relaxation.
    n_rejected:  refinement tries rejected (undone) before this step.
    rejected_iterations: minimizer iterations spent in those tries.
    """

    strain: float
    stress_pre: float
    stress: float
    energy: float
    n_broken: int
    iterations: int
    n_rejected: int
    rejected_iterations: int


@dataclass(frozen=True)
class BreakRecord:
    """One bond break (one at a time, at fixed strain).

    bond:          index of the broken bond in the network's bond arrays.
    ratio:         its strain/threshold ratio r = s / lambda (> 1) when it broke.
    stress_before: sigma of the relaxed state it broke in.
    stress_after:  sigma after re-relaxing without it.
    iterations:    minimizer iterations of that re-relaxation.
    n_broken:      bonds broken so far, this one included.
    """

    strain: float
    bond: int
    ratio: float
    stress_before: float
    stress_after: float
    iterations: int
    n_broken: int


@dataclass(frozen=True)
class EndRecord:
    """The run ended: ``status`` is "completed" (the network failed),
    "stopped" (a stop option was reached) or "failed" (the simulation could
    not go on, e.g. a relaxation did not converge); ``reason`` says why."""

    status: str
    reason: str


def columns(cls) -> list[str]:
    return [f.name for f in fields(cls)]
