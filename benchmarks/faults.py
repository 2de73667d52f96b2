"""Soak test of the campaign runner under faults: lost and duplicated runs.

    python benchmarks/faults.py [--runs N] [--seconds S] [--runners K] [--workers J] [--seed X] [--folder DIR]

A campaign of N tiny runs (triangular L = 8 and 12, defaults: 300 runs) is
worked on by K runners at once (``netfrac campaign run -j J``, defaults 2
and 2) while, every 1-4 seconds (random), one of these faults is dealt:

    worker-kill    SIGKILL of a pool worker in the middle of a run (a lock's holder)
    runner-kill    SIGKILL of a runner alone (its workers must end themselves)
    group-kill     SIGKILL of a runner and its workers at once
    runner-term    SIGTERM of a runner (clean stop: exit 143 within 10 s)
    runner-int     SIGINT of a runner's process group, as Ctrl-C (clean stop: 130)

A runner that ended is started again, until every run has a run file or a
failure record or S seconds (default 240) have passed.  Then one clean
``netfrac campaign run --retry-failed`` finishes the campaign.  Reported:

    lost           runs of the plan without a run file at the end (must be 0)
    duplicated     runs completed more than once (claims/events.log; must be 0)
    orphans        processes of a dead runner still alive 8 s after it (must be 0)
    clean stops    SIGTERM -> 143, SIGINT -> 130, within 10 s (a runner signalled while
                   still importing, before it has workers, just dies: counted apart)
    table          the final table against the same campaign run once, in one
                   process, without faults (every column but wall_seconds)

and the faults dealt, clean-stop exit codes and times, takeovers, runs
failed by lost workers (all completed by the retry), and timings.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import psutil
import pyarrow.parquet as pq

from netfrac.campaign import campaign_status, claims, collect, parse_spec, plan, run_campaign

SPEC = """
[campaign]
name = "soak"
seed = 2025
output = "out"

[grid]
size = [8, 12]
configurations = [{n8}, {n12}]
occupation = [0.65]
threshold = [0.03]

