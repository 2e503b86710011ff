"""Mesh solids (issue 16): median verdict time for a 10,000-triangle link mesh,
side by side with python-fcl and coal in the same run, and the box hierarchy
of a 1,000,000-triangle mesh (build seconds, peak memory).

The link is a closed surface of revolution about its x axis (100 segments x
50 rings = 10,000 triangles, 0.5 long, radius 0.05): hemispherical ends,
whose poles are mesh vertices, and a cylindrical body with a waist in the
middle (so the mesh is not convex and no GJK shortcut applies; ``--convex``
adds rows for the same link without the waist, which cadlink decides by GJK
on its vertices). Its size (largest box edge) is 0.5; each case is run at
separations 1e-2, 1e-4 and -1e-4 of it, known in closed form because the
closest points are vertices:

- (a) ``post``: the link's pole pointing at a guide post's axis (an exact
  ``entities.cylinder_solid``, radius 0.1, 1.6 high): every other point of
  the link's end lies inside its hemisphere (radius 0.05 < 0.1), so the
  pole is the closest point. fcl and coal collide the link's BVH with their
  own ``Cylinder`` primitive (exact too).
- (b) ``mesh``: two such links pole to pole on one axis, turned differently
  about it. fcl and coal collide the two BVHs.
- (c) ``plate``: the link through a hole of a drilled plate
  (``entities.plate_with_holes``: a negative circular entity on each face,
  a cylindrical wall), coaxial, where the link's body is a cylinder whose
  ring vertices are its farthest points from the axis: the clearance is the
  hole's radius minus 0.05. fcl and coal collide the link with the plate
  tessellated (``Solid.tessellate``) at chordal 1e-4 ("as exact"), and at
  the usual 1e-3 and 1e-2; the hole's chords stand inside the true hole, so
  a coarse plate collides where the exact one is free.

The whole scene is tilted so that nothing is axis-aligned. cadlink's verdict
is ``detector.check_solids`` with ``CollisionRequest(curves=False,
first_only=True)`` (a verdict only, as in bench_detector.py), its solids made
once (hierarchies built outside the timing, like fcl's and coal's BVHs).

The hierarchy (``TriangleMesh(...).bvh`` of the same link at 1,000 x 500)
is built in a fresh subprocess: the mesh cleaning and the hierarchy timed
apart, the hierarchy's peak by tracemalloc (numpy's allocations included)
and the process's peak resident size (``ru_maxrss``) before and after.

Run: python benchmarks/bench_mesh.py [--repeat N] [--convex]
(fcl and coal are timed 20 N times; pip install ".[bench]" for them)
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc

import numpy as np

from cadlink.detector import CollisionRequest, check_solids
from cadlink.entities import Solid, Transform, cylinder_solid, mesh_solid, plate_with_holes
from cadlink.entities.mesh import Bvh, TriangleMesh

try:
    import fcl
except ImportError:                                  # pragma: no cover
    fcl = None
try:
    import coal
except ImportError:                                  # pragma: no cover
    coal = None

TILT = Transform.from_rotvec([0.35, -0.25, 0.1])
RADIUS, BODY = 0.05, 0.4                  # link radius and cylinder length: 0.5 long
SIZE = BODY + 2 * RADIUS
POST_R, POST_H = 0.1, 1.6
PLATE_T = 0.02
SEPARATIONS = (1e-2, 1e-4, -1e-4)
CHORDS = (1e-4, 1e-3, 1e-2)
REQUEST = CollisionRequest(curves=False, first_only=True)


def link_mesh(segments: int = 100, rings: int = 50, waist: float = 0.3,
              cap_rings: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward surface of revolution about x: ``2 segments (rings - 1)
    + 2 segments`` triangles. Hemispherical caps of ``cap_rings`` rings each
    (radius 0.05 about x = +-0.2, poles at x = +-0.25), the body between with
    ``rings - 2 cap_rings`` rings, of radius 0.05 except a waist of relative
    depth ``waist`` for |x| < 0.08 (none at the plate, x 0.13 .. 0.15)."""
    phi = np.arange(1, cap_rings + 1) * (np.pi / 2) / cap_rings       # from the pole
    body = np.linspace(BODY / 2, -BODY / 2, rings - 2 * cap_rings + 2)[1:-1]
    w = 0.08
    dip = np.where(np.abs(body) < w, waist * np.cos(np.pi * body / (2 * w)) ** 2, 0.0)
    x = np.concatenate([BODY / 2 + RADIUS * np.cos(phi), body,
                        -BODY / 2 - RADIUS * np.cos(phi[::-1])])
    rho = np.concatenate([RADIUS * np.sin(phi), RADIUS * (1 - dip), RADIUS * np.sin(phi[::-1])])
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([np.repeat(x, segments), np.outer(rho, np.cos(a)).ravel(),
                     np.outer(rho, np.sin(a)).ravel()], axis=1)
    n = len(ring)
    V = np.vstack([ring, [[BODY / 2 + RADIUS, 0, 0], [-BODY / 2 - RADIUS, 0, 0]]])
    r = np.arange(len(x) - 1)[:, None] * segments
    j, k = np.arange(segments), (np.arange(segments) + 1) % segments
    q0, q1, q2, q3 = r + j, r + k, r + segments + j, r + segments + k
    quads = np.concatenate([np.stack([q0, q2, q1], -1).reshape(-1, 3),
                            np.stack([q1, q2, q3], -1).reshape(-1, 3)])
    last = (len(x) - 1) * segments
    caps = np.concatenate([np.stack([np.full(segments, n), j, k], -1),
                           np.stack([np.full(segments, n + 1), last + k, last + j], -1)])
    T = np.concatenate([quads, caps])
    return V, T


