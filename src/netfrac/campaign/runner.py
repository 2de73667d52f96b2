"""Running, inspecting and collecting a campaign.

Workspace layout (``spec.output``)::

    campaign.toml         the spec as last run
    runs/<id>.h5          one run file per finished run (written atomically)
    runs/<id>.h5.ckpt     checkpoint of a run in progress
    failures/<id>.json    a run that raised or did not converge: message, traceback

A run is done when its run file exists; the runner skips done runs, resumes
checkpointed ones, retries failed ones only with ``retry_failed``, and never
writes a file under a finished name before it is complete, so a campaign can
be killed and restarted at will.  Larger runs are scheduled first.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from .._files import atomic_path
from .spec import CampaignSpec, RunTask, plan


def _paths(directory: Path, run_id: str) -> tuple[Path, Path]:
    return directory / "runs" / f"{run_id}.h5", directory / "failures" / f"{run_id}.json"


def execute(task: RunTask, directory: str, every_breaks=None, every_minutes=None) -> dict:
    """Run one task to its run file (resuming its checkpoint if there is one).

    Never raises: an exception or a failed run is written to
    ``failures/<id>.json`` and reported in the returned dict.  Module-level so
    that process pools and Dask workers can pickle it.
    """
    from ..io import checkpoint_path, write_run
    from ..simulation import Checkpointing, resume, simulate

    directory = Path(directory)
    run_path, failure_path = _paths(directory, task.id)
    ckpt = checkpoint_path(run_path)
    t0 = time.perf_counter()
    try:
        cp = Checkpointing(path=ckpt, every_breaks=every_breaks,
                           every_seconds=None if every_minutes is None else every_minutes * 60)
        result = resume(ckpt, checkpoint=cp) if ckpt.exists() else simulate(task.spec, task.options, checkpoint=cp)
        result.parameters["campaign"] = {"configuration": task.configuration, "id": task.id}
        write_run(run_path, result)
        ckpt.unlink(missing_ok=True)
        if result.status == "failed":
            _write_failure(failure_path, task, result.reason, None)
        else:
            failure_path.unlink(missing_ok=True)
        return {"id": task.id, "status": result.status, "seconds": time.perf_counter() - t0}
    except Exception as exc:  # recorded, never lost: the campaign goes on
        _write_failure(failure_path, task, f"{type(exc).__name__}: {exc}", traceback.format_exc())
        return {"id": task.id, "status": "error", "seconds": time.perf_counter() - t0}


def _write_failure(path: Path, task: RunTask, message: str, tb) -> None:
    previous = {}
    if path.exists():
        try:
            previous = json.loads(path.read_text())
        except (OSError, ValueError):
            previous = {}
    record = {
        "id": task.id,
        "message": message,
        "traceback": tb,
        "attempts": int(previous.get("attempts", 0)) + 1,
        "network": task.spec.to_dict(),
        "protocol": task.options.to_dict(),
        "configuration": task.configuration,
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record, indent=1))


def _classify(spec: CampaignSpec, tasks) -> dict[str, list[RunTask]]:
    d = Path(spec.output)
    out = {"done": [], "failed": [], "todo": []}
    for t in tasks:
        run_path, failure_path = _paths(d, t.id)
        if run_path.exists():  # a complete run file wins over a failure record
            out["done"].append(t)
        elif failure_path.exists():
            out["failed"].append(t)
        else:
            out["todo"].append(t)
    return out


def run_campaign(spec: CampaignSpec, *, workers: int | None = None, scheduler: str | None = None,
                 retry_failed: bool = False, progress: bool = True) -> dict:
    """Run every unfinished run of ``spec``.

    ``workers``: processes of the local pool (default: all cores; 0 runs in
    this process, one run at a time).  ``scheduler``: address of an existing
    Dask distributed scheduler to submit to instead (nothing Dask is imported
    or started otherwise).  Returns counts of done, failed and remaining runs.
    """
    d = Path(spec.output)
    (d / "runs").mkdir(parents=True, exist_ok=True)
    (d / "failures").mkdir(exist_ok=True)
    if spec.source_text:
        with atomic_path(d / "campaign.toml") as tmp:
            tmp.write_text(spec.source_text)
    tasks = plan(spec)
    groups = _classify(spec, tasks)
    todo = groups["todo"] + (groups["failed"] if retry_failed else [])
    todo.sort(key=lambda t: -t.size)
    n_failed_before = 0 if retry_failed else len(groups["failed"])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"campaign {spec.name}", unit="run", dynamic_ncols=True)
    counts = {"completed": 0, "failed": 0}
    args = (str(d), spec.checkpoint_every_breaks, spec.checkpoint_every_minutes)

    def account(row):
        counts["failed" if row["status"] in ("failed", "error") else "completed"] += 1
        if bar is not None:
            bar.set_postfix_str(f"done {len(groups['done']) + counts['completed']}  failed "
                                f"{n_failed_before + counts['failed']}  remaining {bar.total - bar.n - 1}",
                                refresh=False)
            bar.update(1)

    try:
        if scheduler is not None:
            from distributed import Client, as_completed as dask_completed

            with Client(scheduler) as client:
                futures = [client.submit(execute, t, *args, key=f"netfrac-{t.id}", pure=False,
                                         priority=t.size) for t in todo]
                for fut in dask_completed(futures):
                    account(fut.result())
        elif workers == 0 or len(todo) <= 1:
            for t in todo:
                account(execute(t, *args))
        else:
            n = workers or os.cpu_count() or 1
            with ProcessPoolExecutor(max_workers=min(n, len(todo))) as pool:
                futures = [pool.submit(execute, t, *args) for t in todo]
                for fut in as_completed(futures):
                    account(fut.result())
    finally:
        if bar is not None:
            bar.close()
    return campaign_status(spec)


def campaign_status(spec: CampaignSpec) -> dict:
    """Counts of the campaign's runs: total, done, failed, remaining, in progress."""
    tasks = plan(spec)
    groups = _classify(spec, tasks)
    in_progress = sum(1 for t in groups["todo"] if (Path(spec.output) / "runs" / f"{t.id}.h5.ckpt").exists())
    return {"total": len(tasks), "done": len(groups["done"]), "failed": len(groups["failed"]),
            "remaining": len(groups["todo"]), "checkpointed": in_progress}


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
