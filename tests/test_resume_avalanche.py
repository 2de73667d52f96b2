"""Resuming inside an avalanche: the protocol state is complete at every
record (step or break), so a run continued from a copy of it, or from a
checkpoint written at any record, is bit-identical to the uninterrupted run;
``should_stop`` stops a run at a safe point with a checkpoint there."""

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from netfrac.errors import RunInterrupted
from netfrac.mechanics import max_ratio
from netfrac.io.checkpoint import checkpoint_files, checkpoint_path, read_checkpoint
from netfrac.network import NetworkSpec, ThresholdSpec, build_network
from netfrac.protocol import BreakRecord, EndRecord, ProtocolOptions, ProtocolState, StepRecord, quasistatic
from netfrac.simulation import Checkpointing, resume, simulate

#: brittle: one avalanche of 26 breaks at L = 12 breaks the network in two
BRITTLE = NetworkSpec(size=12, occupation=1.0, seed=1, threshold=ThresholdSpec.constant(0.1))
#: eleven avalanches, 164 steps, rejected refinement tries before most avalanches
DILUTED = NetworkSpec(size=12, occupation=0.9, seed=1, threshold=ThresholdSpec.constant(0.1))
#: the active region accepts 25 of the 26 relaxations after breaks at L = 12
ACTIVE = ProtocolOptions(active_radius=2, active_max_fraction=1.0)

CASES = {
    "brittle": (BRITTLE, ProtocolOptions()),
    "brittle-active": (BRITTLE, ACTIVE),
    #: stopped by max_breaks inside the avalanche, bonds still over threshold
    "brittle-max-breaks": (BRITTLE, ProtocolOptions(max_breaks=12)),
    "diluted": (DILUTED, ProtocolOptions()),
    "diluted-active-decade-affine": (DILUTED, ProtocolOptions(active_radius=2, active_max_fraction=1.0,
                                                             onset="decade", predictor="affine")),
    #: Newton strain steps: a resumed run builds a fresh Newton workspace
    "diluted-newton": (DILUTED, ProtocolOptions(strain_minimizer="newton")),
}


class Killed(Exception):
    pass


def assert_same_state(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), f.name
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        else:
            assert x == y or (x != x and y != y), (f.name, x, y)


def assert_same_result(a, b):
    for cols_a, cols_b in ((a.steps, b.steps), (a.breaks, b.breaks)):
        assert cols_a.keys() == cols_b.keys()
        for k in cols_a:
            assert cols_a[k].dtype == cols_b[k].dtype and np.array_equal(cols_a[k], cols_b[k]), k
    assert np.array_equal(a.final_positions, b.final_positions)
    assert np.array_equal(a.final_box, b.final_box)
    assert np.array_equal(a.final_intact, b.final_intact)
    assert a.final_strain == b.final_strain
    assert (a.status, a.reason) == (b.status, b.reason)
    for k in ("relaxations", "iterations", "local_relaxations"):
        assert a.timing[k] == b.timing[k], k
    for k in ("positions", "box", "intact"):
        assert np.array_equal(a.peak[k], b.peak[k]), k
    assert (a.peak["strain"], a.peak["stress"]) == (b.peak["strain"], b.peak["stress"])
    assert a.observables.keys() == b.observables.keys()
    for k, v in a.observables.items():
        w = b.observables[k]
        assert v == w or (v != v and w != w), k


def final_avalanche(result) -> np.ndarray:
    """n_broken of the break records of the last avalanche."""
    strain = result.breaks["strain"]
    return result.breaks["n_broken"][strain == strain[-1]]


@pytest.fixture(scope="module")
def runs():
    """Per case: the network, its options, every record of one uninterrupted
    run, a deep copy of the state at each record, and the final state."""
    out = {}
    for name, (spec, options) in CASES.items():
        network = build_network(spec)
        records, snapshots = [], []
        state = ProtocolState.at_rest(network)  # updated in place by the protocol
        for rec in quasistatic(network, options, state):
            records.append(rec)
            snapshots.append(copy.deepcopy(state))
        out[name] = (network, options, records, snapshots, state)
    return out