AT = 0.14                       # where along the link its body is met: radius 0.05 there
PHI_A, PHI_B = np.radians(20.0), np.radians(65.0)   # off every 26-DOP direction
X = np.array([1.0, 0.0, 0.0])


def _across(phi: float) -> np.ndarray:
    """The unit direction at angle ``phi`` about the link's axis x."""
    return np.array([0.0, np.cos(phi), np.sin(phi)])


def body_support(link, direction: np.ndarray) -> float:
    """The link body's extent along a direction across its axis: the largest
    ``v . direction`` over the vertices of its constant-radius rings (the
    body there is a prism over the ring polygon, so its points farthest
    along any cross direction lie on the prism's edges through them)."""
    V = link[0]
    ring = (np.abs(V[:, 0]) > 0.08) & (np.abs(V[:, 0]) < BODY / 2)
    return float(np.max(V[ring] @ direction))


def _frame(origin, x_axis, y_axis) -> Transform:
    """A rigid frame from its origin and two orthonormal axes."""
    x, y = np.asarray(x_axis, float), np.asarray(y_axis, float)
    return Transform(np.column_stack([x, y, np.cross(x, y)]), np.asarray(origin, float))


def case_post(gap: float, link) -> tuple[Solid, Solid, bool]:
    """A guide post across the link's body at x = AT, its axis perpendicular
    to the link's, approached along ``u`` at 20 degrees about the link axis.
    The closest points are on the body's prism edges (a face's distance to
    the post's axis is linear across it, least at an edge), so the clearance
    is the post axis's distance along ``u`` minus the body's extent along
    ``u`` minus the radius: ``gap`` by construction."""
    u = _across(PHI_A)
    w = np.cross(X, u)                                  # the post's axis
    centre = AT * X + (POST_R + body_support(link, u) + gap) * u
    # the post turned 20 degrees about its axis too: its frame is not along u
    x_post = np.cos(PHI_A) * -u + np.sin(PHI_A) * X
    post = cylinder_solid("/Post", POST_R, POST_H, axis="Z",
                          pose=TILT @ _frame(centre, x_post, np.cross(w, x_post)))
    return mesh_solid("/Link", *link, pose=TILT), post, gap < 0


