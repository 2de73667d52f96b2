"""Checkpoints of a run in progress (HDF5 sidecar ``RUN.h5.ckpt``).

A checkpoint holds what :func:`netfrac.simulation.simulate` needs to carry on
exactly where it was: the parameters, the network arrays, the records so far,
and the :class:`~netfrac.protocol.ProtocolState` at a step record.  Written
atomically; the ``complete`` attribute is written last.

Layout (schema version 2)::

    /            attrs: format="netfrac-checkpoint", schema_version, netfrac_version,
                        parameters (JSON), elapsed, complete
    /network/    the static network (as in the run file)
    /records/    steps/ and breaks/, one dataset per record field
    /state/      one dataset per array field of ProtocolState that is not None
                 attrs: arrays (JSON {field: dtype string, or null for None}),
                        values (JSON {field: value} for every other field)

The state is written and read by iterating ``dataclasses.fields(ProtocolState)``,
so a field added to ProtocolState is checkpointed without a change here, as
long as its annotation is one of: ``np.ndarray`` (a dataset; dtype kept, read
back C-contiguous), ``float``, ``int``, ``bool``, ``str`` (JSON scalars,
restored to the annotated type), ``dict`` or ``list`` (JSON), or
:class:`~netfrac.protocol.EndRecord` (``[status, reason]``), each optionally
``| None``.  Any other annotation fails loudly at the first write.  A
checkpoint whose set of state fields differs from this netfrac's
ProtocolState, or of another schema version (version 1 is the unversioned
layout of earlier netfrac), is refused with a :class:`RunFileError`.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from .._files import atomic_path
from ..errors import RunFileError
from ..network import Network
from ..protocol import EndRecord, ProtocolState
from .runfile import read_network_group, read_records, write_network_group, write_records

FORMAT = "netfrac-checkpoint"
#: layout of the file (see the module docstring); 1: the unversioned layout
#: before it, with the state's fields copied by hand
SCHEMA_VERSION = 2

_SCALARS = {float: "float", int: "int", bool: "bool", str: "str"}


def checkpoint_path(run_path) -> Path:
    run_path = Path(run_path)
    return run_path.with_name(run_path.name + ".ckpt")


# -- the state's fields, by annotation ---------------------------------------

def _state_fields(cls) -> list[tuple[dataclasses.Field, str, bool]]:
    """(field, kind, optional) for every field of the state class, in order;
    kind is "array", "end", "json" or a scalar kind ("float", "int", ...)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
        optional = type(None) in args
        rest = [a for a in args if a is not type(None)]
        t = (typing.get_origin(rest[0]) or rest[0]) if len(rest) == 1 else None
        if t is np.ndarray:
            kind = "array"
        elif t is EndRecord:
            kind = "end"
        elif t in (dict, list):
            kind = "json"
        elif t in _SCALARS:
            kind = _SCALARS[t]
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: no checkpoint encoding for a field of type {hint}")
        out.append((f, kind, optional))
    return out


def _encode(name: str, kind: str, optional: bool, value):
    """A non-array field's value as JSON (exact for the annotated type)."""
    if value is None:
        if optional:
            return None
    elif kind == "end" and isinstance(value, EndRecord):
        return [value.status, value.reason]
    elif kind == "json" and isinstance(value, (dict, list)):
        return value
    elif kind == "bool" and isinstance(value, (bool, np.bool_)):
        return bool(value)
    elif kind == "int" and isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    elif kind == "float" and isinstance(value, (float, int, np.floating, np.integer)) and not isinstance(value, bool):
        return float(value)
    elif kind == "str" and isinstance(value, str):
        return value
    raise TypeError(f"ProtocolState.{name}: cannot checkpoint {value!r} as a {kind}{' or None' if optional else ''}")


def _decode(name: str, kind: str, optional: bool, value):
    """The inverse of :func:`_encode`; ValueError when the stored value does not fit."""
    ok = {
        "end": isinstance(value, list) and len(value) == 2 and all(isinstance(v, str) for v in value),
        "json": isinstance(value, (dict, list)),
        "bool": isinstance(value, bool),
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": isinstance(value, (int, float)) and not isinstance(value, bool),
        "str": isinstance(value, str),
    }[kind]
    if value is None and optional:
        return None
    if not ok:
        raise ValueError(f"state field {name!r} holds {value!r}, not a {kind}")
    if kind == "end":
        return EndRecord(*value)
    if kind == "float":
        return float(value)
    return value


