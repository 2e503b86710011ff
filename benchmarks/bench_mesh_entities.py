"""Time the batched triangle-entity kernels (detector.mesh_entities).

- throughput of :func:`triangles_entity` for n = 10, 100, 10,000 triangles
  near a cylinder's side, a sphere and a drilled plate's top face (every
  triangle within a few of its own sizes of the surface: the worst case, all
  of them survive the culls);
- a 10,000-triangle UV-sphere mesh against a guide-post cylinder at
  separations 1e-2, 1e-4 and -1e-4 of its size: the triangles whose boxes
  (in the cylinder's frame, padded by 0.01, about a 16-triangle leaf's
  size) meet the cylinder's box stand for what a hierarchy traversal hands
  over, and the verdict on them is timed;
- for scale, the cost of one tiny numpy operation on this machine (the
  kernels are a fixed number of array operations: on a loaded machine every
  figure grows with it).

Times are thread CPU times (min and median over the repeats).

Run: python benchmarks/bench_mesh_entities.py [--repeat R]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from cadlink.detector.core import Context, PosedEntity
from cadlink.detector.mesh_entities import triangles_entity
from cadlink.entities import Transform, cylinder_solid, plate_with_holes, sphere_solid


def timed(fn, repeat: int) -> tuple[float, float]:
    """(min, median) thread time of ``fn()`` in seconds."""
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        ts.append(time.thread_time() - t0)
    return float(np.min(ts)), float(np.median(ts))


def op_cost() -> float:
    """Seconds of one tiny numpy operation (an add of two (100, 3) arrays)."""
    a, b = np.ones((100, 3)), np.ones((100, 3))

    def run():
        for _ in range(1000):
            a + b
    return timed(run, 20)[0] / 1000


def posed(solid, name: str) -> PosedEntity:
    e = next(e for e in solid.positives if e.name.endswith(name))
    return PosedEntity(e, solid.pose, solid.holes(e))


def near_cylinder(rng, n: int, r: float, h: float) -> np.ndarray:
    a, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(-h / 2, h / 2, n)
    rr = r + rng.uniform(-0.02, 0.02, n)
    c = np.column_stack([rr * np.cos(a), rr * np.sin(a), z])
    return c[:, None] + rng.normal(0, 0.01, (n, 3, 3))


def near_sphere(rng, n: int, R: float) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    c = v / np.linalg.norm(v, axis=1, keepdims=True) * (R + rng.uniform(-0.02, 0.02, (n, 1)))
    return c[:, None] + rng.normal(0, 0.01, (n, 3, 3))


def near_plate(rng, n: int) -> np.ndarray:
    c = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-0.5, 0.5, n),
                         0.1 + rng.uniform(-0.01, 0.01, n)])
    return c[:, None] + rng.normal(0, 0.01, (n, 3, 3))


def uv_sphere(radius: float, nu: int, nv: int) -> np.ndarray:
    """A UV sphere as ``2 nu (nv - 1)`` triangles ``(m, 3, 3)`` (poles fanned)."""
    u = np.linspace(0, 2 * np.pi, nu + 1)
    v = np.linspace(-np.pi / 2, np.pi / 2, nv + 1)
    U, V = np.meshgrid(u, v, indexing="ij")
    P = radius * np.stack([np.cos(V) * np.cos(U), np.cos(V) * np.sin(U), np.sin(V)], -1)
    a, b, c, d = P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]
    t1 = np.stack([a, b, c], 2)[:, 1:]            # skip the degenerate pole rows
    t2 = np.stack([a, c, d], 2)[:, :-1]
    return np.concatenate([t1.reshape(-1, 3, 3), t2.reshape(-1, 3, 3)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    ctx = Context.for_scale(1.0)
    print(f"python {platform.python_version()}, numpy {np.__version__}; one tiny numpy op "
          f"{op_cost() * 1e6:.2f} us")
    cyl = posed(cylinder_solid("post", 0.5, 2.0), "side")
    ball = posed(sphere_solid("ball", 0.7), "surface")
    plate = plate_with_holes("plate", holes=((0.3, 0.0, 0.2), (-0.5, 0.1, 0.15),
                                             (0.7, -0.2, 0.1)))
    top = posed(plate, "zPlus")
    print("\nthroughput, every triangle near the surface")
    print(f"{'entity':26s} {'n':>6s} {'min ms':>8s} {'median ms':>10s} {'triangles/s':>12s} "
          f"{'hits':>5s}")
    cases = (("cylinder side", cyl, lambda n: near_cylinder(rng, n, 0.5, 2.0)),
             ("sphere", ball, lambda n: near_sphere(rng, n, 0.7)),
             ("drilled plate top (3 holes)", top, lambda n: near_plate(rng, n)))
    for name, pe, gen in cases:
        for n in (10, 100, 10_000):
            T = gen(n)
            reps = max(5, min(args.repeat, int(20 * args.repeat / n) + 5))
            mn, med = timed(lambda T=T, pe=pe: triangles_entity(T, pe, ctx), reps)
            hits = triangles_entity(T, pe, ctx)
            print(f"{name:26s} {n:6d} {mn * 1e3:8.3f} {med * 1e3:10.3f} {n / med:12,.0f} "
                  f"{int(hits.colliding.sum()):5d}")
    # a 10k-triangle mesh against the guide post
    mesh = uv_sphere(0.25, 100, 51)
    size = 0.5
    print(f"\n{len(mesh)}-triangle UV sphere (radius 0.25) against the post (radius 0.5): "
          "survivors of the box filter")
    print(f"{'separation':>10s} {'survivors':>9s} {'min ms':>8s} {'median ms':>10s} "
          f"{'verdict':>8s}")
    for sep in (1e-2, 1e-4, -1e-4):
        # the mesh's extreme point along -x at `sep * size` from the side
        at = Transform.from_translation([0.5 - mesh[..., 0].min() + sep * size, 0.0, 0.1])
        T = at.apply(mesh.reshape(-1, 3)).reshape(-1, 3, 3)
        pad = 0.01                  # about a leaf box's size (16 triangles)
        box = ((T.max(1) >= [-0.5 - pad, -0.5 - pad, -1 - pad])
               & (T.min(1) <= [0.5 + pad, 0.5 + pad, 1 + pad])).all(1)
        S = T[box]
        mn, med = timed(lambda S=S: triangles_entity(S, cyl, ctx), args.repeat)
        verdict = "hit" if triangles_entity(S, cyl, ctx).colliding.any() else "free"
        print(f"{sep:10.0e} {len(S):9d} {mn * 1e3:8.3f} {med * 1e3:10.3f} {verdict:>8s}")


if __name__ == "__main__":
    main()