def case_mesh(gap: float, link) -> tuple[Solid, Solid, bool]:
    """Two links crossing at right angles, body over body at x = AT of each:
    along their common normal ``n`` (20 degrees about A's axis, 65 about
    B's) the clearance is the centres' offset minus both bodies' extents."""
    n = _across(PHI_A)
    d_b = np.cross(X, n)                                # B's axis
    e1, e2 = -n, np.cross(d_b, -n)
    y_b = np.cos(PHI_B) * e1 - np.sin(PHI_B) * e2       # so that -n is at 65 deg in B
    offset = body_support(link, n) + body_support(link, _across(PHI_B)) + gap
    centre_b = AT * X + offset * n - AT * d_b
    a = mesh_solid("/LinkA", *link, pose=TILT)
    b = mesh_solid("/LinkB", *link, pose=TILT @ _frame(centre_b, d_b, y_b))
    return a, b, gap < 0


def case_plate(gap: float, link) -> tuple[Solid, Solid, bool]:
    """The link through a plate's hole, parallel to its axis but 0.02 off
    it (along 20 degrees): inside the plate the link is a prism over its
    ring polygon, so it clears the wall by the hole's radius minus the
    farthest ring vertex from the hole's axis — set to ``gap``."""
    off = 0.02 * _across(PHI_A)
    V = link[0]
    ring = (np.abs(V[:, 0]) > 0.08) & (np.abs(V[:, 0]) < BODY / 2)
    reach = float(np.max(np.linalg.norm(V[ring][:, 1:] - off[1:], axis=1)))
    frame = Transform.from_frame(AT * X + off, X, [0.0, 1.0, 0.3])       # plate z = link x
    plate = plate_with_holes("/Plate", (0.6, 0.6), PLATE_T, ((0.0, 0.0, reach + gap),),
                             pose=TILT @ frame)
    return mesh_solid("/Link", *link, pose=TILT), plate, gap < 0


CASES = {"a post": case_post, "b mesh": case_mesh, "c plate": case_plate}


def median_ms(fn, repeat: int, warm: bool = True) -> float:
    if warm:
        fn()                                        # warm caches
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


# ------------------------------------------------------------ fcl and coal
def _mesh_of(solid: Solid, chord: float | None) -> tuple[np.ndarray, np.ndarray]:
    """A solid's triangles in its own frame: a mesh solid's own, else its
    tessellation at ``chord``."""
    if solid.mesh_only:
        [m] = solid.meshes
        return np.asarray(m.vertices, float), np.asarray(m.triangles, np.int64)
    t = solid.tessellate(chord, pose=Transform())
    return np.asarray(t.vertices, float), np.asarray(t.faces, np.int64)


def _fcl_geometry(solid: Solid, chord: float | None):
    if not solid.mesh_only and solid.name == "/Post":
        return fcl.Cylinder(POST_R, POST_H)
    v, f = _mesh_of(solid, chord)
    m = fcl.BVHModel()
    m.beginModel(len(v), len(f))
    m.addSubModel(v, f)
    m.endModel()
    return m


def _coal_geometry(solid: Solid, chord: float | None):
    if not solid.mesh_only and solid.name == "/Post":
        return coal.Cylinder(POST_R, POST_H)
    v, f = _mesh_of(solid, chord)
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(f), len(v))
    m.addVertices(v)
    m.addTriangles(f)
    m.endModel()
    return m


def fcl_run(a: Solid, b: Solid, chord: float | None):
    """A timed call of fcl.collide on the pair, and its verdict."""
    oa, ob = (fcl.CollisionObject(_fcl_geometry(s, chord),
                                  fcl.Transform(s.pose.matrix3, s.pose.translation))
              for s in (a, b))
    req = fcl.CollisionRequest()

    def run() -> bool:
        res = fcl.CollisionResult()
        fcl.collide(oa, ob, req, res)
        return bool(res.is_collision)

    return run


def coal_run(a: Solid, b: Solid, chord: float | None):
    """A timed call of coal.collide on the pair, and its verdict."""
    ga, gb = (_coal_geometry(s, chord) for s in (a, b))
    ta, tb = (coal.Transform3s(np.array(s.pose.matrix3), np.array(s.pose.translation))
              for s in (a, b))
    req = coal.CollisionRequest()

    def run() -> bool:
        res = coal.CollisionResult()
        coal.collide(ga, ta, gb, tb, req, res)
        return bool(res.isCollision())

    return run


