"""The committed validation tables (docs/validation/*/runs.parquet) agree
with the code: every row's id and protocol_id are those the folder's own
campaign.toml plans today, and no network that never spanned is tabulated
as a run that broke."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from netfrac.campaign import load_spec, plan
from netfrac.campaign.spec import protocol_id

VALIDATION = Path(__file__).resolve().parents[1] / "docs" / "validation"
FOLDERS = sorted(p.parent for p in VALIDATION.glob("*/runs.parquet"))


def test_the_validation_folders_are_found():
    """Catches: a moved docs/validation, which would make the test below
    check nothing."""
    assert len(FOLDERS) >= 10


@pytest.mark.parametrize("folder", FOLDERS, ids=[f.name for f in FOLDERS])
def test_committed_table_ids_are_the_current_ids(folder):
    """Catches: a change of ``run_id``/``ID_SCHEMA`` (or of a default) without
    migrating the committed tables (``netfrac campaign migrate``), and the
    not-spanning runs of old tables labelled "completed"."""
    tasks = {t.id: t for t in plan(load_spec(folder / "campaign.toml"))}
    table = pq.read_table(folder / "runs.parquet").to_pydict()
    assert set(table["id"]) <= set(tasks), f"{folder.name}: ids not planned by its campaign.toml"
    for run, pid in zip(table["id"], table["protocol_id"]):
        assert pid == protocol_id(tasks[run].options)
    for status, reason in zip(table["status"], table["reason"]):
        assert not (status == "completed" and "at rest" in reason)
