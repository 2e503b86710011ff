"""``cadlink plan --continuous`` on the bundled program against python-fcl
checking the same motion discretely at joint steps of at most 0.005 rad
(issue 18: certainty for no more than the price of fine sampling).

cadlink: :func:`detector.trajectories.certify_motion` over the program's
six waypoints (joint values linear in time between them), with the safety
margin ``--margin`` (default 0.005 stage units, as ``cadlink plan --margin
0.005 --continuous``): every segment certified, or its first contact (and
first time within the margin) to 1e-6 s. python-fcl: the same joint-space
segments sampled so that no joint moves more than ``--step`` rad between
samples, each sample checked by the setup of ``bench_plan.py`` (meshes at
1e-3, a dynamic AABB tree of the obstacles, first contact only). Both in the
same run.

Run: python benchmarks/bench_continuous.py [--margin 0.005] [--step 0.005]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from cadlink.bundled import sample_path
from cadlink.detector import CollisionRequest
from cadlink.detector.trajectories import certify_motion
from cadlink.program import load_program
from cadlink.scene import load_scene

sys.path.insert(0, str(Path(__file__).parent))
from bench_plan import with_fcl


def fine_steps(times: np.ndarray, Q: np.ndarray, step_rad: float) -> np.ndarray:
    """The waypoints' joint-space segments sampled so that no joint moves
    more than ``step_rad`` between samples (revolute values in degrees)."""
    out = [Q[:1]]
    for k in range(len(Q) - 1):
        n = max(1, int(np.ceil(np.max(np.abs(np.radians(Q[k + 1] - Q[k]))) / step_rad)))
        s = np.arange(1, n + 1)[:, None] / n
        out.append(Q[k] + s * (Q[k + 1] - Q[k]))
    return np.vstack(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--margin", type=float, default=0.005)
    ap.add_argument("--step", type=float, default=0.005, help="python-fcl's joint step (rad)")
    args = ap.parse_args()
    scene = load_scene(str(sample_path("robot_cell.usda")))
    prog = load_program(scene, sample_path("robot_cell.csv"))
    kin, times, Q = prog.kinematics, np.asarray(prog.times), prog.values
    solids = {s.path: s.solid for s in scene.solids}
    skip = {frozenset(p) for p in scene.skipped_pairs(kin.adjacent_pairs())}
    request = CollisionRequest(margin=args.margin or None)
    ctx = scene.context(request)
    print(f"# bundled program: {len(times)} waypoints over {times[-1] - times[0]:g} s, "
          f"{len(solids)} solids, margin {args.margin}")
    t0 = time.perf_counter()
    segs = certify_motion(solids, kin, times, Q, skip, ctx, margin=request.margin)
    cad = time.perf_counter() - t0
    for s in segs:
        unproven = [(a.rsplit("/", 1)[-1], b.rsplit("/", 1)[-1], round(f, 6), round(t, 6))
                    for a, b, f, t in s.uncertified]
        print(f"  {s.t0:g}..{s.t1:g}: {s.status:11s} first contact {s.first_collision} "
              f"first near {s.first_near} samples {s.samples} uncertified {unproven[:3]}")
    print(f"cadlink continuous (margin {args.margin}) {cad:9.2f} s")
    try:
        Qf = fine_steps(times, Q, args.step)
        per, steps = with_fcl(solids, kin, Qf, skip)
        print(f"python-fcl discrete ({len(Qf)} samples, <= {args.step} rad) {per * len(Qf):9.2f} s "
              f"({steps} colliding samples)")
        print(f"ratio cadlink / python-fcl {cad / (per * len(Qf)):9.2f}")
    except ImportError:
        print("python-fcl not installed (pip install python-fcl)")


if __name__ == "__main__":
    main()
