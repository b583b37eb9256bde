"""Seconds until ``aicsm-jax SUBCOMMAND --help`` has answered, per subcommand.

    python scripts/startup_time.py                 # 5 fresh processes each
    python scripts/startup_time.py --repeat 9 --json startup.json

Each measurement is a fresh interpreter (``python -m aicsm_jax.cli ... --help``),
so it includes Python's start, the package's imports and the parser; the table
gives the median and the slowest run, in wall seconds and CPU seconds of the
child. The target is 1.5 s for every subcommand (BENCHMARKS.md, "Start-up").
A benchmark, not a test: nothing here asserts a time.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

COMMANDS = [
    [],
    ["run"],
    ["plot"],
    ["export"],
    ["rollout"],
    ["render"],
    ["export-scene"],
    ["experiment"],
    ["experiment", "all"],
    ["experiment", "active-vs-random"],
]


def time_help(argv: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one fresh ``--help``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "aicsm_jax.cli", *argv, "--help"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=5, help="processes per subcommand")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    args = p.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit(f"error: --repeat must be >= 1, got {args.repeat}")
    rows = []
    print(f"{'command':<46} {'median s':>9} {'max s':>7} {'CPU s':>7}")
    for cmd in COMMANDS:
        runs = [time_help(cmd) for _ in range(args.repeat)]
        walls = [w for w, _ in runs]
        row = {
            "command": " ".join(["aicsm-jax", *cmd, "--help"]),
            "median_s": round(statistics.median(walls), 3),
            "max_s": round(max(walls), 3),
            "cpu_s": round(statistics.median(c for _, c in runs), 3),
        }
        rows.append(row)
        print(
            f"{row['command']:<46} {row['median_s']:>9.2f} {row['max_s']:>7.2f} "
            f"{row['cpu_s']:>7.2f}"
        )
    load = os.getloadavg()[0]
    where = (
        f"{os.cpu_count()} cores, load average {load:.2f}, {platform.python_version()}"
    )
    print(f"{args.repeat} fresh processes each; {where}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "repeat": args.repeat, "machine": where}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
