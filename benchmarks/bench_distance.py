"""Median time of an exact solid distance, side by side with GJK/BVH libraries.

Per primitive pair (the whole scene tilted, so that nothing is axis-aligned):
cadlink's :func:`cadlink.detector.distance`; python-fcl's
``fcl.distance`` on its primitives (fcl.Sphere, fcl.Cylinder — along z and
centred, like cadlink's axis-Z cylinder —, fcl.Box, fcl.Capsule) and on
meshes (cadlink's own ``solid.tessellate(1e-3)`` in the solid frame as an
``fcl.BVHModel``, posed by the solid's pose; built outside the timing); and
the same with coal (the successor of hpp-fcl) when it is installed. Each
distance is compared with the pair's closed form.

Batched (``--batch N``, default 1,000): every pair at N random rigid
motions of the whole pair (so the closed form holds at each), answered by
one :func:`cadlink.detector.distances` call over the N pose pairs, against
fcl and coal called once per pose pair (their transforms built outside the
timing; meshes on fewer poses, ``--mesh-poses``); in microseconds per pose
pair, the worst error against the closed form and whether every interval is
certified; and a margin decision (``DistanceRequest(threshold=m,
witness=False)``: ``lower > m`` or ``upper <= m``) at ``m = --margin``.

Run: python benchmarks/bench_distance.py [--repeat N] [--batch N]
(cadlink is timed N times, fcl and coal 50 N times; python-fcl and coal
are optional: pip install python-fcl coal)
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from cadlink.detector import DistanceRequest, distance, distances
from cadlink.entities import (
    Transform,
    box_solid,
    capsule_solid,
    cylinder_solid,
    plate_with_holes,
    sphere_solid,
    torus_solid,
)

try:
    import fcl
except ImportError:                                  # pragma: no cover
    fcl = None
try:
    import coal
except ImportError:                                  # pragma: no cover
    coal = None

#: The whole scene is tilted: no face or axis is axis-aligned.
TILT = Transform.from_rotvec([0.35, -0.25, 0.1])
#: Each round solid is also spun about its own centre or axis, so that the
#: closest points fall between the vertices of its tessellation.
SPIN = Transform.from_rotvec([0.3, 0.7, -0.2])
AXIAL = Transform.from_euler("z", 0.123)
MESH_TOL = 1e-3


def median_ms(fn, repeat: int) -> tuple[float, object]:
    out = fn()                                       # warm caches
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts), out


# --------------------------------------------------------------------- pairs
def _at(translation, rotation: Transform | None = None) -> Transform:
    r = Transform() if rotation is None else rotation
    return TILT @ Transform.from_translation(translation) @ r


def pairs():
    """``(label, solid a, solid b, shape a, shape b, closed form)``; shapes are
    ``(kind, params)`` in the solid frame, or None when fcl has no such
    primitive (then only the mesh is compared)."""
    out = []
    u = np.array([1.0, 0.4, -0.3]) / np.linalg.norm([1.0, 0.4, -0.3])
    for gap in (0.05, 1e-8):
        # |c1 - c2| - R1 - R2
        out.append((f"sphere-sphere (gap {gap:g})",
                    sphere_solid("/A", 0.5, pose=_at([0, 0, 0], SPIN)),
                    sphere_solid("/B", 0.3, pose=_at((0.8 + gap) * u, SPIN)),
                    ("sphere", (0.5,)), ("sphere", (0.3,)), gap))
    # axes along x and y, 0.5 + gap apart along z: axis distance - radii
    gap = 0.05
    out.append(("cylinder-cylinder skew",
                cylinder_solid("/A", 0.3, 2.0, pose=_at([0, 0, 0], Transform.from_euler(
                    "y", np.pi / 2) @ AXIAL)),
                cylinder_solid("/B", 0.2, 2.0, pose=_at(
                    [0.1, 0.1, 0.5 + gap], Transform.from_euler("x", -np.pi / 2) @ AXIAL)),
                ("cylinder", (0.3, 2.0)), ("cylinder", (0.2, 2.0)), gap))
    # centre-to-face distance - radius (the foot point inside the face)
    out.append(("box-sphere (face)", box_solid("/Box", (1.0, 0.8, 0.6), pose=_at([0, 0, 0])),
                sphere_solid("/S", 0.2, pose=_at([0.1, -0.15, 0.3 + 0.2 + gap], SPIN)),
                ("box", (1.0, 0.8, 0.6)), ("sphere", (0.2,)), gap))
    # a capsule tilted by 0.3 about x over the box's top face: its lowest
    # point is r below the lower cap's centre, 0.3 cos 0.3 below its own
    zc = 0.3 + 0.2 + 0.3 * np.cos(0.3) + gap
    out.append(("capsule-box", capsule_solid("/Cap", 0.2, 0.6, pose=_at(
                    [0.1, 0.0, zc], Transform.from_euler("x", 0.3) @ AXIAL)),
                box_solid("/Box", (1.0, 0.8, 0.6), pose=_at([0, 0, 0])),
                ("capsule", (0.2, 0.6)), ("box", (1.0, 0.8, 0.6)), gap))
    # sqrt((|x| - R)² + z²) - r - rs, sphere at (1.3, 0, 0.6) in the torus frame
    phi = 0.7
    out.append(("sphere-torus", sphere_solid("/S", 0.2, pose=_at(
                    [1.3 * np.cos(phi), 1.3 * np.sin(phi), 0.6], SPIN)),
                torus_solid("/T", 1.0, 0.25, pose=_at([0, 0, 0])),
                ("sphere", (0.2,)), None, np.hypot(0.3, 0.6) - 0.45))
    # ball on a hole's axis in the plate's mid-plane: r_hole - r_ball
    out.append(("ball in plate hole", sphere_solid("/Ball", 0.1, pose=_at([0.3, -0.1, 0.0], SPIN)),
                plate_with_holes("/Plate", (2.0, 1.0), 0.2, ((0.3, -0.1, 0.25),),
                                 pose=_at([0, 0, 0])),
                ("sphere", (0.1,)), None, 0.15))
    return out


# ------------------------------------------------------------ fcl and coal
def _fcl_shape(shape):
    kind, p = shape
    return {"sphere": fcl.Sphere, "cylinder": fcl.Cylinder, "box": fcl.Box,
            "capsule": fcl.Capsule}[kind](*p)


def _coal_shape(shape):
    kind, p = shape
    return {"sphere": coal.Sphere, "cylinder": coal.Cylinder, "box": coal.Box,
            "capsule": coal.Capsule}[kind](*p)


def _mesh(solid):
    m = solid.tessellate(MESH_TOL, pose=Transform())
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def _fcl_mesh(vf):
    v, f = vf
    m = fcl.BVHModel()
    m.beginModel(len(v), len(f))
    m.addSubModel(v, f)
    m.endModel()
    return m


def _coal_mesh(vf):
    v, f = vf
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(f), len(v))
    m.addVertices(v)
    m.addTriangles(f)
    m.endModel()
    return m


def fcl_timer(ga, gb, a, b):
    oa = fcl.CollisionObject(ga, fcl.Transform(a.pose.matrix3, a.pose.translation))
    ob = fcl.CollisionObject(gb, fcl.Transform(b.pose.matrix3, b.pose.translation))

    def run():
        return fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())

    return run


def coal_timer(ga, gb, a, b):
    ta = coal.Transform3s(np.array(a.pose.matrix3), np.array(a.pose.translation))
    tb = coal.Transform3s(np.array(b.pose.matrix3), np.array(b.pose.translation))
    req = coal.DistanceRequest()

    def run():
        return coal.distance(ga, ta, gb, tb, req, coal.DistanceResult())

    return run


# ------------------------------------------------------------------ batched
def motions(n: int, seed: int = 0) -> np.ndarray:
    """``n`` random rigid motions of the whole scene (4 x 4)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    M = np.tile(np.eye(4), (n, 1, 1))
    M[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    M[:, :3, 3] = rng.uniform(-2.0, 2.0, (n, 3))
    return M


def best_us(fn, n: int, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e6 * min(ts) / n


def _fcl_objects(ga, gb, Pa, Pb):
    return [(fcl.CollisionObject(ga, fcl.Transform(A[:3, :3], A[:3, 3])),
             fcl.CollisionObject(gb, fcl.Transform(B[:3, :3], B[:3, 3])))
            for A, B in zip(Pa, Pb, strict=True)]


def _fcl_batch(objs):
    def run():
        return [fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
                for oa, ob in objs]
    return run


def _coal_batch(ga, gb, Pa, Pb):
    ts = [(coal.Transform3s(np.array(A[:3, :3]), np.array(A[:3, 3])),
           coal.Transform3s(np.array(B[:3, :3]), np.array(B[:3, 3])))
          for A, B in zip(Pa, Pb, strict=True)]
    req = coal.DistanceRequest()

    def run():
        return [coal.distance(ga, ta, gb, tb, req, coal.DistanceResult()) for ta, tb in ts]
    return run


def batched(n: int, mesh_poses: int, margin: float, repeat: int) -> None:
    """The batch table (see the module docs)."""
    M = motions(n)
    print(f"\n# batched: {n} random rigid motions of each pair, microseconds per pose pair "
          f"(best of {repeat}); fcl/coal meshes on the first {mesh_poses}; "
          f"margin decision at m = {margin:g}")
    print(f"{'pair':26s} {'method':26s} {'us/pair':>9s} {'max error':>10s}  notes")
    for label, a, b, sa, sb, exact in pairs():
        Pa, Pb = M @ a.pose.as_matrix(), M @ b.pose.as_matrix()
        rows = []
        res = distances(a, b, Pa, Pb)
        us = best_us(lambda a=a, b=b, Pa=Pa, Pb=Pb: distances(a, b, Pa, Pb), n, repeat)
        d = np.array([r.distance for r in res])
        gap = max(r.distance - r.lower for r in res)
        rows.append(("cadlink distances (exact)", us, np.max(np.abs(d - exact)),
                     f"certified {all(r.certified for r in res)}, max distance - lower "
                     f"{gap:.1e}"))
        req = DistanceRequest(threshold=margin, witness=False)
        dec = distances(a, b, Pa, Pb, req)
        us = best_us(lambda a=a, b=b, Pa=Pa, Pb=Pb, req=req: distances(a, b, Pa, Pb, req), n,
                     repeat)
        right = all((r.lower >= margin) == (exact >= margin) and r.decided for r in dec)
        rows.append(("cadlink margin decision", us, float("nan"),
                     f"decided and right {right}"))
        k = mesh_poses
        meshes = (_mesh(a), _mesh(b))
        if fcl is not None:
            if sa is not None and sb is not None:
                objs = _fcl_objects(_fcl_shape(sa), _fcl_shape(sb), Pa, Pb)
                out = _fcl_batch(objs)()
                rows.append(("fcl primitives", best_us(_fcl_batch(objs), n, repeat),
                             np.max(np.abs(np.array(out) - exact)), ""))
            objs = _fcl_objects(_fcl_mesh(meshes[0]), _fcl_mesh(meshes[1]), Pa[:k], Pb[:k])
            out = _fcl_batch(objs)()
            rows.append(("fcl meshes 1e-3", best_us(_fcl_batch(objs), k, repeat),
                         np.max(np.abs(np.array(out) - exact)), f"{k} poses"))
        if coal is not None:
            if sa is not None and sb is not None:
                run = _coal_batch(_coal_shape(sa), _coal_shape(sb), Pa, Pb)
                out = [r for r in run()]
                rows.append(("coal primitives", best_us(run, n, repeat),
                             np.max(np.abs(np.array(out) - exact)), ""))
            run = _coal_batch(_coal_mesh(meshes[0]), _coal_mesh(meshes[1]), Pa[:k], Pb[:k])
            out = run()
            rows.append(("coal meshes 1e-3", best_us(run, k, repeat),
                         np.max(np.abs(np.array(out) - exact)), f"{k} poses"))
        for j, (method, us, err, note) in enumerate(rows):
            head = label if j == 0 else ""
            print(f"{head:26s} {method:26s} {us:9.2f} {err:10.1e}  {note}")


# ---------------------------------------------------------------------- main
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="cadlink runs per pair (fcl: 50x)")
    ap.add_argument("--batch", type=int, default=1000, help="pose pairs of the batched table "
                    "(0: leave it out)")
    ap.add_argument("--mesh-poses", type=int, default=100, help="poses of the mesh rows there")
    ap.add_argument("--margin", type=float, default=0.005, help="margin of the decision row")
    ap.add_argument("--single", action=argparse.BooleanOptionalAction, default=True,
                    help="the one-pair table")
    args = ap.parse_args(argv)
    n, nf = args.repeat, 50 * args.repeat

    import scipy

    libs = [f"numpy {np.__version__}", f"scipy {scipy.__version__}"]
    if fcl is not None:
        libs.append(f"python-fcl {getattr(fcl, '__version__', '?')}")
    if coal is not None:
        libs.append(f"coal {getattr(coal, '__version__', '?')}")
    print(f"# median ms: cadlink of {n} runs, fcl/coal of {nf}; meshes: cadlink tessellation "
          f"at {MESH_TOL:g} (built outside the timing); {', '.join(libs)}")
    if coal is None:
        print("# coal not installed: its rows are left out")
    if args.single:
        single(n, nf)
    if args.batch:
        batched(args.batch, args.mesh_poses, args.margin, max(3, args.repeat))


def single(n: int, nf: int) -> None:
    """The one-pair table: one distance query per call."""
    print(f"{'pair':26s} {'method':22s} {'ms':>9s} {'distance':>17s} {'error':>9s}  notes")
    for label, a, b, sa, sb, exact in pairs():
        rows = []
        ms, res = median_ms(lambda a=a, b=b: distance(a, b), n)
        rows.append(("cadlink exact", ms, res.distance,
                     f"distance - lower {res.distance - res.lower:.1e}, certified {res.certified}"))
        meshes = (_mesh(a), _mesh(b))
        if fcl is not None:
            if sa is not None and sb is not None:
                ms, d = median_ms(fcl_timer(_fcl_shape(sa), _fcl_shape(sb), a, b), nf)
                rows.append(("fcl primitives", ms, d, ""))
            ms, d = median_ms(fcl_timer(_fcl_mesh(meshes[0]), _fcl_mesh(meshes[1]), a, b), nf)
            rows.append(("fcl meshes 1e-3", ms, d,
                         f"{len(meshes[0][1]) + len(meshes[1][1])} triangles"))
        if coal is not None:
            if sa is not None and sb is not None:
                ms, d = median_ms(coal_timer(_coal_shape(sa), _coal_shape(sb), a, b), nf)
                rows.append(("coal primitives", ms, d, ""))
            ms, d = median_ms(coal_timer(_coal_mesh(meshes[0]), _coal_mesh(meshes[1]), a, b), nf)
            rows.append(("coal meshes 1e-3", ms, d, ""))
        for k, (method, ms, d, note) in enumerate(rows):
            head = label if k == 0 else ""
            print(f"{head:26s} {method:22s} {ms:9.3f} {d:17.12f} {abs(d - exact):9.1e}  {note}")
        print(f"{'':26s} {'closed form':22s} {'':9s} {exact:17.12f}")


if __name__ == "__main__":
    main()
