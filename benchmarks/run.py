"""netfrac benchmarks: one command, a printed table (and a JSON file).

    python benchmarks/run.py            # everything (about 5-10 minutes on one core)
    python benchmarks/run.py --quick    # smaller sizes, for a smoke test

Measures, on one core:
 1. force+energy evaluation (public kernel) and the minimizer's force pass, ns per bond;
 2. one relaxation of an L = 256, p = 0.65 network from a 5 % affine uniaxial
    strain to F_RMS = 1e-5: iterations and seconds, with the paper's criterion
    (RMS and max node force) and with the RMS criterion alone (what a
    LAMMPS force-norm tolerance converted to RMS checks);
 3. re-relaxation after breaking the most stretched bond, L = 128, p = 0.65,
    at 5 % strain: median over 20 successive breaks;
 4. whole runs to failure, p = 0.65, lambda = 0.03, seed 1.
Times are the best of a few repeats (the machines are shared and noisy).
Reference numbers (LAMMPS PyPI wheel, FIRE with a tuned time step, RMS
criterion; JAX-MD) are those quoted in the project's issues, measured on the
same kind of machine; they are not re-measured here.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from netfrac import __version__
from netfrac.mechanics import _kernels
from netfrac.mechanics import max_ratio
from netfrac.minimize import FireOptions, relax
from netfrac.minimize.fire import Workspace
from netfrac.network import NetworkSpec, build_network
from netfrac.protocol import ProtocolOptions
from netfrac.simulation import simulate

REFERENCE = {  # quoted in the issues (LAMMPS unless said otherwise)
    "force_ns_per_bond": 11.5,
    "relax_L256_seconds": 2.46,
    "relax_L256_iterations": 711,
    "relax_L256_jaxmd_seconds": 2.06,
    "rerelax_L128_seconds": 0.131,
    "run_L64_seconds": 27.7,
    "run_L128_seconds": 204.0,
}


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def strained(net, eps=0.05):
    pos = net.positions.copy()
    box = net.box.copy()
    pos[:, 1] *= 1 + eps
    box[1, 1] *= 1 + eps
    return pos, box


def bench_force(L, p, repeats=5):
    net = build_network(NetworkSpec(size=L, occupation=p, seed=1))
    intact = np.ones(net.N_in, bool)
    pos, box = strained(net)
    f = np.zeros_like(pos)
    inv = 1.0 / net.rest_length
    n = max(3, int(2e7 / net.N_in))
    out = {}
    for name, call in (
        ("force+energy", lambda: _kernels.energy_forces(pos, box, net.bonds, net.shifts, net.rest_length, intact, f)),
        ("force pass", lambda: _kernels.add_forces(pos, box, net.bonds, net.shifts, inv, intact, f)),
    ):
        call()
        best = np.inf
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(n):
                call()
            best = min(best, (time.perf_counter() - t) / n)
        out[name] = best / net.N_in * 1e9
    # bytes the force pass must move at least once: bond arrays + node positions and forces
    d = net.dim
    bytes_per_bond = (2 * 4 + d * 1 + 8 + 1) + (net.n_nodes * d * 8 * 3) / net.N_in
    return net.N_in, out, bytes_per_bond


def bench_relax(L=256, p=0.65, repeats=3, **fire):
    net = build_network(NetworkSpec(size=L, occupation=p, seed=1))
    intact = np.ones(net.N_in, bool)
    ws = Workspace(net)
    best, its = np.inf, None
    for _ in range(repeats):
        pos, box = strained(net)
        t = time.perf_counter()
        res = relax(pos, box, net, intact, FireOptions(**fire), ws)
        best = min(best, time.perf_counter() - t)
        its = res.iterations
    return best, its, net.N_in


def bench_rerelax(L=128, p=0.65, n_breaks=20, **fire):
    net = build_network(NetworkSpec(size=L, occupation=p, seed=1))
    intact = np.ones(net.N_in, bool)
    ws = Workspace(net)
    pos, box = strained(net)
    opts = FireOptions(**fire)
    relax(pos, box, net, intact, opts, ws)
    times, its = [], []
    for _ in range(n_breaks):
        b, _, _ = max_ratio(pos, box, net, intact)
        intact[b] = False
        t = time.perf_counter()
        res = relax(pos, box, net, intact, opts, ws)
        times.append(time.perf_counter() - t)
        its.append(res.iterations)
    return statistics.median(times), statistics.median(its)


def bench_run(L, **fire):
    spec = NetworkSpec(size=L, occupation=0.65, seed=1)
    res = simulate(spec, ProtocolOptions(fire=FireOptions(**fire)))
    return res.timing["wall_seconds"], len(res.breaks["bond"]), res.timing["relaxations"], res.timing["iterations"], res.status


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes only (smoke test)")
    ap.add_argument("--skip-runs", action="store_true", help="skip the whole runs (item 4)")
    ap.add_argument("--json", default="benchmarks/results/latest.json")
    args = ap.parse_args()
    rows = []
    results = {"machine": cpu_name(), "cores": os.cpu_count(), "netfrac": __version__,
               "python": platform.python_version(), "date": time.strftime("%Y-%m-%d %H:%M")}

    def row(item, value, unit, ref=None, note=""):
        ratio = f"{ref / value:.2f}x" if ref else ""
        rows.append((item, f"{value:.4g}", unit, f"{ref:.4g}" if ref else "", ratio, note))
        print(f"  {item}: {value:.4g} {unit} {note}", flush=True)

    sizes = (64,) if args.quick else (256, 1024)
    for L in sizes:
        for p in (0.65, 1.0):
            m, ns, bpb = bench_force(L, p)
            results[f"force_L{L}_p{p}"] = ns
            row(f"1. force+energy, L={L}, p={p} ({m} bonds)", ns["force+energy"], "ns/bond",
                REFERENCE["force_ns_per_bond"] if p == 0.65 else None)
            row(f"1. minimizer force pass, L={L}, p={p}", ns["force pass"], "ns/bond", None,
                f"(>= {bpb:.0f} bytes/bond moved)")
    L2 = 64 if args.quick else 256
    for crit, kw in (("RMS and max force", {}), ("RMS only", {"max_force_criterion": False})):
        t, its, m = bench_relax(L2, **kw)
        results[f"relax_L{L2}_{crit}"] = {"seconds": t, "iterations": its}
        row(f"2. relax 5% strain, L={L2}, {crit}", t, "s", REFERENCE["relax_L256_seconds"] if L2 == 256 else None,
            f"({its} iterations; LAMMPS 711, RMS only)")
    L3 = 32 if args.quick else 128
    for crit, kw in (("RMS and max force", {}), ("RMS only", {"max_force_criterion": False})):
        t, its = bench_rerelax(L3, **kw)
        results[f"rerelax_L{L3}_{crit}"] = {"seconds": t, "iterations": its}
        row(f"3. re-relax after a break, L={L3}, {crit} (median of 20)", t, "s",
            REFERENCE["rerelax_L128_seconds"] if L3 == 128 else None, f"({its:.0f} iterations)")
    if not args.skip_runs:
        for L in ((16, 32) if args.quick else (64, 128)):
            for crit, kw in (("RMS and max force", {}), ("RMS only", {"max_force_criterion": False})):
                t, nb, nr, ni, status = bench_run(L, **kw)
                results[f"run_L{L}_{crit}"] = {"seconds": t, "breaks": nb, "relaxations": nr, "iterations": ni}
                ref = REFERENCE.get(f"run_L{L}_seconds")
                row(f"4. run to failure, L={L}, {crit}", t, "s", ref,
                    f"({nb} breaks, {nr} relaxations, {ni} iterations; LAMMPS: "
                    + ("291 breaks, 1437 relax." if L == 64 else "747 breaks, 2789 relax." if L == 128 else "-") + ")")

    print()
    print(f"machine: {results['machine']} ({results['cores']} cores; one core used), netfrac {__version__}, "
          f"Python {results['python']}, {results['date']}")
    header = ("benchmark", "netfrac", "unit", "reference", "speed-up", "notes")
    widths = [max(len(str(r[k])) for r in rows + [header]) for k in range(6)]
    line = "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |"
    print(line)
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print("| " + " | ".join(str(c).ljust(w) for c, w in zip(r, widths)) + " |")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