def coal_distance(a: Solid, b: Solid) -> float:
    """coal's distance between the link and the post (its Cylinder) or two
    links (BVH, exact triangle distances): the closed forms' check."""
    ga, gb = (_coal_geometry(s, None) for s in (a, b))
    ta, tb = (coal.Transform3s(np.array(s.pose.matrix3), np.array(s.pose.translation))
              for s in (a, b))
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-14                          # its default 1e-6 leaves 3e-7 here
    req.gjk_max_iterations = 1000
    return float(coal.distance(ga, ta, gb, tb, req, coal.DistanceResult()))


def cadlink_run(a: Solid, b: Solid):
    def run() -> bool:
        return bool(check_solids(a, b, REQUEST).colliding)

    for s in (a, b):                                 # hierarchies outside the timing
        for m in s.meshes:
            if m is not None:
                m.bvh  # noqa: B018
    return run


def _flag(v: bool | None) -> str:
    return "-" if v is None else str(int(v))


def verdict_table(rep: int, convex: bool) -> None:
    links = {"": link_mesh()}
    if convex:
        links[" (convex)"] = link_mesh(waist=0.0)
    for link in links.values():
        mesh = TriangleMesh(*link)
        assert len(mesh.triangles) == 10_000 and mesh.closed and not mesh.reoriented
    print(f"# median of {rep} runs (fcl, coal: {20 * rep}), milliseconds; verdict "
          f"cadlink/fcl/coal [exact]; (c) fcl/coal on the plate at chordal {CHORDS[0]:g}")
    print(f"{'case':22s} {'sep/size':>9s} {'cadlink':>9s} {'fcl':>8s} {'coal':>8s}"
          f"  {'x fcl':>7s} {'x coal':>7s}  verdicts")
    wrong, check = [], []
    for label, link in links.items():
        for name, make in CASES.items():
            for s in SEPARATIONS:
                a, b, expect = make(s * SIZE, link)
                run = cadlink_run(a, b)
                t0 = time.perf_counter()
                v_cad = run()
                first = time.perf_counter() - t0
                # the first call warmed the caches; a slow path is timed once more
                t_cad = median_ms(run, rep if first < 1.0 else 1, warm=False)
                t_fcl = t_coal = float("nan")
                v_fcl = v_coal = None
                if fcl is not None:
                    f = fcl_run(a, b, CHORDS[0])
                    t_fcl, v_fcl = median_ms(f, 20 * rep), f()
                if coal is not None:
                    c = coal_run(a, b, CHORDS[0])
                    t_coal, v_coal = median_ms(c, 20 * rep), c()
                    if s > 0 and name != "c plate":
                        check.append(abs(coal_distance(a, b) - s * SIZE))
                print(f"{name + label:22s} {s:9.0e} {t_cad:9.3f} {t_fcl:8.3f} {t_coal:8.3f}"
                      f"  {t_cad / t_fcl:7.2f} {t_cad / t_coal:7.2f}  "
                      f"{_flag(v_cad)}/{_flag(v_fcl)}/{_flag(v_coal)} [{int(expect)}]")
                if name == "c plate":
                    for chord in CHORDS:
                        vf = fcl_run(a, b, chord)() if fcl is not None else None
                        vc = coal_run(a, b, chord)() if coal is not None else None
                        for who, v in (("fcl", vf), ("coal", vc)):
                            if v is not None and v != expect:
                                wrong.append(f"{who} at chordal {chord:g}: {int(v)} for "
                                             f"{name}{label} at {s:g} (exact {int(expect)})")
    plate = case_plate(0.0, links[""])[1]
    print("\nplate tessellations: " + ", ".join(
        f"chordal {c:g} {len(plate.tessellate(c, pose=Transform()).faces):,} triangles"
        for c in CHORDS))
    if check:
        print(f"closed-form separations of (a), (b) against coal's distance: largest "
              f"difference {max(check):.1e}")
    print("fcl/coal verdicts on the tessellated plate that differ from the exact one:")
    print("\n".join(f"  {w}" for w in wrong) or "  none")