[checkpoint]
every_breaks = 10
"""

FAULTS = ["worker-kill"] * 4 + ["runner-kill"] * 2 + ["group-kill"] * 2 + ["runner-term", "runner-int"]


class Runner:
    def __init__(self, spec_file: Path, workers: int):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "netfrac.cli.main", "campaign", "run", str(spec_file), "-j", str(workers), "-q"],
            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.pid = self.proc.pid
        self.seen: dict[int, float] = {}  # its descendants, as sampled: pid -> start time
        self.ended_at = None
        self.clean_stop = None  # (signal name, signalled at) when a clean stop was asked

    def sample(self):
        try:
            for p in psutil.Process(self.pid).children(recursive=True):
                self.seen.setdefault(p.pid, p.create_time())
        except psutil.Error:
            pass


def alive(pid: int, started: float) -> bool:
    """Whether process ``pid``, started at ``started``, still runs (not a zombie)."""
    try:
        p = psutil.Process(pid)
        return p.create_time() == started and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def settled(directory: Path, ids) -> bool:
    """Every run has a run file or a failure record."""
    return all((directory / "runs" / f"{i}.h5").is_file() or (directory / "failures" / f"{i}.json").is_file()
               for i in ids)


def rows(directory):
    return sorted(pq.read_table(collect(directory)).to_pylist(), key=lambda r: r["id"])


def table_differences(a, b) -> int:
    if [r["id"] for r in a] != [r["id"] for r in b]:
        return max(len(a), len(b))
    bad = 0
    for ra, rb in zip(a, b):
        for k in ra:
            if k == "wall_seconds":
                continue
            if not (ra[k] == rb.get(k) or (ra[k] != ra[k] and rb.get(k) != rb.get(k))):
                bad += 1
                break
    return bad


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--seconds", type=float, default=240.0)
    ap.add_argument("--runners", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--folder", default=None, help="work folder [default: a new temporary folder]")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    base = Path(args.folder or tempfile.mkdtemp(prefix="netfrac-soak-"))
    base.mkdir(parents=True, exist_ok=True)
    n12 = args.runs // 3
    text = SPEC.format(n8=args.runs - n12, n12=n12)
    spec_file = base / "soak.toml"
    spec_file.write_text(text)
    spec = parse_spec(text, base=base)
    ids = [t.id for t in plan(spec)]

    faults = Counter()
    stops = []  # (signal, exit code, seconds to exit)
    orphans = []
    runners: list[Runner] = []
    ended: list[Runner] = []
    t_start = time.monotonic()
    next_fault = t_start + rng.uniform(1, 4)
    try:
        while time.monotonic() - t_start < args.seconds and not settled(spec.output, ids):
            for r in list(runners):
                r.sample()
                if r.proc.poll() is not None:
                    r.ended_at = time.monotonic()
                    if r.clean_stop is not None:
                        name, asked = r.clean_stop
                        stops.append((name, r.proc.returncode, r.ended_at - asked, bool(r.seen)))
                    runners.remove(r)
                    ended.append(r)
            while len(runners) < args.runners:
                runners.append(Runner(spec_file, args.workers))
            for r in list(ended):  # a dead runner's processes must be gone within the grace time
                if time.monotonic() - r.ended_at > 8:
                    orphans += [p for p, t0 in r.seen.items() if alive(p, t0)]
                    ended.remove(r)
            now = time.monotonic()
            if now >= next_fault:
                next_fault = now + rng.uniform(1, 4)
                kind = rng.choice(FAULTS)
                live = [r for r in runners if r.clean_stop is None and r.proc.poll() is None]
                if kind == "worker-kill":
                    locks = list(claims.claims_dir(spec.output).glob("*.lock"))
                    rng.shuffle(locks)
                    for lock in locks:
                        try:
                            pid = json.loads(lock.read_text())["pid"]
                        except (OSError, ValueError, KeyError):
                            continue
                        if any(pid in r.seen for r in runners):
                            with_suppress(lambda: os.kill(pid, signal.SIGKILL))
                            faults[kind] += 1
                            break
                elif live:
                    r = rng.choice(live)
                    if kind == "runner-kill":
                        with_suppress(lambda: os.kill(r.pid, signal.SIGKILL))
                    elif kind == "group-kill":
                        with_suppress(lambda: os.killpg(r.pid, signal.SIGKILL))
                    elif kind == "runner-term":
                        r.clean_stop = ("SIGTERM", time.monotonic())
                        with_suppress(lambda: os.kill(r.pid, signal.SIGTERM))
                    else:
                        r.clean_stop = ("SIGINT", time.monotonic())
                        with_suppress(lambda: os.killpg(r.pid, signal.SIGINT))
                    faults[kind] += 1
            time.sleep(0.05)
        soak_seconds = time.monotonic() - t_start
        for r in runners:  # the soak is over: stop the survivors cleanly (unless asked already)
            if r.clean_stop is None:
                r.clean_stop = ("SIGTERM", time.monotonic())
                with_suppress(lambda: os.kill(r.pid, signal.SIGTERM))
        for r in runners:
            try:
                r.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                with_suppress(lambda: os.killpg(r.pid, signal.SIGKILL))
                r.proc.wait()
            stops.append((r.clean_stop[0], r.proc.returncode, time.monotonic() - r.clean_stop[1], bool(r.seen)))
            r.ended_at = time.monotonic()
            ended.append(r)
        time.sleep(8)
        for r in ended:
            orphans += [p for p, t0 in r.seen.items() if alive(p, t0)]
    finally:
        for r in runners:
            with_suppress(lambda: os.killpg(r.pid, signal.SIGKILL))

    before_final = campaign_status(spec)
    worker_failures = 0
    for f in (spec.output / "failures").glob("*.json"):
        try:
            worker_failures += json.loads(f.read_text())["message"].startswith("worker process died")
        except (OSError, ValueError, KeyError):
            pass
    t = time.monotonic()
    final = subprocess.run([sys.executable, "-m", "netfrac.cli.main", "campaign", "run", str(spec_file), "-j",
                            str(args.workers), "-q", "--retry-failed"], capture_output=True, text=True)
    final_seconds = time.monotonic() - t

    ev = claims.read_events(spec.output)
    completed = Counter(e["id"] for e in ev if e["event"] == "completed")
    events = Counter(e["event"] for e in ev)
    runs = spec.output / "runs"
    lost = [i for i in ids if not (runs / f"{i}.h5").is_file()]
    duplicated = {i: n for i, n in completed.items() if n > 1}
    leftover_locks = list(claims.claims_dir(spec.output).glob("*.lock"))

    ref = replace(spec, output=base / "reference", source_text=text)
    t = time.monotonic()
    run_campaign(ref, workers=0, progress=False)
    ref_seconds = time.monotonic() - t
    differing = table_differences(rows(spec.output), rows(ref.output))

    # a runner signalled before its handlers were installed (still importing: no worker yet)
    # dies by the signal, which is fine: it had started nothing
    early = [s for s in stops if s[1] == -getattr(signal, s[0]) and not s[3]]
    stops = [s for s in stops if s not in early]
    ok = not lost and not duplicated and not orphans and final.returncode == 0 and differing == 0 \
        and all(code == (143 if name == "SIGTERM" else 130) and secs < 10 for name, code, secs, _ in stops)
    out = []
    out.append(f"netfrac campaign soak: {len(ids)} runs (triangular L = 8, 12), {args.runners} runners x "
               f"{args.workers} workers, faults every 1-4 s, seed {args.seed}, {os.cpu_count()} cores")
    out.append(f"folder {base}")
    out.append("")
    out.append(f"{'quantity':44s} {'value':>12s}")
    out.append(f"{'-' * 44} {'-' * 12}")

    def line(name, value):
        out.append(f"{name:44s} {value:>12}")

    line("lost runs (no run file at the end)", len(lost))
    line("duplicated runs (completed twice)", len(duplicated))
    line("orphaned processes", len(orphans))
    line("table rows differing from the fault-free run", differing)
    line("final clean run exit status", final.returncode)
    for k in ["worker-kill", "runner-kill", "group-kill", "runner-term", "runner-int"]:
        line(f"faults dealt: {k}", faults[k])
    codes = Counter(f"{n}->{c}" for n, c, *_ in stops)
    line("clean stops (signal->exit status)", ", ".join(f"{k} x{v}" for k, v in sorted(codes.items())) or "-")
    line("slowest clean stop, s", f"{max((s[2] for s in stops), default=float('nan')):.2f}")
    line("signalled while starting (died, nothing begun)", len(early))
    line("runs interrupted at a checkpoint", events["interrupted"])
    line("runs resumed from a checkpoint", events["resume"])
    line("claims taken over (holder dead)", events["takeover"])
    line("stale claims removed by a starting runner", events["stale-claim-removed"])
    line("runs failed by a lost worker (retried)", worker_failures)
    line("runs done when the soak ended", f"{before_final['done']}/{len(ids)}")
    line("locks left at the end", len(leftover_locks))
    line("soak wall time, s", f"{soak_seconds:.1f}")
    line("final clean run wall time, s", f"{final_seconds:.1f}")
    line("fault-free run (1 process) wall time, s", f"{ref_seconds:.1f}")
    line("verdict", "PASS" if ok else "FAIL")
    print("\n".join(out), flush=True)
    if final.returncode != 0:
        print(final.stderr[-2000:])
    return 0 if ok else 1


def with_suppress(fn):
    try:
        fn()
    except (ProcessLookupError, PermissionError):
        pass


if __name__ == "__main__":
    sys.exit(main())
