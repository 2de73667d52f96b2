"""Bringing a campaign folder made under an older run-id scheme up to date.

Run ids hash what defines a run (:func:`netfrac.campaign.spec.run_id`,
:data:`~netfrac.campaign.spec.ID_SCHEMA`).  When netfrac changes that
scheme, the files of an existing folder keep their old names; the runner
would not recognise them and would redo every run.  :func:`migrate` maps each
old id to the current one through the folder's own ``campaign.toml`` (the
spec planned under both schemes), renames ``runs/<old>.h5`` (and its
checkpoint and its network sidecar) and ``failures/<old>.json``, sets the id recorded inside each
run file, and re-labels a committed ``runs.parquet`` (id, ``protocol_id``
and the option columns of its runs).

Compatibility rule: an old id is mapped only if the current spec plans a
run with exactly those parameters under the old scheme, i.e. the options
that schema 1 left out (the defaults) are assumed to be today's defaults.
Files whose id the spec does not plan are left alone and counted.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .._files import atomic_path
from .spec import CampaignSpec, plan, protocol_id, run_id_v1


def _id_map(spec: CampaignSpec) -> dict[str, object]:
    """old (schema 1) id -> task of the current plan."""
    return {run_id_v1(t.spec, t.options): t for t in plan(spec)}


def migrate(spec: CampaignSpec, *, dry_run: bool = False) -> dict:
    """Rename the runs of ``spec.output`` to the current ids; returns counts
    (renamed, current, unknown, table_rows)."""
    import h5py

    from ..io.runfile import set_parameters

    d = Path(spec.output)
    old_to_task = _id_map(spec)
    current = {t.id for t in old_to_task.values()}
    counts = {"renamed": 0, "current": 0, "unknown": 0, "table_rows": 0}
    # a checkpoint travels with its network sidecar (netfrac.io.checkpoint)
    sidecars = (".h5.ckpt", ".h5.net")
    for sub, suffixes in (("runs", (".h5", *sidecars)), ("failures", (".json",))):
        folder = d / sub
        if not folder.is_dir():
            continue
        for path in sorted(folder.iterdir()):
            if path.name.startswith("."):
                continue
            suffix = next((s for s in suffixes if path.name.endswith(s)), None)
            if suffix is None:
                continue
            stem = path.name[: -len(suffix)]
            if stem in current:
                counts["current"] += suffix not in sidecars
                continue
            task = old_to_task.get(stem)
            if task is None:
                counts["unknown"] += 1
                continue
            counts["renamed"] += suffix not in sidecars
            if dry_run:
                continue
            if suffix == ".h5":
                with h5py.File(path, "r") as f:
                    params = json.loads(f.attrs["parameters"])
                params.setdefault("campaign", {})["id"] = task.id
                set_parameters(path, params)  # re-seals the file's checksum
            elif suffix == ".json":
                rec = json.loads(path.read_text())
                rec["id"] = task.id
                path.write_text(json.dumps(rec, indent=1))
            os.replace(path, folder / f"{task.id}{suffix}")
    table = d / "runs.parquet"
    if table.is_file():
        counts["table_rows"] = _relabel_table(table, old_to_task, current, dry_run)
    return counts


def _relabel_table(path: Path, old_to_task: dict, current: set, dry_run: bool) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .table import option_cells

    rows = pq.read_table(path).to_pylist()
    n = 0
    for row in rows:
        task = old_to_task.get(row.get("id"))
        if task is None:
            continue
        n += 1
        row["id"] = task.id
        row["protocol_id"] = protocol_id(task.options)
        row.update(option_cells(task.options.to_dict()))
    if n and not dry_run:
        # rows the spec does not plan keep what they had; missing cells become null
        names = []
        for row in rows:
            names += [k for k in row if k not in names]
        table = pa.Table.from_pylist([{k: row.get(k) for k in names} for row in rows])
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
    return n
