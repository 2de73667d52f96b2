"""``netfrac run`` is safe to stop and to rerun, and refuses what cannot fit.

- SIGINT / SIGTERM stop a run at its next safe point with a checkpoint and
  one line naming the resume command, exit status 130 / 143; a second
  signal aborts at once; the resumed run's records are the uninterrupted
  run's.
- A rerun onto an output with a checkpoint refuses (exit 2) unless
  ``--force``, which deletes the old checkpoint files before starting.
- A size whose estimated memory exceeds the available memory is refused in
  one line (exit 2) before anything is built; the estimate
  (:mod:`netfrac.network.memory`) matches the arrays of small networks.

Each test names, under "Catches", the one-line bug it was run against (the
bug put in, the test seen to fail, the code restored).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import tracemalloc

import numpy as np
import pytest
from click.testing import CliRunner

import netfrac.cli.main as cli
from netfrac.cli.main import main
from netfrac.errors import RunInterrupted
from netfrac.io import checkpoint_path, read_run
from netfrac.io.checkpoint import checkpoint_files, read_checkpoint
from netfrac.network import NetworkSpec, build_network
from netfrac.network import memory

# a run of about 5 s (L = 32) with no checkpoint of its own: any checkpoint is the interrupt's
RUN = ["-L", "32", "-p", "0.65", "--seed", "1", "--no-plot",
       "--checkpoint-every-breaks", "0", "--checkpoint-every-minutes", "0"]
TINY = ["-L", "8", "-p", "0.8", "--seed", "2", "-q", "--no-plot"]


def _lines(text: str) -> list[str]:
    return [ln.strip() for ln in text.replace("\r", "\n").splitlines() if ln.strip()]


def _hint(out) -> str:
    return f"interrupted: checkpoint written to {checkpoint_path(out)}; continue with: netfrac run --resume {out}"


def _interrupt_subprocess(folder, sig):
    """Start ``netfrac run`` on RUN, send ``sig`` once its progress shows the
    loading under way, and return (exit status, stderr, stdout, seconds from
    the signal to the exit, the run file path)."""
    out = folder / "run.h5"
    with subprocess.Popen([sys.executable, "-m", "netfrac.cli.main", "run", *RUN, "-o", str(out)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=folder) as proc:
        chunks: list[bytes] = []

        def pump():
            for b in iter(lambda: proc.stderr.read1(4096), b""):
                chunks.append(b)

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()
        try:
            deadline = time.monotonic() + 120
            while b"strain" not in b"".join(chunks):  # the progress postfix: records are coming
                assert proc.poll() is None, "the run ended before it could be interrupted: " + b"".join(chunks).decode()
                assert time.monotonic() < deadline, "no progress within 120 s"
                time.sleep(0.02)
            assert not checkpoint_path(out).exists()
            t0 = time.monotonic()
            proc.send_signal(sig)
            rc = proc.wait(timeout=60)
            elapsed = time.monotonic() - t0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        reader.join(10)
        stdout = proc.stdout.read().decode()
    return rc, b"".join(chunks).decode(), stdout, elapsed, out


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run stopped by SIGINT in a subprocess."""
    folder = tmp_path_factory.mktemp("sigint")
    return _interrupt_subprocess(folder, signal.SIGINT)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same run, uninterrupted."""
    out = tmp_path_factory.mktemp("reference") / "run.h5"
    res = CliRunner().invoke(main, ["run", *RUN, "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    return read_run(out)


def _copy_of(interrupted, tmp_path):
    """The interrupted run's folder (checkpoint and network file), copied."""
    out = interrupted[4]
    for p in checkpoint_files(out):
        shutil.copy2(p, tmp_path / p.name)
    return tmp_path / out.name


def _assert_same_run(a, b):
    assert a.status == b.status and a.reason == b.reason
    assert a.parameters == b.parameters
    for name in ("steps", "breaks"):
        da, db = getattr(a, name), getattr(b, name)
        assert da.keys() == db.keys()
        for k in da:
            np.testing.assert_array_equal(da[k], db[k], err_msg=f"{name}.{k}")
    np.testing.assert_array_equal(a.final_positions, b.final_positions)
    np.testing.assert_array_equal(a.final_intact, b.final_intact)
    assert a.observables.keys() == b.observables.keys()
    for k, v in a.observables.items():
        w = b.observables[k]
        assert v == w or (isinstance(v, float) and math.isnan(v) and math.isnan(w)), k


# -- signals -----------------------------------------------------------------

