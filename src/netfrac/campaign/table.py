"""The campaign table: one Parquet row per run file (and per failure record)."""

from __future__ import annotations

import json
from pathlib import Path

from .._files import atomic_path


def _flat_row(summary: dict) -> dict:
    """One campaign-table row of a run: its parameters (every protocol and
    FIRE option as ``protocol.NAME`` / ``fire.NAME`` columns, and their hash
    ``protocol_id``, which ensembles group by), status, observables (stresses
    in the paper's convention, named in ``stress_convention``) and timing.
    A given (imported) network has lattice "custom" and no L or p (nan)."""
    from .spec import protocol_id_of

    p = summary["parameters"]
    net, prot = p["network"], p["protocol"]
    source = p.get("source", {})
    given = net.get("kind") == "given"
    thr = source.get("threshold", {}) if given else net["threshold"]
    nan = float("nan")
    row = {
        "id": p.get("campaign", {}).get("id", summary.get("id")),
        "lattice": net.get("lattice", "custom") if not given else "custom",
        "L": float(net["size"]) if not given else nan,
        "p": float(net["occupation"]) if not given else nan,
        "dilution": net.get("dilution", "") if not given else "",
        "boundary": net.get("boundary", "periodic"), "loading": prot.get("loading", "uniaxial"),
        "threshold_kind": thr.get("kind", "given"), "lambda": thr.get("value", nan),
        "lambda_min": thr.get("minimum", nan), "lambda_max": thr.get("maximum", nan),
        "weibull_shape": thr.get("shape", nan), "weibull_scale": thr.get("scale", nan),
        "f_rms": prot["fire"]["f_rms"],
        "seed": int(net["seed"]) if "seed" in net else int(source.get("threshold_seed", -1)),
        "configuration": p.get("campaign", {}).get("configuration", -1),
        "source": source.get("file", source.get("kind", "generated")),
        "source_sha256": source.get("sha256", ""),
        "dim": int(summary["dim"]) if "dim" in summary else _dim(net),
        "protocol_id": protocol_id_of(prot),
        "status": summary["status"], "reason": summary["reason"],
        "stress_convention": "paper",
    }
    for k, v in prot.items():
        if k != "fire":
            row[f"protocol.{k}"] = _cell(v)
    for k, v in prot["fire"].items():
        row[f"fire.{k}"] = _cell(v)
    for k, v in summary["observables"].items():
        row[k] = float(v) if v is not None else float("nan")
    for k in ("wall_seconds", "relaxations", "iterations", "local_relaxations"):
        row[k] = float(summary["timing"].get(k, float("nan")))
    return row


def _cell(v):
    """An option value as a Parquet cell of one fixed type per column."""
    if v is None:
        return float("nan")
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    return str(v)


def _dim(net: dict) -> int:
    if "dim" in net:
        return int(net["dim"])
    from ..lattice import get_unit_cell

    return int(get_unit_cell(net["lattice"]).dim)


def collect(directory, output=None) -> Path:
    """Write one Parquet table of the campaign in ``directory``: one row per
    run file (parameters, seed, status, observables, wall time), plus one row
    per failure without a run file (status "error").  Returns its path."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..io.runfile import read_run_summary

    d = Path(directory)
    rows = []
    seen = set()
    for path in sorted((d / "runs").glob("*.h5")):
        if path.name.startswith("."):  # a temporary file of a run being written (or killed)
            continue
        row = _flat_row(read_run_summary(path))
        row["id"] = path.stem
        seen.add(path.stem)
        rows.append(row)
    for path in sorted((d / "failures").glob("*.json")):
        rec = json.loads(path.read_text())
        if rec["id"] in seen:
            continue
        rows.append(_flat_row({"parameters": {"network": rec["network"], "protocol": rec["protocol"],
                                              "campaign": {"id": rec["id"], "configuration": rec["configuration"]}},
                               "status": "error", "reason": rec["message"], "observables": {}, "timing": {}}))
    out = Path(output) if output else d / "runs.parquet"
    table = pa.Table.from_pylist(rows) if rows else pa.table({"id": pa.array([], pa.string())})
    with atomic_path(out) as tmp:
        pq.write_table(table, tmp)
    return out
