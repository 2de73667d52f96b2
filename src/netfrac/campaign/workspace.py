"""The campaign folder: where each run's files live and what state a run is in.

Layout (``spec.output``)::

    campaign.toml         the spec as last run
    runs/<id>.h5          one run file per finished run (written atomically)
    runs/<id>.h5.ckpt     checkpoint of a run in progress
    failures/<id>.json    a run that raised or did not converge: message, traceback
"""

from __future__ import annotations

from pathlib import Path

from .spec import CampaignSpec, RunTask, plan


def _paths(directory: Path, run_id: str) -> tuple[Path, Path]:
    return directory / "runs" / f"{run_id}.h5", directory / "failures" / f"{run_id}.json"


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


def campaign_status(spec: CampaignSpec) -> dict:
    """Counts of the campaign's runs: total, done, failed, remaining, in progress."""
    tasks = plan(spec)
    groups = _classify(spec, tasks)
    in_progress = sum(1 for t in groups["todo"] if (Path(spec.output) / "runs" / f"{t.id}.h5.ckpt").exists())
    return {"total": len(tasks), "done": len(groups["done"]), "failed": len(groups["failed"]),
            "remaining": len(groups["todo"]), "checkpointed": in_progress}