def test_sigint_stops_at_a_safe_point_with_a_checkpoint_and_the_resume_hint(interrupted):
    """Exit 130 within seconds, the last line names the checkpoint and the
    resume command, no traceback, no run file; the checkpoint is readable.

    Catches: the handler raising KeyboardInterrupt at the first signal (no
    checkpoint, "aborted" line); simulate called without should_stop (the
    run ignores the signal and completes); the hint naming the checkpoint
    instead of the run file in the resume command."""
    rc, err, stdout, elapsed, out = interrupted
    assert rc == 130, err
    assert elapsed < 5, elapsed
    lines = _lines(err)
    assert lines[-1] == _hint(out), err
    assert "Traceback" not in err and "Aborted" not in err and "Error" not in err
    assert stdout == ""
    assert not out.exists()
    parameters, network, steps, breaks, state, elapsed_run = read_checkpoint(checkpoint_path(out))
    assert state.strain > 0 and len(steps["strain"]) > 1
    assert parameters["network"]["size"] == 32


def test_sigterm_exits_143_with_the_same_hint(tmp_path):
    """Catches: only SIGINT handled (SIGTERM kills the run, status -15, no
    checkpoint); the exit status fixed at 130 whatever the signal."""
    rc, err, stdout, elapsed, out = _interrupt_subprocess(tmp_path, signal.SIGTERM)
    assert rc == 143, err
    assert elapsed < 5, elapsed
    assert _lines(err)[-1] == _hint(out), err
    assert "Traceback" not in err
    assert checkpoint_path(out).is_file() and not out.exists()


class _SignalAt:
    """A progress observer that sends SIGINT to this process at its n-th record."""

    def __init__(self, n=5):
        self.n = n
        self.calls = 0

    def __call__(self, record, state):
        self.calls += 1
        if self.calls == self.n:
            os.kill(os.getpid(), signal.SIGINT)

    def close(self):
        pass


def test_resumed_after_two_interrupts_the_records_are_the_uninterrupted_runs(interrupted, reference, tmp_path,
                                                                              monkeypatch):
    """The SIGINT run, resumed, interrupted again (in this process) and
    resumed to the end, has the uninterrupted run's records bit for bit, and
    leaves no checkpoint files.

    Catches: resume called without should_stop (the second interrupt is
    ignored: exit 0 where 130 is expected)."""
    out = _copy_of(interrupted, tmp_path)
    monkeypatch.setattr(cli, "_progress_observer", _SignalAt)
    res = CliRunner().invoke(main, ["run", "--resume", str(out), "--no-plot"])
    assert res.exit_code == 130, res.output
    assert _lines(res.output)[-1] == _hint(out)
    assert checkpoint_path(out).is_file() and not out.exists()
    res = CliRunner().invoke(main, ["run", "--resume", str(out), "-q", "--no-plot"])
    assert res.exit_code == 0, res.output
    assert not any(p.exists() for p in checkpoint_files(out))
    _assert_same_run(read_run(out), reference)


def test_a_second_signal_aborts_at_once(tmp_path, monkeypatch):
    """Catches: a second signal only setting the flag again (the run would
    go on to its next safe point)."""
    def fake_simulate(*args, should_stop, **kw):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs at the next bytecode
            if should_stop():
                break
            time.sleep(0.001)
        assert should_stop()
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
        raise AssertionError("the second signal did not abort")

    monkeypatch.setattr("netfrac.simulation.simulate", fake_simulate)
    out = tmp_path / "run.h5"
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    res = CliRunner().invoke(main, ["run", *TINY, "-o", str(out)])
    assert res.exit_code == 130, res.output
    assert isinstance(res.exception, SystemExit)
    assert _lines(res.output)[-1] == "aborted: no checkpoint written; nothing to resume"
    assert not out.exists()
    # the handlers are put back
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_a_signal_before_the_run_starts_stops_it_before_it_starts(tmp_path, monkeypatch):
    """A signal while the network is being built: nothing is run or written.

    Catches: no check of the flag before simulate (the run starts, stops at
    its first record and writes a checkpoint of a run that never began)."""
    real = memory.check_run_memory

    def check_and_signal(*args, **kw):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kw)

    monkeypatch.setattr(memory, "check_run_memory", check_and_signal)
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", *TINY, "-o", str(out)])
    assert res.exit_code == 130, res.output
    assert _lines(res.output)[-1] == "interrupted before the run started; nothing written"
    assert list(tmp_path.iterdir()) == []