def test_the_cases_exercise_what_they_should(runs):
    """The cases hold long avalanches, avalanche steps with rejected tries,
    active-region acceptances and the secant predictor's memory inside an
    avalanche (else the resume tests below would test little).

    Catches: a case drifting into testing nothing, e.g. ACTIVE left at the
    default ``active_max_fraction`` 0.25 (no region is ever accepted at L = 12)."""
    brittle = runs["brittle"][2]
    assert sum(isinstance(r, BreakRecord) for r in brittle) >= 20
    assert isinstance(brittle[-1], EndRecord) and brittle[-1].status == "completed"
    network, _, stopped, snapshots, _ = runs["brittle-max-breaks"]
    assert stopped[-1].status == "stopped" and isinstance(stopped[-3], BreakRecord)
    assert max_ratio(snapshots[-3].positions, snapshots[-3].box, network, snapshots[-3].intact)[2] > 0
    diluted = runs["diluted"][2]
    assert any(isinstance(r, StepRecord) and r.n_rejected > 0 and r.stress != r.stress_pre for r in diluted)
    assert runs["brittle-active"][4].local_relaxations >= 20
    assert runs["diluted-active-decade-affine"][4].local_relaxations >= 20
    inside = [s for r, s in zip(runs["brittle"][2], runs["brittle"][3]) if isinstance(r, BreakRecord)]
    assert all(s.in_avalanche and s.secant is not None for s in inside)


@pytest.mark.parametrize("case", list(CASES))
def test_resume_from_a_copy_of_the_state_at_any_record(runs, case):
    """From the state at every break record, at the first five step records
    with rejected tries, and at every 25th record, ``quasistatic``
    yields exactly the rest of the uninterrupted run's records and ends in
    its final state (every field of ProtocolState equal).

    Catches: re-deriving nothing on resume (``n_over = 0`` for
    ``best, r_max, n_over = max_ratio(...)`` in the ``st.in_avalanche``
    branch: the resumed avalanche stops at once); not marking the avalanche
    in the state (``st.in_avalanche = True`` dropped: a resumed run takes a
    new strain step in the middle of an avalanche); ``st.stress_now =
    stress_after`` moved after the ``yield record`` (the resumed break's
    stress_before is stale); the step record's ``st.n_rejected =
    st.rejected_iterations = 0`` moved after its ``yield`` (a run resumed
    there counts the step's tries twice); ignoring ``pending_end`` on resume
    (always re-deriving the top bond: a run resumed at its last break breaks
    on)."""
    network, options, records, snapshots, final = runs[case]
    breaks = [i for i, r in enumerate(records) if isinstance(r, BreakRecord)]
    rejected = [i for i, r in enumerate(records) if isinstance(r, StepRecord) and r.n_rejected > 0][:5]
    picks = sorted(set(breaks + rejected + list(range(0, len(records) - 1, 25))))
    assert len(breaks) >= 12 and len(rejected) >= 2
    for i in picks:
        state = copy.deepcopy(snapshots[i])
        rest = list(quasistatic(network, options, state))
        assert rest == records[i + 1:], (case, i, records[i])
        assert_same_state(final, state)


def _kill_at(n_broken):
    def observer(record, state):
        if isinstance(record, BreakRecord) and record.n_broken == n_broken:
            raise Killed

    return observer


