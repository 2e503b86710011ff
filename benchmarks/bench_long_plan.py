"""Long programs (issue 15): time and peak memory of ``cadlink plan`` on the
bundled robot cell along a generated program of 10^4 .. 10^6 steps, with
the JSON report (written frame by frame) and, optionally, the annotated
layer.

The program goes back and forth between the first two waypoints of the
bundled ``robot_cell.csv`` (0 s and 2 s: the approach, free, the tool
within the broad phase of the lower shoe at some steps), one waypoint every
2 s, sampled at ``--dt 0.01``: N steps span N / 100 s. (The bundled program
itself collides for 0.16 s around 8 s; resampled finely, its colliding
steps, each tracing intersection curves, dominate: see "plan" above.)
``--hold`` keeps the robot at its first waypoint: no link moves, every
pair is decided once, and what is timed is the loop and the report. Each
size runs in a fresh process, so its peak RSS is its own.

Run: python benchmarks/bench_long_plan.py [--steps 10000 100000 1000000] [--out]
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cadlink.bundled import sample_path
from cadlink.cli import main as cadlink

DT = 0.01


def program(path: Path, steps: int, hold: bool) -> None:
    """A CSV of the bundled cell's joints: its first two waypoints in turn
    (``hold``: the first one only), 2 s apart, ``steps`` steps at :data:`DT`."""
    header, first, second = sample_path("robot_cell.csv").read_text().splitlines()[:3]
    rows = [first.split(",")[1:], (first if hold else second).split(",")[1:]]
    waypoints = round((steps - 1) * DT / 2.0)
    path.write_text("\n".join([header, *(",".join([f"{2.0 * k:g}", *rows[k % 2]])
                                          for k in range(waypoints + 1))]) + "\n")


def one(steps: int, layer: bool, hold: bool) -> None:
    """Run ``cadlink plan`` on a program of ``steps`` steps here and print
    its steps, seconds and peak RSS."""
    with tempfile.TemporaryDirectory() as tmp:
        report, csv = Path(tmp) / "plan.json", Path(tmp) / "program.csv"
        program(csv, steps, hold)
        args = ["plan", "--trajectory", str(csv), "--dt", str(DT), "--json", str(report), "-q",
                "--no-progress"]
        if layer:
            args += ["--out", str(Path(tmp) / "plan.usda")]
        t0 = time.perf_counter()
        status = cadlink(args)
        seconds = time.perf_counter() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024      # kB -> MB
        with report.open("rb") as fh:
            fh.seek(max(0, report.stat().st_size - 65536))
            steps = int(re.findall(rb'"steps": (\d+),\n    "first_collision_time"',
                                   fh.read())[-1])
        sizes = {p.suffix: p.stat().st_size / 2**20 for p in Path(tmp).iterdir()
                 if p.suffix != ".csv"}
    print(f"steps {steps:>9,d}  exit {status}  {seconds:8.1f} s  "
          f"{1e6 * seconds / steps:7.1f} us/step  peak RSS {rss:7.0f} MB  "
          + "  ".join(f"{k[1:]} {v:.1f} MB" for k, v in sorted(sizes.items())), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", nargs="+", type=int, default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--out", action="store_true", help="write the annotated layer too")
    ap.add_argument("--hold", action="store_true",
                    help="the robot holds its first waypoint (no link moves: every pair is "
                         "static, decided once): the loop and the report without the detector")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        one(args.steps[0], args.out, args.hold)
        return
    print(f"# cadlink plan, bundled robot cell, {'holding' if args.hold else 'moving'}, JSON "
          f"report{' + layer' if args.out else ''}")
    for n in args.steps:
        subprocess.run([sys.executable, __file__, "--one", "--steps", str(n),
                        *(["--out"] if args.out else []), *(["--hold"] if args.hold else [])],
                       check=True)


if __name__ == "__main__":
    main()