def test_a_signal_after_the_last_safe_point_keeps_the_finished_run(tmp_path, monkeypatch):
    """A signal while the run file is written: the file is kept, the
    checkpoint files are gone, the pictures are skipped, exit 130.

    Catches: no check of the flag after the run file is written (exit 0 and
    the pictures drawn although the user asked to stop)."""
    import netfrac.io

    real = netfrac.io.write_run

    def write_and_signal(*args, **kw):
        out = real(*args, **kw)
        os.kill(os.getpid(), signal.SIGINT)
        return out

    monkeypatch.setattr(netfrac.io, "write_run", write_and_signal)
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", "-L", "8", "-p", "0.8", "--seed", "2", "-q", "-o", str(out),
                                    "--checkpoint-every-breaks", "1"])
    assert res.exit_code == 130, res.output
    assert _lines(res.output)[-1].startswith(f"interrupted: the run had finished; wrote {out}")
    assert read_run(out).status == "completed"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


# -- rerun safety --------------------------------------------------------------

def test_rerun_onto_a_checkpoint_refuses_in_one_line(interrupted, tmp_path):
    """Catches: no checkpoint check (the rerun starts over and, at its end,
    deletes the checkpoint it was asked nothing about)."""
    out = _copy_of(interrupted, tmp_path)
    before = {p.name: p.read_bytes() for p in checkpoint_files(out)}
    res = CliRunner().invoke(main, ["run", *RUN, "-q", "-o", str(out)])
    assert res.exit_code == 2, res.output
    lines = _lines(res.output)
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: --output:")
    assert f"netfrac run --resume {out}" in lines[0] and "--force" in lines[0]
    assert {p.name: p.read_bytes() for p in checkpoint_files(out)} == before
    assert not out.exists()


def test_force_deletes_the_old_checkpoint_files_before_the_run_starts(interrupted, tmp_path, monkeypatch):
    """Catches: --force accepted but the old checkpoint kept (a run killed
    before its own first checkpoint would leave the old run's, and a later
    --resume would continue the old run)."""
    out = _copy_of(interrupted, tmp_path)
    seen = {}

    def fake_simulate(*args, **kw):
        seen["left"] = [p.name for p in checkpoint_files(out) if p.exists()]
        raise RunInterrupted(None)

    monkeypatch.setattr("netfrac.simulation.simulate", fake_simulate)
    res = CliRunner().invoke(main, ["run", *RUN, "-q", "--force", "-o", str(out)])
    assert res.exit_code == 130, res.output
    assert seen == {"left": []}


