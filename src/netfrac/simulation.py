"""One run from parameters to result: network -> protocol -> records -> observables.

This is the Python API the CLI wraps::

    from netfrac import NetworkSpec, ProtocolOptions, simulate, write_run
    result = simulate(NetworkSpec(size=32, occupation=0.65, seed=1))
    print(result.observables["sigma_c"])
    write_run("run.h5", result)
"""

from __future__ import annotations

import time
from typing import Callable, Iterable

from . import __version__
from .network import Network, NetworkSpec, build_network
from .observables import RunRecords, compute_observables
from .protocol import BreakRecord, EndRecord, ProtocolOptions, ProtocolState, StepRecord, quasistatic
from .results import RunResult, records_to_columns

Observer = Callable[[object, ProtocolState], None]


def simulate(
    spec: NetworkSpec = NetworkSpec(),
    options: ProtocolOptions = ProtocolOptions(),
    *,
    network: Network | None = None,
    source: dict | None = None,
    observers: Iterable[Observer] = (),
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
    observers = list(observers)
    t0 = time.perf_counter()
    state = ProtocolState.at_rest(network)
    steps, breaks = [], []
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
    wall = time.perf_counter() - t0
    step_cols = records_to_columns(steps, StepRecord)
    break_cols = records_to_columns(breaks, BreakRecord)
    reached_failure = end.status == "completed"
    observables = compute_observables(
        RunRecords.from_columns(step_cols, break_cols),
        n_in=network.N_in,
        mean_threshold=network.mean_threshold,
        failed=reached_failure,
    )
    parameters = {
        "network": spec.to_dict(),
        "protocol": options.to_dict(),
        "source": source or {"kind": "generated"},
    }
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
        seed=spec.seed,
        version=__version__,
        timing={
            "wall_seconds": wall,
            "relaxations": state.relaxations,
            "iterations": state.iterations,
        },
    )