@pytest.mark.parametrize("case", ["brittle", "brittle-active"])
@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_should_stop_inside_the_final_avalanche_then_resume(tmp_path, case, where):
    """``should_stop`` turning True at a break record of the final avalanche
    stops the run there: the checkpoint written holds the state at exactly
    that break (inside the avalanche), RunInterrupted names it, and
    ``resume`` finishes the run with records bit-identical to an
    uninterrupted run's.  ``checkpoint_files`` names both files written.

    Catches: writing the checkpoint on a stop only when one is due (no
    ``written = write(...)`` in ``_drive``'s stop branch: the checkpoint is
    missing); the rejected-try counters reset when the protocol (re)starts,
    as the local counters were (``st.n_rejected = st.rejected_iterations =
    0`` before the main loop: the resumed avalanche's step record loses its
    tries); a reader that drops the state's ``stress_pre`` (the closing step
    record's stress_pre comes back 0).""" 
    spec, options = CASES[case]
    twin = simulate(spec, options)
    last = final_avalanche(twin)
    assert len(last) >= 20
    assert twin.steps["n_rejected"][-1] > 0
    stop_at = int({"first": last[0], "middle": last[len(last) // 2], "last": last[-1]}[where])
    run = tmp_path / "run.h5"
    ckpt = checkpoint_path(run)
    seen = []

    with pytest.raises(RunInterrupted) as exc:
        simulate(spec, options, observers=[lambda rec, st: seen.append(rec)],
                 checkpoint=Checkpointing(path=ckpt, every_breaks=None, every_seconds=None),
                 should_stop=lambda: isinstance(seen[-1], BreakRecord) and seen[-1].n_broken == stop_at)
    assert exc.value.checkpoint == ckpt
    assert checkpoint_files(run) == [ckpt, run.with_name("run.h5.net")]
    assert all(p.is_file() for p in checkpoint_files(run))
    _, _, steps, breaks, state, _ = read_checkpoint(ckpt)
    assert state.n_broken == stop_at and len(breaks["bond"]) == stop_at
    assert state.in_avalanche and state.end is None
    assert (state.pending_end is not None) == (where == "last")
    resumed = resume(ckpt)
    assert_same_result(resumed, twin)
    for p in checkpoint_files(run):
        p.unlink()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("case", ["brittle", "brittle-active", "diluted"])
def test_a_hard_kill_in_the_final_avalanche_loses_at_most_the_checkpoint_interval(tmp_path, case):
    """Checkpoints every 5 breaks are written inside avalanches too: a run
    killed hard (no final checkpoint) 2 breaks before the end of its final
    avalanche leaves a checkpoint holding at least n_broken - 5 breaks, from
    inside the avalanche when that is long enough, and resuming it gives the
    uninterrupted run's records bit for bit.

    Catches: checkpointing at step records only (``isinstance(rec,
    StepRecord)`` back in ``_drive``'s trigger: the brittle run has no
    checkpoint at all, the diluted one an old one)."""
    spec, options = CASES[case]
    twin = simulate(spec, options)
    last = final_avalanche(twin)
    kill_at = int(twin.breaks["n_broken"][-1]) - 2
    ckpt = tmp_path / "run.h5.ckpt"
    with pytest.raises(Killed):
        simulate(spec, options, observers=[_kill_at(kill_at)],
                 checkpoint=Checkpointing(path=ckpt, every_breaks=5, every_seconds=None))
    _, _, _, breaks, state, _ = read_checkpoint(ckpt)
    assert kill_at - 5 <= state.n_broken < kill_at
    assert len(breaks["bond"]) == state.n_broken
    if len(last) >= 10:
        assert state.in_avalanche
    assert_same_result(resume(ckpt), twin)


def test_a_resumed_run_checkpoints_and_stops_again(tmp_path):
    """A resumed run keeps checkpointing inside the avalanche and can be
    stopped again; the twice-resumed run still equals the uninterrupted one.

    Catches: ``resume`` dropping ``should_stop`` (not passed on to ``_drive``:
    the resumed run runs to the end)."""
    spec, options = CASES["brittle-active"]
    twin = simulate(spec, options)
    last = final_avalanche(twin)
    ckpt = tmp_path / "run.h5.ckpt"
    cp = Checkpointing(path=ckpt, every_breaks=3, every_seconds=None)
    for stop_at in (int(last[4]), int(last[15])):
        seen = []
        stop = lambda: isinstance(seen[-1], BreakRecord) and seen[-1].n_broken == stop_at  # noqa: E731
        obs = [lambda rec, st: seen.append(rec)]
        with pytest.raises(RunInterrupted):
            if stop_at == int(last[4]):
                simulate(spec, options, observers=obs, checkpoint=cp, should_stop=stop)
            else:
                resume(ckpt, observers=obs, checkpoint=cp, should_stop=stop)
        assert read_checkpoint(ckpt)[4].n_broken == stop_at
    assert_same_result(resume(ckpt), twin)


def test_run_interrupted_without_checkpointing_and_through_pickle(tmp_path):
    """Without checkpointing a stop raises RunInterrupted with checkpoint
    None and writes nothing; the exception keeps its attribute and message
    through pickle (process pools send it back).

    Catches: an exception class without ``__reduce__`` (unpickling calls
    ``RunInterrupted(message)``: the message comes back garbled, "checkpoint
    written to run interrupted ...")."""
    with pytest.raises(RunInterrupted) as exc:
        simulate(BRITTLE, ProtocolOptions(), should_stop=lambda: True)
    assert exc.value.checkpoint is None and "no checkpoint" in str(exc.value)
    sent = RunInterrupted(tmp_path / "x.ckpt")
    err = pickle.loads(pickle.dumps(sent))
    assert type(err) is RunInterrupted and err.checkpoint == tmp_path / "x.ckpt"
    assert str(err) == str(sent) and err.args == sent.args
    assert list(tmp_path.iterdir()) == []


def test_should_stop_is_not_polled_after_the_end_record(tmp_path):
    """A run that reaches its EndRecord returns its result; ``should_stop``
    is polled after every other record (and may stop at the final step
    record, whose checkpoint resumes to just the end record).

    Catches: polling after the EndRecord (a finished run raising
    RunInterrupted instead of returning)."""
    calls = []
    twin = simulate(BRITTLE, ProtocolOptions(), should_stop=lambda: bool(calls.append(1)))
    assert len(calls) == len(twin.steps["strain"]) + len(twin.breaks["bond"])
    ckpt = tmp_path / "run.h5.ckpt"
    n = [0]

    def stop():
        n[0] += 1
        return n[0] == len(calls)  # the final step record

    with pytest.raises(RunInterrupted):
        simulate(BRITTLE, ProtocolOptions(), checkpoint=Checkpointing(path=ckpt, every_breaks=None, every_seconds=None),
                 should_stop=stop)
    assert read_checkpoint(ckpt)[4].end is not None
    assert_same_result(resume(ckpt), twin)
