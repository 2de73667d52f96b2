"""The run file: one HDF5 file per run.

Layout (format version 2; units are the paper's reduced units, mu = l0 = 1)::

    /                    attrs: format="netfrac-run", format_version, netfrac_version,
                                status, reason, seed (-1: none, e.g. an imported
                                network with its own thresholds), parameters (JSON),
                                stress_convention ("paper"), complete
    /network/            box (d,d), positions (N,d), bonds (M,2) int32,
                         shifts (M,d) int8, rest_length (M,), threshold (M,)
                         attrs: lattice, size, z_max, n_lattice_bonds (N_max), N_in, boundary
    /records/steps/      one dataset per StepRecord field (stresses in the
                         paper's convention, see netfrac.mechanics.conventions)
    /records/breaks/     one dataset per BreakRecord field
    /final/              positions, box, intact (bool); attrs: strain
    /peak/               positions, box, intact of the peak state exactly as the
                         run had it; attrs: strain, stress (version 2; absent in 1)
    /observables         attrs: the SPEC §6 observables
    /timing              attrs: wall_seconds, relaxations, iterations, local_relaxations

A file is written under a temporary name in the target folder and renamed
when complete, so a killed run never leaves a file that looks finished; the
``complete`` attribute is written last and checked on reading.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np

from .._files import atomic_path
from ..errors import RunFileError
from ..mechanics.conventions import STRESS_CONVENTIONS
from ..network import Network
from ..results import RunResult

FORMAT = "netfrac-run"
FORMAT_VERSION = 2
_NETWORK_ARRAYS = ("box", "positions", "bonds", "shifts", "rest_length", "threshold")


def write_network_group(g, net: Network) -> None:
    """The network's arrays and attributes into HDF5 group ``g`` (run files and checkpoints)."""
    for name in _NETWORK_ARRAYS:
        g.create_dataset(name, data=getattr(net, name))
    g.attrs["lattice"] = net.lattice
    g.attrs["size"] = int(net.size)
    g.attrs["z_max"] = int(net.z_max)
    g.attrs["n_lattice_bonds"] = int(net.n_lattice_bonds)
    g.attrs["N_in"] = int(net.N_in)
    g.attrs["boundary"] = net.boundary


def read_network_group(g) -> Network:
    return Network(
        **{name: np.ascontiguousarray(g[name][()]) for name in _NETWORK_ARRAYS},
        lattice=str(g.attrs["lattice"]),
        size=int(g.attrs["size"]),
        z_max=int(g.attrs["z_max"]),
        n_lattice_bonds=int(g.attrs["n_lattice_bonds"]),
        boundary=str(g.attrs.get("boundary", "periodic")),
    )


def write_records(f, steps: dict, breaks: dict) -> None:
    """Per-step and per-break columns into ``/records/steps`` and ``/records/breaks``."""
    for kind, cols in (("steps", steps), ("breaks", breaks)):
        gg = f.create_group(f"records/{kind}")
        for name, col in cols.items():
            gg.create_dataset(name, data=col)


def read_records(f) -> tuple[dict, dict]:
    return ({k: v[()] for k, v in f["records/steps"].items()},
            {k: v[()] for k, v in f["records/breaks"].items()})


def _attr(value):
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if value is None:
        return math.nan
    return float(value)


def write_run(path, result: RunResult) -> Path:
    """Write ``result`` to ``path`` atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["netfrac_version"] = result.version
            f.attrs["status"] = result.status
            f.attrs["reason"] = result.reason
            f.attrs["seed"] = int(result.seed)
            f.attrs["parameters"] = json.dumps(result.parameters, sort_keys=True)
            f.attrs["stress_convention"] = STRESS_CONVENTIONS[0]
            write_network_group(f.create_group("network"), result.network)
            write_records(f, result.steps, result.breaks)
            g = f.create_group("final")
            g.create_dataset("positions", data=result.final_positions)
            g.create_dataset("box", data=result.final_box)
            g.create_dataset("intact", data=result.final_intact.astype(bool))
            g.attrs["strain"] = float(result.final_strain)
            if result.peak is not None:
                g = f.create_group("peak")
                for name in ("positions", "box", "intact"):
                    g.create_dataset(name, data=result.peak[name])
                g.attrs["strain"] = float(result.peak["strain"])
                g.attrs["stress"] = float(result.peak["stress"])
            g = f.create_group("observables")
            for k, v in result.observables.items():
                g.attrs[k] = _attr(v)
            g = f.create_group("timing")
            for k, v in result.timing.items():
                g.attrs[k] = _attr(v)
            f.attrs["complete"] = True
    return path


def _obs_value(v):
    v = v.item() if hasattr(v, "item") else v
    return v


def read_run(path) -> RunResult:
    """Read a run file written by :func:`write_run`.

    Raises :class:`~netfrac.errors.RunFileError` (one line, naming the file)
    if the file is missing, not HDF5, not a netfrac run file, of a newer
    format, or unfinished.
    """
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"{path}: no such run file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise RunFileError(f"{path}: not a readable HDF5 file ({exc.__class__.__name__})") from None
    try:
        with f:
            if f.attrs.get("format") != FORMAT:
                raise RunFileError(f"{path}: not a netfrac run file")
            if int(f.attrs.get("format_version", -1)) > FORMAT_VERSION:
                raise RunFileError(f"{path}: run file format {f.attrs['format_version']} is newer than this netfrac")
            if not bool(f.attrs.get("complete", False)):
                raise RunFileError(f"{path}: unfinished run file")
            g = f["network"]
            network = read_network_group(g)
            steps, breaks = read_records(f)
            fin = f["final"]
            peak = None
            if "peak" in f:
                pk = f["peak"]
                peak = {"positions": np.ascontiguousarray(pk["positions"][()]),
                        "box": np.ascontiguousarray(pk["box"][()]),
                        "intact": np.ascontiguousarray(pk["intact"][()].astype(bool)),
                        "strain": float(pk.attrs["strain"]), "stress": float(pk.attrs["stress"])}
            return RunResult(
                parameters=json.loads(f.attrs["parameters"]),
                network=network,
                steps=steps,
                breaks=breaks,
                final_positions=fin["positions"][()],
                final_box=fin["box"][()],
                final_intact=fin["intact"][()].astype(bool),
                final_strain=float(fin.attrs["strain"]),
                observables={k: _obs_value(v) for k, v in f["observables"].attrs.items()},
                status=str(f.attrs["status"]),
                reason=str(f.attrs["reason"]),
                seed=int(f.attrs["seed"]),
                version=str(f.attrs["netfrac_version"]),
                timing={k: _obs_value(v) for k, v in f["timing"].attrs.items()},
                peak=peak,
            )
    except RunFileError:
        raise
    except (KeyError, ValueError, OSError, TypeError) as exc:
        raise RunFileError(f"{path}: corrupt run file ({exc})") from None


def read_run_summary(path) -> dict:
    """Parameters, status, observables and timing of a run file, without
    reading its arrays (fast, for campaign tables)."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT or not bool(f.attrs.get("complete", False)):
                raise RunFileError(f"{path}: not a complete netfrac run file")
            return {
                "parameters": json.loads(f.attrs["parameters"]),
                "status": str(f.attrs["status"]),
                "reason": str(f.attrs["reason"]),
                "seed": int(f.attrs["seed"]),
                "dim": int(f["network/box"].shape[0]),
                "observables": {k: _obs_value(v) for k, v in f["observables"].attrs.items()},
                "timing": {k: _obs_value(v) for k, v in f["timing"].attrs.items()},
            }
    except RunFileError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise RunFileError(f"{path}: corrupt run file ({exc})") from None
