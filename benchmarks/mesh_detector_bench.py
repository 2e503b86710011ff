"""Mesh x mesh verdicts (detector.meshes) against python-fcl's BVH collide.

Two ~10,000-triangle closed meshes (a torus: non-convex, so no GJK shortcut;
and a capsule: convex) at separations 1e-2, 1e-4 and -1e-4 of their size
along x. Prints the median times of cadlink's verdict (first_only and full)
and of fcl.collide on the same meshes (OBBRSS), and whether they agree.

    python benchmarks/mesh_detector_bench.py
"""

from __future__ import annotations

import time

import numpy as np
import trimesh

from cadlink.detector import CollisionRequest, context_for
from cadlink.detector.meshes import mesh_distance
from cadlink.detector.solids import decide
from cadlink.entities import Transform, mesh_solid

try:
    import fcl
except ImportError:            # pragma: no cover
    fcl = None


def _median(f, repeat: int = 50) -> float:
    f()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _placed(mesh, size: float, sep: float, rot: np.ndarray):
    """b's pose so that the two meshes are ``sep * size`` apart along x
    (negative: overlapping by that much along x)."""
    a = mesh_solid("a", mesh.vertices, mesh.faces)
    m = a.meshes[0]
    x = size * 1.05
    for _ in range(30):         # contact offset by bisection on the exact distance
        pass
    lo, hi = 0.0, 2.0 * size
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d = mesh_distance(m, Transform(), m, Transform(rot, [mid, 0, 0])).upper
        lo, hi = (mid, hi) if d <= 0 else (lo, mid)
    x = hi
    if sep > 0:
        # find the offset whose distance is sep * size
        lo, hi = x, x + 4 * sep * size + size
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            d = mesh_distance(m, Transform(), m, Transform(rot, [mid, 0, 0])).upper
            lo, hi = (mid, hi) if d < sep * size else (lo, mid)
        x = 0.5 * (lo + hi)
    else:
        x = x + sep * size
    return Transform(rot, [x, 0, 0])


def main() -> None:
    shapes = {
        "torus": trimesh.creation.torus(1.0, 0.35, major_sections=100, minor_sections=50),
        "capsule": trimesh.creation.capsule(height=1.5, radius=0.5, count=[70, 72]),
    }
    rot = Transform.from_euler("xyz", [0.3, 0.5, 0.7]).matrix3
    print(f"{'mesh':8} {'tris':>6} {'sep':>7} {'first_only':>11} {'full':>9} {'fcl':>9} "
          f"{'ratio':>6}  verdicts")
    for name, tm in shapes.items():
        size = float(np.max(tm.extents))
        a = mesh_solid("a", tm.vertices, tm.faces)
        if fcl is not None:
            bvh = fcl.BVHModel()
            bvh.beginModel(len(tm.vertices), len(tm.faces))
            bvh.addSubModel(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int32))
            bvh.endModel()
        for sep in (1e-2, 1e-4, -1e-4):
            P = _placed(tm, size, sep, rot)
            b = mesh_solid("b", tm.vertices, tm.faces, pose=P)
            ctx = context_for([a, b], CollisionRequest())
            fo = _median(lambda: decide(a, b, ctx, first_only=True))          # noqa: B023
            full = _median(lambda: decide(a, b, ctx), 20)                      # noqa: B023
            verdict = decide(a, b, ctx, first_only=True).colliding
            line = f"{name:8} {len(tm.faces):6d} {sep:7.0e} {fo * 1e3:8.3f} ms {full * 1e3:6.3f} ms"
            if fcl is not None:
                oa = fcl.CollisionObject(bvh, fcl.Transform())
                ob = fcl.CollisionObject(bvh, fcl.Transform(P.matrix3, P.translation))
                req = fcl.CollisionRequest()

                def run():
                    return fcl.collide(oa, ob, req, fcl.CollisionResult())

                tf = _median(run)
                fv = run() > 0
                line += f" {tf * 1e3:6.3f} ms {fo / tf:6.1f}  cadlink {verdict} fcl {fv}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
