"""Export a run for OVITO (GSD) and LAMMPS (data file), and read both back.

Writes, into the output folder: run.h5, states.gsd (three frames: the
initial, peak and final states), final.data (a LAMMPS data file of the
final state's intact bonds), and prints what the GSD file holds.

    python docs/examples/export_states.py -L 24 -o export
"""

import argparse
from pathlib import Path

import gsd.hoomd
import numpy as np

from netfrac import NetworkSpec, ProtocolOptions, ThresholdSpec, simulate, write_run
from netfrac.analysis.states import break_order, network_state
from netfrac.io import read_lammps_data, write_gsd, write_lammps_data


def main(argv=None):
    parser = argparse.ArgumentParser(description="GSD and LAMMPS exports of a run.")
    parser.add_argument("-L", "--size", type=int, default=24, help="linear size L (even)")
    parser.add_argument("-o", "--output", default="export", help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)

    spec = NetworkSpec(size=args.size, occupation=0.7, threshold=ThresholdSpec.uniform(0.02, 0.05), seed=3)
    result = simulate(spec, ProtocolOptions())
    write_run(out / "run.h5", result)
    net = result.network
    print(f"status {result.status}: {net.n_nodes} nodes, {net.N_in} bonds, {len(result.breaks['bond'])} broken")

    # Three states of the run; "peak" is the run's own state of largest stress.
    states = [network_state(result, name) for name in ("initial", "peak", "final")]
    gsd_path = write_gsd(out / "states.gsd", net, states, bond_data={"break_order": break_order(result)})

    # The same file through the gsd package (what OVITO and freud read).
    with gsd.hoomd.open(gsd_path, mode="r") as trajectory:
        print(f"{gsd_path}: {len(trajectory)} frames")
        for state, frame in zip(states, trajectory):
            intact = frame.bonds.typeid == frame.bonds.types.index("intact")
            ratio = frame.log["bonds/ratio"][intact]   # strain / threshold; a bond breaks above 1
            print(f"  {state.name:8s} strain {float(frame.log['strain'][0]):.5f}  "
                  f"particles {frame.particles.N}  bonds {frame.bonds.N} ({int(np.sum(~intact))} broken)  "
                  f"largest ratio of an intact bond {float(np.max(ratio)):.3f}")

    # LAMMPS: the final state's intact bonds (atom_style bond; read_data in LAMMPS).
    final = states[-1]
    data_path = write_lammps_data(out / "final.data", box=final.box, positions=final.positions,
                                  bonds=net.bonds[final.intact], rest_length=net.rest_length[final.intact],
                                  shifts=net.shifts[final.intact], title="netfrac final state")
    back = read_lammps_data(data_path)   # geometry only: thresholds are placeholders
    print(f"{data_path}: {back.n_nodes} atoms, {back.N_in} bonds")


if __name__ == "__main__":
    main()
