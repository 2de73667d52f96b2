"""A campaign to a figure: a tiny TOML grid, run in this process, collected
into one Parquet table and drawn as n_f against p.

Writes, into the output folder: demo.toml, demo-runs/ (runs/<id>.h5 and
runs.parquet), n_f_vs_p.png and demo-runs/report/ (index.html, fits.json
and every figure the data supports).

    python docs/examples/campaign_figure.py --sizes 8 12 --configurations 3 -o campaign
"""

import argparse
from pathlib import Path

import pyarrow.parquet as pq

from netfrac.analysis.ensemble import ensemble_stats
from netfrac.analysis.figures import plot_against_p
from netfrac.analysis.report import write_report
from netfrac.campaign import campaign_status, collect, load_spec, run_campaign

SPEC = """\
[campaign]
name = "demo"
seed = 2024
output = "demo-runs"            # relative to this file

[grid]
lattice = ["triangular"]
size = {sizes}
configurations = {configurations}  # per size, or one number for all
occupation = {occupations}
threshold = [0.03]
f_rms = [1e-5]
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description="A tiny campaign, its table and a figure.")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 12, 16])
    parser.add_argument("--configurations", type=int, default=4, help="runs per (L, p)")
    parser.add_argument("--occupations", type=float, nargs="+", default=[0.6, 0.65, 0.7, 0.8, 0.9])
    parser.add_argument("-o", "--output", default="campaign", help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)

    toml = out / "demo.toml"
    toml.write_text(SPEC.format(sizes=list(args.sizes), configurations=args.configurations,
                                occupations=list(args.occupations)))
    spec = load_spec(toml)   # validated: unknown keys, bad values and repeats are errors

    # workers=0: every run in this process, one after the other (the CLI's
    # `netfrac campaign run demo.toml` uses all cores). Rerunning skips finished runs.
    outcome = run_campaign(spec, workers=0, progress=False)
    print(f"{outcome['done']} done, {outcome['failed']} failed, {outcome['remaining']} remaining "
          f"of {outcome['total']}")
    print("status:", {k: campaign_status(spec)[k] for k in ("total", "done", "failed", "remaining")})

    table_path = collect(spec.output)   # one row per run: parameters, seed, status, observables
    table = pq.read_table(table_path)
    print(f"wrote {table_path}: {table.num_rows} rows, {table.num_columns} columns")

    # Ensemble statistics over the completed runs of each parameter set, then one figure.
    stats = ensemble_stats(table_path)
    for g in range(len(stats)):
        p = stats.params(g)
        print(f"  L = {p['L']:g}, p = {p['p']:.2f}: n_f = {stats.mean['n_f'][g]:.4f} "
              f"+- {stats.sem['n_f'][g]:.4f} ({stats.accounting(g)})")
    figure = plot_against_p(stats, "n_f", path=out / "n_f_vs_p.png")
    print(f"wrote {out / 'n_f_vs_p.png'} ({len(figure.axes[0].lines)} lines)")

    # Or every figure at once: what `netfrac report demo-runs` writes.
    report = write_report(spec.output, formats=("png",), n_bootstrap=20, run_pictures=False)
    print(f"{len(report.figures)} figures in {report.directory}; wrote {report.index}")
    for title, reason in report.skipped.items():
        print(f"  not drawn: {title}: {reason}")


if __name__ == "__main__":
    main()