def test_force_starts_over_and_a_finished_run_leaves_no_checkpoint_files(interrupted, tmp_path):
    """Catches: the run file written but only the checkpoint deleted (its
    network file left behind)."""
    out = _copy_of(interrupted, tmp_path)
    res = CliRunner().invoke(main, ["run", *RUN, "-q", "--force", "--checkpoint-every-breaks", "1",
                                    "--max-breaks", "4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    result = read_run(out)
    assert result.status == "stopped" and result.steps["strain"][0] == 0.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


# -- memory --------------------------------------------------------------------

def test_a_size_that_cannot_fit_is_refused_in_one_line(tmp_path):
    """-L 100000: exit 2, one line naming L and the estimate, nothing written.

    Catches: the CLI not calling the memory check (a MemoryError traceback
    from the lattice construction)."""
    out = tmp_path / "huge.h5"
    res = CliRunner().invoke(main, ["run", "-L", "100000", "-o", str(out)])
    assert res.exit_code == 2, res.output
    assert isinstance(res.exception, SystemExit)
    lines = _lines(res.output)
    assert len(lines) == 1, res.output
    est = memory.estimate_run_memory("triangular", 100000, 0.65, pictures=True)
    assert lines[0].startswith(f"error: --size: L = 100000 needs about {memory.format_bytes(est.peak)} of memory")
    assert "available" in lines[0] and "smaller -L" in lines[0]
    assert list(tmp_path.iterdir()) == []


def _nbytes(*arrays) -> int:
    return sum(a.nbytes for a in arrays if a is not None)


@pytest.mark.parametrize("lattice, size, p", [("triangular", 64, 0.65), ("square", 48, 0.8), ("cubic", 12, 0.6),
                                             ("fcc", 8, 0.4), ("kagome", 64, 0.9), ("diamond3d", 8, 0.7)])
def test_the_estimate_matches_the_arrays_of_small_networks(lattice, size, p):
    """The network, run and active-region terms within 10 % of the arrays
    (the same arrays as benchmarks/memory.py), the building term within
    0.9-1.5x of its tracemalloc peak.

    Catches: the expected bonds taken as the lattice's (occupation ignored:
    1.2-2.5x too many bonds)."""
    from netfrac.minimize.active import ActiveRegion, ActiveRegionOptions
    from netfrac.minimize.fire import Workspace
    from netfrac.protocol import ProtocolState
    from netfrac.protocol.connectivity import LocalRejoin

    tracemalloc.start()
    try:
        net = build_network(NetworkSpec(lattice=lattice, size=size, occupation=p, seed=1))
        build_peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    st, ws = ProtocolState.at_rest(net), Workspace(net)
    rejoin, region = LocalRejoin(net), ActiveRegion(net, ActiveRegionOptions(), ws)
    network = _nbytes(net.box, net.positions, net.bonds, net.shifts, net.rest_length, net.threshold,
                      net.metadata.get("lattice_bond_id"))
    run = (_nbytes(st.positions, st.box, st.intact, ws.velocities, ws.forces, ws.inv_rest) + 3 * st.positions.nbytes
           + _nbytes(*net.adjacency, rejoin.hop, rejoin.image, rejoin.queue))
    active = _nbytes(region.in_region, region.members, region.hop, region.queue, region.local, region.nodes,
                     region.bond_ids, region.frozen_node_dofs)
    est = memory.estimate_run_memory(lattice, size, p)
    est_active = memory.estimate_run_memory(lattice, size, p, active_region=True)
    assert est.nodes == net.n_nodes and est.lattice_bonds == net.n_lattice_bonds
    assert est.network == pytest.approx(network, rel=0.1)
    assert est.run == pytest.approx(run, rel=0.1)
    assert est_active.run - est.run == pytest.approx(active, rel=0.1)
    assert 0.9 <= est.build / build_peak <= 1.5, est.build / build_peak


def test_the_guard_refuses_exactly_what_exceeds_the_available_memory(monkeypatch, tmp_path):
    """The estimate's peak is allowed, one byte more is refused, and the
    pictures count unless --no-plot.  (The pictures' 520 bytes per bond are
    not measured here: under tracemalloc matplotlib is 5x slower, and at
    sizes this suite can afford the figure's fixed cost hides them.)

    Catches: the comparison the wrong way round; the pictures left out of
    the estimate; the CLI not passing --no-plot to the estimate (a run
    that fits without pictures refused)."""
    est = memory.estimate_run_memory("triangular", 16, 0.65, pictures=True)
    assert memory.check_run_memory("triangular", 16, 0.65, pictures=True, available=est.peak) == est
    with pytest.raises(Exception, match="L = 16 needs about"):
        memory.check_run_memory("triangular", 16, 0.65, pictures=True, available=est.peak - 1)
    # the pictures are the peak here: a machine with room for the run only is told to pass --no-plot
    no_pictures = memory.estimate_run_memory("triangular", 16, 0.65)
    assert no_pictures.peak < est.peak
    with pytest.raises(Exception, match="--no-plot"):
        memory.check_run_memory("triangular", 16, 0.65, pictures=True, available=no_pictures.peak)
    monkeypatch.setattr(memory, "available_memory", lambda: no_pictures.peak)
    args = ["run", "-L", "16", "-p", "0.65", "-q", "--max-breaks", "1"]
    res = CliRunner().invoke(main, [*args, "-o", str(tmp_path / "a.h5")])
    assert res.exit_code == 2 and "--no-plot" in res.output and len(_lines(res.output)) == 1, res.output
    res = CliRunner().invoke(main, [*args, "--no-plot", "-o", str(tmp_path / "b.h5")])
    assert res.exit_code == 0, res.output


def test_available_memory_reads_meminfo_and_cgroup_limits(tmp_path):
    """Catches: MemAvailable taken in bytes (the kB unit dropped: 1024x too
    little, every run refused)."""
    (tmp_path / "meminfo").write_text("MemTotal:       24683588 kB\nMemFree:  100 kB\nMemAvailable:   2000 kB\n")
    assert memory._meminfo_available(tmp_path / "meminfo") == 2000 * 1024
    assert memory._meminfo_available(tmp_path / "missing") is None
    v2 = tmp_path / "v2"
    v2.mkdir()
    (v2 / "memory.max").write_text("max\n")
    (v2 / "memory.current").write_text("123\n")
    assert memory._cgroup_available(v2) is None
    (v2 / "memory.max").write_text("1000\n")
    assert memory._cgroup_available(v2) == 877
    v1 = tmp_path / "v1" / "memory"
    v1.mkdir(parents=True)
    (v1 / "memory.limit_in_bytes").write_text("9223372036854771712\n")
    (v1 / "memory.usage_in_bytes").write_text("5\n")
    assert memory._cgroup_available(tmp_path / "v1") is None
    (v1 / "memory.limit_in_bytes").write_text("50\n")
    assert memory._cgroup_available(tmp_path / "v1") == 45
    avail = memory.available_memory()
    assert avail is None or avail > 0
