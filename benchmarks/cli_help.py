"""Wall time of ``netfrac --help`` and ``netfrac run --help`` (a fresh process each).

    python benchmarks/cli_help.py [N]        (default: N = 10 tries per command)

Each command runs N times as a subprocess (``python -m netfrac.cli.main``, so
the console script's own start-up is left out); the table gives the best and
the median of the N wall times.  ``netfrac --help`` imports no heavy module;
``netfrac run --help`` imports the options' dataclasses (and so Numba), since
its options are generated from them.  A first run of ``python -c "import
netfrac.cli.main"`` is the Python start-up floor, shown for comparison.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

COMMANDS = {
    "python -c 'import netfrac.cli.main'": [sys.executable, "-c", "import netfrac.cli.main"],
    "netfrac --help": [sys.executable, "-m", "netfrac.cli.main", "--help"],
    "netfrac run --help": [sys.executable, "-m", "netfrac.cli.main", "run", "--help"],
}


def wall_times(cmd, n):
    times = []
    for _ in range(n):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t)
    return times


def main(n):
    print(f"{'command':40s} {'best s':>8s} {'median s':>9s}  (N = {n})")
    for name, cmd in COMMANDS.items():
        times = wall_times(cmd, n)
        print(f"{name:40s} {min(times):8.3f} {statistics.median(times):9.3f}", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
