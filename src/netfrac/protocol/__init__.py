"""Strain stepping, breaking and failure (docs/model.md §5); yields records, does no I/O."""

from .connectivity import spans
from .quasistatic import ProtocolOptions, ProtocolState, quasistatic
from .records import BreakRecord, EndRecord, StepRecord

__all__ = [
    "BreakRecord",
    "EndRecord",
    "ProtocolOptions",
    "ProtocolState",
    "StepRecord",
    "quasistatic",
    "spans",
]
