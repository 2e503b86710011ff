"""Certified lower bounds without witnesses, as the continuous checker asks
them: records the first K ``distances(..., witness=False)`` calls that
``cadlink plan --continuous --margin 0.005 --dt 2`` makes on the bundled
cell, replays them twice and prints the CPU seconds; ``--save FILE`` keeps
the lower bounds (``.npy``) to compare branches bit for bit.

    python benchmarks/bench_bounds.py [K] [--save FILE]
"""

from __future__ import annotations

import argparse
import importlib
import time

import numpy as np

from cadlink.cli import main
from cadlink.detector.queries import distances

T = importlib.import_module("cadlink.detector.trajectories")


class _Enough(Exception):
    pass


def record(k: int) -> list:
    """The first ``k`` witness-free distance calls of the continuous plan."""
    calls, orig = [], T.distances

    def rec(sa, sb, pa, pb, req):
        if not req.witness:
            calls.append((sa, sb, list(pa), list(pb), req))
            if len(calls) >= k:
                raise _Enough
        return orig(sa, sb, pa, pb, req)

    T.distances = rec
    try:
        main(["plan", "--continuous", "--margin", "0.005", "--dt", "2"])
    except _Enough:
        pass
    finally:
        T.distances = orig
    return calls


def main_() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("k", nargs="?", type=int, default=80)
    ap.add_argument("--save")
    args = ap.parse_args()
    calls = record(args.k)
    print(f"{len(calls)} calls, {sum(len(c[2]) for c in calls)} poses")
    for _ in range(2):
        t = time.process_time()
        low = np.concatenate([[r.lower for r in distances(*c)] for c in calls])
        print(f"replay {time.process_time() - t:.2f} s CPU")
    if args.save:
        np.save(args.save, low)


if __name__ == "__main__":
    main_()