# ----------------------------------------------------------------- hierarchy
def hierarchy_child(segments: int, rings: int, mode: str) -> None:
    """In a fresh process, print JSON: ``clean``, the mesh cleaned
    (``TriangleMesh``) and then its hierarchy built; ``bvh``, the hierarchy
    alone (``Bvh.build`` on the raw corners), for its own resident size."""
    V, T = link_mesh(segments, rings, cap_rings=rings // 5)
    out = {"triangles": len(T)}
    rss = [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]
    if mode == "clean":
        t0 = time.perf_counter()
        mesh = TriangleMesh(V, T)
        out["clean_s"] = time.perf_counter() - t0
        out["closed"] = mesh.closed
        corners = mesh.corners                       # the hierarchy's input
        rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)

        def build() -> Bvh:
            return mesh.bvh
    else:
        corners = V[T]
        rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)

        def build() -> Bvh:
            return Bvh.build(corners)
    tracemalloc.start()
    t0 = time.perf_counter()
    bvh = build()
    out["bvh_s"] = time.perf_counter() - t0
    out["bvh_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    out["bvh_kept_mb"] = (sum(a.nbytes + b.nbytes for a, b in zip(bvh.lo, bvh.hi, strict=True))
                          + bvh.order.nbytes) / 2**20
    out.update(depth=bvh.depth, corners_mb=corners.nbytes / 2**20, rss_mb=rss)
    print(json.dumps(out))


def _child(mode: str) -> dict:
    p = subprocess.run([sys.executable, __file__, "--hierarchy-child", "1000", "500", mode],
                       check=True, capture_output=True, text=True)
    return json.loads(p.stdout)


def hierarchy_table(runs: int) -> None:
    clean = [_child("clean") for _ in range(runs)]
    alone = [_child("bvh") for _ in range(runs)]

    def med(rows, key, i=None):
        return statistics.median(r[key] if i is None else r[key][i] for r in rows)

    o = clean[0]
    print(f"\n# hierarchy of a {o['triangles']:,}-triangle closed mesh (closed: {o['closed']}, "
          f"depth {o['depth']}), median of {runs} fresh processes each")
    print(f"hierarchy build, Bvh.build(corners)  {med(alone, 'bvh_s'):6.2f} s   (target <= 2 s)")
    print(f"  its peak (tracemalloc)             {med(alone, 'bvh_peak_mb'):6.0f} MB  "
          f"(target <= 500 MB); kept (boxes + order) {med(alone, 'bvh_kept_mb'):.0f} MB")
    print(f"  process peak RSS                   {med(alone, 'rss_mb', 1):6.0f} MB with the "
          f"raw mesh and its corners ({o['corners_mb']:.0f} MB), {med(alone, 'rss_mb', 2):.0f} MB "
          "after the build")
    print(f"mesh cleaning, TriangleMesh(V, T)    {med(clean, 'clean_s'):6.2f} s; process peak "
          f"RSS {med(clean, 'rss_mb', 0):.0f} MB before, {med(clean, 'rss_mb', 1):.0f} MB after")
    print(f"  then .bvh                          {med(clean, 'bvh_s'):6.2f} s, peak "
          f"{med(clean, 'bvh_peak_mb'):.0f} MB (tracemalloc)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--convex", action="store_true", help="also the link without its waist")
    ap.add_argument("--hierarchy-runs", type=int, default=3)
    ap.add_argument("--hierarchy-child", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--skip-verdicts", action="store_true")
    args = ap.parse_args(argv)
    if args.hierarchy_child:
        seg, rings, mode = args.hierarchy_child
        hierarchy_child(int(seg), int(rings), mode)
        return
    if not args.skip_verdicts:
        verdict_table(args.repeat, args.convex)
    hierarchy_table(args.hierarchy_runs)


if __name__ == "__main__":
    main()
