"""The shape of the paper's Fig. 1 at small L: damage at failure n_f and
strength sigma_c against bond occupation p, for lambda = 0.03.

Prints one table (mean and standard error over seeds, for each L and p) and
writes it as fig1_shape.csv into the output folder.  In the paper (L = 128)
n_f has a maximum near the isostatic point p = 2/3 and sigma_c grows with
p; at L = 8-16 the trend is there but noisy.  The script asserts nothing.

    python docs/examples/fig1_shape.py --sizes 8 12 16 --seeds 4 -o fig1
"""

import argparse
import csv
from pathlib import Path

from netfrac import NetworkSpec, ProtocolOptions, ThresholdSpec, simulate
from netfrac.analysis.ensemble import summarize

P_VALUES = [0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0]


def main(argv=None):
    parser = argparse.ArgumentParser(description="n_f and sigma_c against p (paper Fig. 1) at small L.")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 12, 16])
    parser.add_argument("--seeds", type=int, default=4, help="configurations per (L, p)")
    parser.add_argument("-p", "--occupations", type=float, nargs="+", default=P_VALUES)
    parser.add_argument("--threshold", type=float, default=0.03, help="lambda")
    parser.add_argument("-o", "--output", default="fig1", help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)

    rows = []
    header = f"{'L':>3s} {'p':>5s} {'runs':>5s} {'n_f':>8s} {'+-':>7s} {'sigma_c':>9s} {'+-':>8s}"
    print(f"lambda = {args.threshold}; mean +- standard error over completed runs")
    print(header)
    for L in args.sizes:
        for p in args.occupations:
            n_f, sigma_c, statuses = [], [], []
            for seed in range(args.seeds):
                spec = NetworkSpec(lattice="triangular", size=L, occupation=p,
                                   threshold=ThresholdSpec.constant(args.threshold), seed=seed)
                result = simulate(spec, ProtocolOptions())
                statuses.append(result.status)
                if result.status == "completed":   # the only runs with failure observables
                    n_f.append(result.observables["n_f"])
                    sigma_c.append(result.observables["sigma_c"])
            a, b = summarize(n_f), summarize(sigma_c)
            used = f"{a.count}/{len(statuses)}"
            rows.append({"L": L, "p": p, "runs": len(statuses), "completed": a.count, "n_f": a.mean,
                         "n_f_sem": a.sem, "sigma_c": b.mean, "sigma_c_sem": b.sem})
            print(f"{L:3d} {p:5.2f} {used:>5s} {a.mean:8.4f} {a.sem:7.4f} {b.mean:9.6f} {b.sem:8.6f}")

    with open(out / "fig1_shape.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {out / 'fig1_shape.csv'}")


if __name__ == "__main__":
    main()
