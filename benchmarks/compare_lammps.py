"""Side-by-side relaxations: netfrac against LAMMPS (and JAX-MD if installed).

    pip install ".[bench]"            # lammps[mpi] from PyPI
    python benchmarks/compare_lammps.py [--quick]

Same network (exported with netfrac's LAMMPS writer), same 5 % affine
uniaxial strain, same tolerance, one process, one core:

1. one relaxation of an L = 256, p = 0.65 network from 5 % strain;
2. re-relaxation after breaking bonds one at a time at 5 % strain, L = 128:
   netfrac picks the 20 bonds (largest ratio first); LAMMPS deletes the same
   bonds in the same order; medians;
3. the same at L = 512 from 2 % strain (8 breaks), with netfrac's
   active-region relaxation (``active_radius`` 32, the paper's RMS and max
   criterion, netfrac.minimize.active) beside global relaxations.

LAMMPS: bond_style harmonic (K = 1/2, r0 = 1, i.e. unit springs), min_style
fire with the integrator and constants of netfrac's FIRE (semi-implicit
Euler, dt0 0.04, tmax 10 so dt_max 0.4, delaystep 5, dtgrow 1.1,
dtshrink 0.5, alpha0 0.1, alphashrink 0.99, no half step back, dmax
unlimited), ftol = F_RMS sqrt(N): LAMMPS checks the 2-norm of the whole
force vector, i.e. the RMS force per node.  netfrac is run both with that
criterion and with the paper's (RMS and largest node force); LAMMPS is
also run with ``min_modify norm max`` (largest per-atom force below F_RMS,
the paper's criterion: the max test implies the RMS one), and every
speed-up is taken against LAMMPS under the same criterion.  Prints a
table and writes benchmarks/results/compare_lammps.json.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from netfrac.io import write_lammps_data
from netfrac.mechanics import max_ratio
from netfrac.minimize import FireOptions, relax
from netfrac.minimize.active import ActiveRegion, ActiveRegionOptions
from netfrac.minimize.fire import Workspace
from netfrac.network import NetworkSpec, build_network

from run import strained  # benchmarks/run.py: the same 5 % affine strain in both scripts


def load_lammps():
    # the PyPI wheel links libmpi from the mpich wheel in <prefix>/lib
    for lib in (Path(sys.prefix) / "lib").glob("libmpi.so.12"):
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    from lammps import lammps

    return lammps


class Lammps:
    def __init__(self, lammps_cls, net, data_file, f_rms, norm="two"):
        self.lmp = lammps_cls(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        self.n = net.n_nodes
        # "two": the 2-norm of the whole force vector (RMS criterion after
        # scaling by sqrt(N)); "max": the largest per-atom force (the paper's
        # max criterion, which implies the RMS one)
        self.f_tol = float(f_rms * np.sqrt(net.n_nodes)) if norm == "two" else float(f_rms)
        for c in (
            "units lj", "dimension 2", "atom_style bond", "boundary p p p", "atom_modify map array",
            "bond_style harmonic", f"read_data {data_file}", "mass 1 1.0",  # Bond Coeffs are in the file
            "pair_style zero 1.5", "pair_coeff * *", "special_bonds lj 1 1 1", "comm_modify cutoff 2.0",
            "neighbor 0.5 bin", "neigh_modify every 10 delay 0 check yes",
            "timestep 0.04", "min_style fire",
            "min_modify integrator eulerimplicit tmax 10.0 tmin 0.0 delaystep 5 dtgrow 1.1 dtshrink 0.5 "
            "alpha0 0.1 alphashrink 0.99 halfstepback no dmax 100.0",
            f"min_modify norm {norm}",
            "thermo 0",
        ):
            self.lmp.command(c)

    def strain(self, eps):
        self.lmp.command(f"change_box all y scale {1 + eps!r} remap")

    def relax(self):
        self.lmp.command("reset_timestep 0")
        t = time.perf_counter()
        self.lmp.command(f"minimize 0.0 {self.f_tol!r} 10000000 10000000")
        dt = time.perf_counter() - t
        return dt, int(self.lmp.extract_global("ntimestep"))

    def delete_bond(self, i, j):
        self.lmp.command(f"group pair id {i + 1} {j + 1}")
        self.lmp.command("delete_bonds pair bond 1 remove special")
        self.lmp.command("group pair delete")


def netfrac_relax(net, pos, box, intact, ws, opts):
    t = time.perf_counter()
    res = relax(pos, box, net, intact, opts, ws)
    return time.perf_counter() - t, res.iterations


def bench_active(lammps_cls, tmp, L, n_breaks, eps=0.02):
    """Item 3: re-relaxations after the same breaks, global and active region."""
    net = build_network(NetworkSpec(size=L, occupation=0.65, seed=1))
    data = write_lammps_data(tmp / "a.data", box=net.box, positions=net.positions, bonds=net.bonds)
    full = FireOptions()
    ws = Workspace(net)
    pos0, box = strained(net, eps)
    intact0 = np.ones(net.N_in, bool)
    relax(pos0, box, net, intact0, full, ws)
    results = {}
    sequence = None
    for name, opts, radius in (("netfrac RMS and max, global", full, 0),
                               ("netfrac RMS only, global", FireOptions(max_force_criterion=False), 0),
                               ("netfrac RMS and max, active region R=32", full, 32)):
        pos, intact = pos0.copy(), intact0.copy()
        region = ActiveRegion(net, ActiveRegionOptions(radius=radius), ws) if radius else None
        times, its, seq = [], [], []
        for k in range(n_breaks):
            b = sequence[k] if sequence is not None else max_ratio(pos, box, net, intact)[0]
            intact[b] = False
            seq.append(b)
            t = time.perf_counter()
            res = region.relax(pos, box, intact, b, opts) if region else relax(pos, box, net, intact, opts, ws)
            times.append(time.perf_counter() - t)
            its.append(res.iterations)
        sequence = seq
        results[name] = (statistics.median(times), statistics.median(its))
        if region:
            print(f"  active region: {region.stats}", flush=True)
    results.update(lammps_rerelax(lammps_cls, net, data, eps, sequence))
    return same_criterion_rows(f"re-relax after a break, L={L}, {eps:.0%} strain (median of {n_breaks})", results)


def lammps_rerelax(lammps_cls, net, data, eps, sequence):
    """Median seconds and iterations of LAMMPS re-relaxations after deleting
    the bonds of ``sequence`` one at a time from a relaxed state at strain
    ``eps``, under both LAMMPS criteria."""
    results = {}
    for name, norm in (("lammps", "two"), ("lammps, max-force norm", "max")):
        lmp = Lammps(lammps_cls, net, data, 1e-5, norm=norm)
        lmp.strain(eps)
        lmp.relax()
        times, its = [], []
        for b in sequence:
            i, j = net.bonds[b]
            lmp.delete_bond(int(i), int(j))
            t, it = lmp.relax()
            times.append(t)
            its.append(it)
        lmp.lmp.close()
        results[name] = (statistics.median(times), statistics.median(its))
    return results


def same_criterion_rows(bench, results):
    """Rows with speed-ups against LAMMPS under the same criterion: "RMS
    only" against LAMMPS's 2-norm, "RMS and max" against its max-force norm."""
    rows = []
    for name, (t, it) in results.items():
        ref = results["lammps" if ("RMS only" in name or name == "lammps") else "lammps, max-force norm"][0]
        rows.append((bench, name, t, it, ref / t))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--skip-large", action="store_true", help="skip item 3 (L = 512)")
    ap.add_argument("--only-large", action="store_true", help="run item 3 (L = 512) only")
    args = ap.parse_args()
    lammps_cls = load_lammps()
    rows = []
    full = FireOptions()
    rms = FireOptions(max_force_criterion=False)
    rms2 = FireOptions(max_force_criterion=False, variant=2)
    tmp = Path(tempfile.mkdtemp())

    if args.only_large:
        return report(bench_active(lammps_cls, tmp, 64 if args.quick else 512, n_breaks=8), "compare_lammps_large.json")
    L1 = 64 if args.quick else 256
    net = build_network(NetworkSpec(size=L1, occupation=0.65, seed=1))
    data = write_lammps_data(tmp / "n.data", box=net.box, positions=net.positions, bonds=net.bonds)
    intact = np.ones(net.N_in, bool)
    ws = Workspace(net)
    best = {}
    for rep in range(3):
        for lname, norm in (("lammps", "two"), ("lammps, max-force norm", "max")):
            lmp = Lammps(lammps_cls, net, data, 1e-5, norm=norm)
            lmp.strain(0.05)
            best[lname] = min(best.get(lname, (np.inf, 0)), lmp.relax())
            lmp.lmp.close()
        for name, opts in (("netfrac RMS only", rms), ("netfrac FIRE 2.0, RMS only", rms2),
                           ("netfrac RMS and max", full)):
            pos, box = strained(net)
            best[name] = min(best.get(name, (np.inf, 0)), netfrac_relax(net, pos, box, intact, ws, opts))
    rows += same_criterion_rows(f"relax from 5 % strain, L={L1}", best)

    L2 = 32 if args.quick else 128
    net = build_network(NetworkSpec(size=L2, occupation=0.65, seed=1))
    data = write_lammps_data(tmp / "m.data", box=net.box, positions=net.positions, bonds=net.bonds)
    ws = Workspace(net)
    results = {}
    for name, opts in (("netfrac RMS only", rms), ("netfrac FIRE 2.0, RMS only", rms2),
                       ("netfrac RMS and max", full)):
        intact = np.ones(net.N_in, bool)
        pos, box = strained(net)
        relax(pos, box, net, intact, opts, ws)
        times, its, seq = [], [], []
        for _ in range(20):
            b, _, _ = max_ratio(pos, box, net, intact)
            intact[b] = False
            seq.append(b)
            t, it = netfrac_relax(net, pos, box, intact, ws, opts)
            times.append(t)
            its.append(it)
        results[name] = (statistics.median(times), statistics.median(its))
        if name == "netfrac RMS only":
            sequence = seq
    results.update(lammps_rerelax(lammps_cls, net, data, 0.05, sequence))
    rows += same_criterion_rows(f"re-relax after a break, L={L2} (median of 20)", results)

    if not args.skip_large:
        rows += bench_active(lammps_cls, tmp, 64 if args.quick else 512, n_breaks=8)

    report(rows, "compare_lammps.json")


def report(rows, name):
    print()
    print("| benchmark | code | seconds | iterations | speed-up vs LAMMPS |")
    print("|---|---|---|---|---|")
    for bench, code, t, it, sp in rows:
        print(f"| {bench} | {code} | {t:.4g} | {it} | {sp:.2f}x |")
    out = Path("benchmarks/results") / name
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps([dict(zip(("benchmark", "code", "seconds", "iterations", "speedup"), r)) for r in rows], indent=1))


if __name__ == "__main__":
    main()
