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
from .workspace import _classify, _paths, campaign_status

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


