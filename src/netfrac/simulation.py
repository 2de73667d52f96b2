"""One run from parameters to result: network -> protocol -> records -> observables.

This is the Python API the CLI wraps::

    from netfrac import NetworkSpec, ProtocolOptions, simulate, write_run
    result = simulate(NetworkSpec(size=32, occupation=0.65, seed=1))
    print(result.observables["sigma_c"])
    write_run("run.h5", result)

Long runs can checkpoint (:class:`Checkpointing`) and :func:`resume` after a
kill; the resumed run's records are identical to an uninterrupted run's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Callable, Iterable

from . import __version__
from .network import Network, NetworkSpec, build_network
from .observables import RunRecords, compute_observables
from .protocol import BreakRecord, EndRecord, ProtocolOptions, ProtocolState, StepRecord, quasistatic
from .results import RunResult, records_to_columns

Observer = Callable[[object, ProtocolState], None]


@dataclass(frozen=True, kw_only=True)
class Checkpointing:
    """Write a checkpoint to ``path`` at the first step record after
    ``every_breaks`` more bonds broke or ``every_seconds`` passed (either;
    ``None`` disables that trigger).  Checkpoints are taken only at step
    records, where the protocol state is complete."""

    path: Path
    every_breaks: int | None = 50
    every_seconds: float | None = 300.0


def simulate(
    spec: NetworkSpec = NetworkSpec(),
    options: ProtocolOptions = ProtocolOptions(),
    *,
    network: Network | None = None,
    source: dict | None = None,
    observers: Iterable[Observer] = (),
    checkpoint: Checkpointing | None = None,
) -> RunResult:
    """Run the quasi-static protocol on the network of ``spec`` to failure.

    ``network`` replaces the generated network (e.g. one read from a LAMMPS
    data file; its thresholds are then already set); ``source`` describes
    where it came from and is stored with the parameters.  Each observer is
    called as ``observer(record, state)`` for every record the protocol
    yields.  The result is a pure function of (spec, options, network).
    """
    if network is None:
        network = build_network(spec)
    parameters = {
        "network": spec.to_dict(),
        "protocol": options.to_dict(),
        "source": source or {"kind": "generated"},
    }
    return _drive(parameters, network, options, ProtocolState.at_rest(network), [], [], 0.0, observers, checkpoint)


def resume(checkpoint_file, *, observers: Iterable[Observer] = (), checkpoint: Checkpointing | None = None) -> RunResult:
    """Continue the run saved in ``checkpoint_file`` to its end."""
    from .io.checkpoint import read_checkpoint

    parameters, network, steps, breaks, state, elapsed = read_checkpoint(checkpoint_file)
    options = ProtocolOptions.from_dict(parameters["protocol"])
    return _drive(parameters, network, options, state, _records(steps, StepRecord), _records(breaks, BreakRecord),
                  elapsed, observers, checkpoint)


def _records(columns: dict, cls) -> list:
    names = [f.name for f in fields(cls)]
    types = [int if columns[n].dtype.kind in "iu" else float for n in names]
    return [cls(*(t(v) for t, v in zip(types, row))) for row in zip(*(columns[n] for n in names))]


def _drive(parameters, network, options, state, steps, breaks, elapsed0, observers, checkpoint) -> RunResult:
    observers = list(observers)
    t0 = time.perf_counter()
    last_ckpt_time, last_ckpt_broken = t0, state.n_broken
    end = EndRecord("failed", "the protocol ended without a final record")
    for rec in quasistatic(network, options, state):
        if isinstance(rec, StepRecord):
            steps.append(rec)
        elif isinstance(rec, BreakRecord):
            breaks.append(rec)
        else:
            end = rec
        for obs in observers:
            obs(rec, state)
        if checkpoint is not None and isinstance(rec, StepRecord) and state.end is None:
            now = time.perf_counter()
            due_breaks = checkpoint.every_breaks is not None and state.n_broken - last_ckpt_broken >= checkpoint.every_breaks
            due_time = checkpoint.every_seconds is not None and now - last_ckpt_time >= checkpoint.every_seconds
            if due_breaks or due_time:
                from .io.checkpoint import write_checkpoint

                write_checkpoint(
                    checkpoint.path, parameters=parameters, network=network,
                    steps=records_to_columns(steps, StepRecord), breaks=records_to_columns(breaks, BreakRecord),
                    state=state, elapsed=elapsed0 + now - t0,
                )
                last_ckpt_time, last_ckpt_broken = now, state.n_broken
    wall = elapsed0 + time.perf_counter() - t0
    step_cols = records_to_columns(steps, StepRecord)
    break_cols = records_to_columns(breaks, BreakRecord)
    observables = compute_observables(
        RunRecords.from_columns(step_cols, break_cols),
        n_in=network.N_in,
        mean_threshold=network.mean_threshold,
        failed=end.status == "completed",
    )
    return RunResult(
        parameters=parameters,
        network=network,
        steps=step_cols,
        breaks=break_cols,
        final_positions=state.positions,
        final_box=state.box,
        final_intact=state.intact,
        final_strain=state.strain,
        observables=observables,
        status=end.status,
        reason=end.reason,
        seed=int(parameters["network"]["seed"]),
        version=__version__,
        timing={
            "wall_seconds": wall,
            "relaxations": state.relaxations,
            "iterations": state.iterations,
            "local_relaxations": state.local_relaxations,
        },
    )
