"""Checkpoints of a run in progress (HDF5 sidecar ``RUN.h5.ckpt``).

A checkpoint holds what :func:`netfrac.simulation.simulate` needs to carry on
exactly where it was: the parameters, the network arrays, the records so far,
and the :class:`~netfrac.protocol.ProtocolState` at a step record (positions,
box, intact bonds, strain, counters, the onset locator's memory and the
predictor's last displacement).  Written atomically; the ``complete``
attribute is written last.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .._files import atomic_path
from ..errors import RunFileError
from ..network import Network
from ..protocol import EndRecord, ProtocolState
from .runfile import read_network_group, read_records, write_network_group, write_records

FORMAT = "netfrac-checkpoint"


def checkpoint_path(run_path) -> Path:
    run_path = Path(run_path)
    return run_path.with_name(run_path.name + ".ckpt")


def write_checkpoint(path, *, parameters: dict, network: Network, steps: dict, breaks: dict,
                     state: ProtocolState, elapsed: float) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["parameters"] = json.dumps(parameters, sort_keys=True)
            f.attrs["elapsed"] = float(elapsed)
            write_network_group(f.create_group("network"), network)
            write_records(f, steps, breaks)
            s = f.create_group("state")
            s.create_dataset("positions", data=state.positions)
            s.create_dataset("box", data=state.box)
            s.create_dataset("intact", data=state.intact)
            if state.secant is not None:
                s.create_dataset("secant", data=state.secant)
            scalars = {
                "strain": state.strain, "n_broken": state.n_broken, "relaxations": state.relaxations,
                "iterations": state.iterations, "local_relaxations": state.local_relaxations, "started": state.started, "secant_step": state.secant_step,
                "onset": state.onset,
                "end": None if state.end is None else [state.end.status, state.end.reason],
            }
            s.attrs["scalars"] = json.dumps(scalars)
            f.attrs["complete"] = True
    return path


def read_checkpoint(path):
    """Returns (parameters, network, steps, breaks, state, elapsed)."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise RunFileError(f"{path}: not a readable checkpoint") from None
    try:
        with f:
            if f.attrs.get("format") != FORMAT or not bool(f.attrs.get("complete", False)):
                raise RunFileError(f"{path}: not a complete netfrac checkpoint")
            network = read_network_group(f["network"])
            steps, breaks = read_records(f)
            s = f["state"]
            sc = json.loads(s.attrs["scalars"])
            state = ProtocolState(
                positions=np.ascontiguousarray(s["positions"][()]),
                box=np.ascontiguousarray(s["box"][()]),
                intact=np.ascontiguousarray(s["intact"][()].astype(bool)),
                strain=float(sc["strain"]), n_broken=int(sc["n_broken"]), relaxations=int(sc["relaxations"]),
                iterations=int(sc["iterations"]), local_relaxations=int(sc.get("local_relaxations", 0)),
                started=bool(sc["started"]), onset=sc["onset"],
                secant=np.ascontiguousarray(s["secant"][()]) if "secant" in s else None,
                secant_step=float(sc["secant_step"]),
                end=None if sc["end"] is None else EndRecord(*sc["end"]),
            )
            return json.loads(f.attrs["parameters"]), network, steps, breaks, state, float(f.attrs["elapsed"])
    except RunFileError:
        raise
    except (KeyError, ValueError, OSError, TypeError) as exc:
        raise RunFileError(f"{path}: corrupt checkpoint ({exc})") from None