def _write_state(g, state) -> None:
    if not isinstance(state, ProtocolState):
        raise TypeError(f"not a ProtocolState: {type(state).__name__}")
    arrays, values = {}, {}
    for f, kind, optional in _state_fields(ProtocolState):
        value = getattr(state, f.name)
        if kind != "array":
            values[f.name] = _encode(f.name, kind, optional, value)
        elif value is None and optional:
            arrays[f.name] = None
        elif isinstance(value, np.ndarray):
            g.create_dataset(f.name, data=value)
            arrays[f.name] = value.dtype.str
        else:
            raise TypeError(f"ProtocolState.{f.name}: cannot checkpoint {type(value).__name__} as an array")
    g.attrs["arrays"] = json.dumps(arrays)
    g.attrs["values"] = json.dumps(values)


def _read_state(g, path: Path):
    arrays = json.loads(g.attrs["arrays"])
    values = json.loads(g.attrs["values"])
    spec = _state_fields(ProtocolState)
    expected = [f.name for f, _, _ in spec]
    stored = set(arrays) | set(values)
    if stored != set(expected) or set(arrays) & set(values):
        missing = [n for n in expected if n not in stored]
        unknown = sorted(stored - set(expected))
        raise RunFileError(
            f"{path}: checkpoint state fields do not match this netfrac ({__version__}): "
            f"missing {missing or 'none'}, unknown {unknown or 'none'}"
        )
    init, later = {}, {}
    for f, kind, optional in spec:
        if kind == "array":
            if f.name not in arrays:
                raise ValueError(f"state field {f.name!r} is stored as a value, not an array")
            dtype = arrays[f.name]
            if dtype is None:
                if not optional:
                    raise ValueError(f"state field {f.name!r} is None")
                value = None
            else:
                value = np.ascontiguousarray(np.asarray(g[f.name][()]).astype(np.dtype(dtype), copy=False))
        else:
            if f.name not in values:
                raise ValueError(f"state field {f.name!r} is stored as an array, not a value")
            value = _decode(f.name, kind, optional, values[f.name])
        (init if f.init else later)[f.name] = value
    state = ProtocolState(**init)
    for name, value in later.items():
        setattr(state, name, value)
    return state


# -- the file -----------------------------------------------------------------

def write_checkpoint(path, *, parameters: dict, network: Network, steps: dict, breaks: dict,
                     state: ProtocolState, elapsed: float) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["netfrac_version"] = __version__
            f.attrs["parameters"] = json.dumps(parameters, sort_keys=True)
            f.attrs["elapsed"] = float(elapsed)
            write_network_group(f.create_group("network"), network)
            write_records(f, steps, breaks)
            _write_state(f.create_group("state"), state)
            f.attrs["complete"] = True
    return path


def _attr(f, name):
    v = f.attrs.get(name)
    return v.item() if isinstance(v, np.generic) else v


def read_checkpoint(path):
    """Returns (parameters, network, steps, breaks, state, elapsed)."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise RunFileError(f"{path}: not a readable checkpoint") from None
    try:
        with f:
            if f.attrs.get("format") != FORMAT:
                raise RunFileError(f"{path}: not a netfrac checkpoint")
            schema = _attr(f, "schema_version")
            if schema != SCHEMA_VERSION:
                written_by = _attr(f, "netfrac_version")
                raise RunFileError(
                    f"{path}: checkpoint schema version {1 if schema is None else schema} "
                    f"(written by {f'netfrac {written_by}' if written_by else 'an earlier netfrac'}), "
                    f"but netfrac {__version__} reads schema version {SCHEMA_VERSION} only: "
                    f"resume it with the netfrac that wrote it, or start the run again"
                )
            if not bool(f.attrs.get("complete", False)):
                raise RunFileError(f"{path}: not a complete netfrac checkpoint")
            network = read_network_group(f["network"])
            steps, breaks = read_records(f)
            state = _read_state(f["state"], path)
            return json.loads(f.attrs["parameters"]), network, steps, breaks, state, float(f.attrs["elapsed"])
    except RunFileError:
        raise
    except (KeyError, ValueError, OSError, TypeError) as exc:
        raise RunFileError(f"{path}: corrupt checkpoint ({exc})") from None
