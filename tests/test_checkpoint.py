"""Checkpoint and resume: a resumed run equals its uninterrupted twin."""

import numpy as np
import pytest

from netfrac.io import checkpoint_path, read_checkpoint
from netfrac.network import NetworkSpec, ThresholdSpec
from netfrac.protocol import BreakRecord, ProtocolOptions
from netfrac.simulation import Checkpointing, resume, simulate

SPEC = NetworkSpec(size=12, occupation=0.7, seed=3, threshold=ThresholdSpec.uniform(0.02, 0.05))


class Killed(Exception):
    pass


def assert_same(a, b):
    for k in a.steps:
        assert np.array_equal(a.steps[k], b.steps[k]), k
    for k in a.breaks:
        assert np.array_equal(a.breaks[k], b.breaks[k]), k
    assert np.array_equal(a.final_positions, b.final_positions)
    assert np.array_equal(a.final_intact, b.final_intact)
    assert (a.status, a.reason) == (b.status, b.reason)
    assert a.timing["iterations"] == b.timing["iterations"]
    for k, v in a.observables.items():
        assert v == pytest.approx(b.observables[k], nan_ok=True, rel=0, abs=0), k


@pytest.mark.parametrize("options", [ProtocolOptions(), ProtocolOptions(onset="decade", predictor="affine")])
def test_resume_after_a_kill_in_an_avalanche_gives_identical_records(tmp_path, options):
    twin = simulate(SPEC, options)
    n_breaks = len(twin.breaks["bond"])
    assert n_breaks > 10
    kill_at = n_breaks // 2
    ckpt = checkpoint_path(tmp_path / "run.h5")

    def killer(record, state):
        # dies in the middle of the run, during an avalanche (on a break record)
        if isinstance(record, BreakRecord) and record.n_broken == kill_at:
            raise Killed

    with pytest.raises(Killed):
        simulate(SPEC, options, observers=[killer], checkpoint=Checkpointing(path=ckpt, every_breaks=1, every_seconds=None))
    _, _, steps, breaks, state, _ = read_checkpoint(ckpt)
    assert 0 < state.n_broken < kill_at  # the last checkpoint is from before the kill
    resumed = resume(ckpt)
    assert_same(resumed, twin)


def test_checkpoint_every_breaks_option(tmp_path):
    ckpt = tmp_path / "c.ckpt"
    seen = []

    def watch(record, state):
        if ckpt.exists():
            seen.append(read_checkpoint(ckpt)[4].n_broken)

    simulate(SPEC, ProtocolOptions(max_breaks=30), observers=[watch],
             checkpoint=Checkpointing(path=ckpt, every_breaks=10, every_seconds=None))
    levels = sorted(set(seen))
    assert levels and all(b - a >= 10 for a, b in zip(levels, levels[1:]))


def test_sigkill_during_a_cli_run_then_resume(tmp_path):
    """A real kill (SIGKILL) of ``netfrac run``; ``--resume`` finishes it with
    the records of an uninterrupted run, and no file ever looks finished early."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from click.testing import CliRunner

    from netfrac.cli.main import main

    args = ["run", "-L", "32", "-p", "0.65", "--seed", "5", "-q", "--no-plot", "--checkpoint-every-breaks", "1"]
    out = tmp_path / "killed.h5"
    ckpt = checkpoint_path(out)
    proc = subprocess.Popen([sys.executable, "-m", "netfrac.cli.main", *args, "-o", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not ckpt.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert ckpt.exists(), "the run ended before it could be killed"
    assert not out.exists()
    runner = CliRunner()
    res = runner.invoke(main, ["run", "--resume", str(out), "-q", "--no-plot"])
    assert res.exit_code == 0, res.output
    assert out.exists() and not ckpt.exists()
    twin = tmp_path / "twin.h5"
    assert runner.invoke(main, [*args, "-o", str(twin)]).exit_code == 0
    for view in ("--curve", "--events"):
        a = runner.invoke(main, ["show", str(out), view]).output
        b = runner.invoke(main, ["show", str(twin), view]).output
        assert a == b and len(a.splitlines()) > 20
    # (a kill during a checkpoint write may leave a hidden temporary file; it
    # never carries a finished name)
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == ["killed.h5", "twin.h5"]
