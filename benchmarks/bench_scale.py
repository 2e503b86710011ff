"""Wall time and peak memory of ``cadlink check`` on a scene of many solids.

The scene (seeded) is N random USD ``Cube``, ``Sphere`` and ``Cylinder``
gprims, each with its own ``xformOp:translate`` and ``xformOp:orient``, in
one ``.usda`` file; they are scattered in a cube whose side grows with the
cube root of N, so the density (and the share of touching pairs) is the same
at every size. Each run is ``cadlink check scene.usda --no-progress --json
out.json`` in a child process: the wall time is the child's, its CPU time
(user + system) and peak memory, its maximum resident set size, from
``getrusage(RUSAGE_CHILDREN)`` read around each child (the peak is the
child's alone when sizes run in increasing order). On a shared machine the
CPU time is the steadier figure.

Run: python benchmarks/bench_scale.py [--solids 1000 10000 50000] [--seed 0] [--repeat 1]
                                      [--volume 2000]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

KINDS = ("Cube", "Sphere", "Cylinder")
VOLUME_PER_SOLID = 2000.0   # world volume per solid (mean size 1): ~1 pair in 400 solids meets


def scene_text(n: int, seed: int, volume: float = VOLUME_PER_SOLID) -> str:
    """The ``.usda`` text of ``n`` random gprims (seeded), ``volume`` of
    world per solid."""
    rng = np.random.default_rng(seed)
    side = (volume * n) ** (1 / 3)
    kinds = rng.integers(0, len(KINDS), n)
    at = rng.uniform(0, side, (n, 3))
    q = Rotation.random(n, random_state=rng).as_quat()      # x, y, z, w
    size = rng.uniform(0.4, 1.6, (n, 2))
    lines = ['#usda 1.0', '(', '    defaultPrim = "World"', '    metersPerUnit = 1',
             '    upAxis = "Z"', ')', '', 'def Xform "World"', '{']
    for k in range(n):
        kind = KINDS[kinds[k]]
        x, y, z = at[k]
        qx, qy, qz, qw = q[k]
        if kind == "Cube":
            attrs = [f"double size = {size[k, 0]:.6f}"]
        elif kind == "Sphere":
            attrs = [f"double radius = {size[k, 0] / 2:.6f}"]
        else:
            attrs = [f"double radius = {size[k, 0] / 2:.6f}",
                     f"double height = {size[k, 1]:.6f}", 'uniform token axis = "Z"']
        lines += [f'    def {kind} "S{k:06d}"', '    {', *(f"        {a}" for a in attrs),
                  f"        double3 xformOp:translate = ({x:.6f}, {y:.6f}, {z:.6f})",
                  f"        quatd xformOp:orient = ({qw:.9f}, {qx:.9f}, {qy:.9f}, {qz:.9f})",
                  '        uniform token[] xformOpOrder = ["xformOp:translate", '
                  '"xformOp:orient"]', '    }']
    lines.append('}')
    return "\n".join(lines) + "\n"


def run_check(scene: Path, out: Path) -> tuple[float, float, float, dict]:
    """Wall and CPU seconds and peak RSS (MiB) of one ``cadlink check``
    child, and its JSON report."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    rc = subprocess.run([sys.executable, "-c", "from cadlink.cli import main; main()",
                         "check", str(scene), "--no-progress", "--json", str(out)],
                        stdout=subprocess.DEVNULL).returncode
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if rc not in (0, 1):
        raise SystemExit(f"cadlink check exited {rc} on {scene}")
    cpu = after.ru_utime + after.ru_stime - usage.ru_utime - usage.ru_stime
    return wall, cpu, after.ru_maxrss / 1024, json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--solids", type=int, nargs="+", default=[1000, 10000, 50000],
                    help="scene sizes (default 1000 10000 50000), increasing")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--repeat", type=int, default=1, help="best of REPEAT runs (default 1)")
    ap.add_argument("--volume", type=float, default=VOLUME_PER_SOLID,
                    help=f"world volume per solid (default {VOLUME_PER_SOLID:g})")
    args = ap.parse_args()
    print(f"{'solids':>8} {'file [MB]':>10} {'wall [s]':>9} {'CPU [s]':>8} "
          f"{'peak RSS [MiB]':>15} {'listed':>7} {'colliding':>10}")
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        for n in sorted(args.solids):
            scene, out = Path(tmp, f"scene_{n}.usda"), Path(tmp, f"out_{n}.json")
            scene.write_text(scene_text(n, args.seed, args.volume))
            runs = [run_check(scene, out) for _ in range(args.repeat)]
            wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
            frame = runs[0][3]["frames"][0]
            colliding = sum(p["colliding"] for p in frame["pairs"])
            print(f"{n:>8} {scene.stat().st_size / 1e6:>10.1f} {wall:>9.2f} {cpu:>8.2f} "
                  f"{runs[-1][2]:>15.0f} {len(frame['pairs']):>7} {colliding:>10}", flush=True)


if __name__ == "__main__":
    main()
