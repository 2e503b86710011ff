"""Loops with NURBS curve edges (issue 17): the API, the exact indicator
against closed forms and brute force, the scene contract (round trip, every
malformed array an exit 2 naming its attribute) and the detector on them."""

from __future__ import annotations

import numpy as np
import pytest

from cadlink.entities import (
    TOL,
    Entity,
    GeometryError,
    Loop,
    NurbsCurve,
    Plane,
    Region,
    SceneError,
    Solid,
    circle_loop,
    make_entity,
    mapped_attributes,
    trimmed_curve,
    winding_number,
)
from cadlink.entities.regions import curve_arrays

Q = np.pi / 4
KNOTS9 = np.array([0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], dtype=float) / 4


def nurbs_arc_net(cx: float, cy: float, r: float, start: float, quarters: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Control points, weights and knots of a counter-clockwise rational
    quadratic arc of ``quarters`` quarter turns (the exact circle construction)."""
    n = 2 * quarters + 1
    ang = start + np.arange(n) * Q
    odd = np.arange(n) % 2 == 1
    rr = np.where(odd, r / np.cos(Q), r)
    P = np.stack([cx + rr * np.cos(ang), cy + rr * np.sin(ang)], axis=1)
    w = np.where(odd, np.cos(Q), 1.0)
    inner = np.repeat(np.arange(1, quarters), 2)
    k = np.concatenate([[0, 0, 0], inner, [quarters] * 3]) / quarters
    return P, w, k


def nurbs_circle(cx: float = 0.0, cy: float = 0.0, r: float = 1.0, start: float = 0.0
                 ) -> NurbsCurve:
    P, w, k = nurbs_arc_net(cx, cy, r, start, 4)
    return NurbsCurve(2, k, P, w)


def circle_curve_loop(cx: float, cy: float, r: float) -> Loop:
    """The circle as two NURBS half circles (vertices at angles 0 and pi)."""
    halves = [NurbsCurve(2, k, P, w) for P, w, k in
              (nurbs_arc_net(cx, cy, r, a, 2) for a in (0.0, np.pi))]
    return Loop([[cx + r, cy], [cx - r, cy]], None, halves)


def blob() -> Loop:
    """A cubic periodic-looking B-spline blob (clamped, closed), one curve edge."""
    ang = np.linspace(0, 2 * np.pi, 9)[:-1]
    rad = np.array([1.0, 0.55, 1.2, 0.7, 1.1, 0.45, 0.9, 0.8])
    ring = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    P = np.vstack([ring, ring[:1]])                       # clamped: ends at ring[0]
    n, p = len(P), 3
    k = np.concatenate([[0] * (p + 1), np.arange(1, n - p), [n - p] * (p + 1)]).astype(float)
    c = NurbsCurve(p, k, P)
    return Loop(c.points([0.0]), None, [c])


def brute_winding(loop: Loop, pts: np.ndarray, n: int = 4000) -> np.ndarray:
    """Winding by angle sum over a dense sampling of every edge (reference)."""
    assert all(c is not None for c in loop.curves)       # curve loops only
    P = np.concatenate([c.points(np.linspace(*c.domain, n, endpoint=False))
                        for c in loop.curves])
    d = P[None, :, :] - pts[:, None, :]
    a, b = d, np.roll(d, -1, axis=1)
    ang = np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], np.sum(a * b, axis=2))
    return np.rint(ang.sum(axis=1) / (2 * np.pi)).astype(int)


# ---------------------------------------------------------------------------- API
def test_api_properties_and_round_trips():
    c = nurbs_circle(0.3, -0.2, 1.0)
    lp = Loop(c.points([0.0]), None, [c])
    assert lp.has_curves and lp.curves == (c,) and not lp.has_arcs
    assert lp.area == pytest.approx(np.pi, abs=1e-13)
    u0, u1, v0, v1 = lp.bbox
    assert u0 <= -0.7 and u1 >= 1.3 and v0 <= -1.2 and v1 >= 0.8
    assert max(-0.7 - u0, u1 - 1.3, -1.2 - v0, v1 - 0.8) < 1e-12
    rv = lp.reversed()
    assert rv.area == pytest.approx(-np.pi, abs=1e-13)
    assert rv.reversed().curves[0].points([0.1]) == pytest.approx(c.points([0.1]), abs=1e-14)
    two = circle_curve_loop(0.0, 0.0, 2.0)
    assert two.rolled(1).curves == two.curves[::-1] and two.rolled(2) == two
    assert two.rolled(1) != two
    assert two.area == pytest.approx(4 * np.pi, abs=1e-12)
    assert two.edge_arrays().curve.all() and two.edge_arrays().has_curves
    poly = two.polyline(np.pi / 32)
    assert np.allclose(np.hypot(*poly.T), 2.0, atol=1e-12) and len(poly) >= 64
    assert np.array_equal(poly[0], [2.0, 0.0])
    # mixed: a straight edge, a curve edge (quarter circle), a straight edge
    P, w, k = nurbs_arc_net(0.0, 0.0, 1.0, 0.0, 1)
    q = Loop([[0, 0], [1, 0], [0, 1]], None, [None, NurbsCurve(2, k, P, w), None])
    assert q.area == pytest.approx(np.pi / 4, abs=1e-14)
    reg = Region.from_arrays([[0, 0], [1, 0], [0, 1]], [3], None,
                             curves=[None, NurbsCurve(2, k, P, w), None])
    assert reg.loops[0] == q and reg.has_curves and reg.curves[1] is not None


@pytest.mark.parametrize("build, named", [
    (lambda c: Loop([[1, 0]], None, [c, None]), "loops:curveEdges"),
    (lambda c: Loop([[1, 0]], [0.5], [c]), "loops:bulges"),
    (lambda c: Loop([[1, 1e-6]], None, [c]), "loops:curvePoints"),
    (lambda c: Loop([[1, 0]], None, ["circle"]), "loops:curvePoints"),
    (lambda c: Loop([[1, 0]], None, [None]), "loops:points"),
])
def test_bad_curve_edges_name_the_attribute(build, named):
    with pytest.raises(GeometryError) as err:
        build(nurbs_circle())
    assert err.value.parameter == named


def test_ends_within_1e_9_of_the_size_are_accepted():
    c = nurbs_circle()
    Loop([[1.0 + 5e-10, 0.0]], None, [c])
    with pytest.raises(GeometryError, match="is not vertex"):
        Loop([[1.0 + 5e-9, 0.0]], None, [c])


# ---------------------------------------------------------------------- indicator
def test_nurbs_circle_matches_the_arc_loop_exactly():
    rng = np.random.default_rng(1)
    cx, cy, r = 0.3, -0.2, 1.7
    arcs = Region(loops=[circle_loop(r, (cx, cy))])
    one = Region(loops=[Loop([[cx + r, cy]], None, [nurbs_circle(cx, cy, r)])])
    two = Region(loops=[circle_curve_loop(cx, cy, r)])
    pts = rng.uniform(-2.2, 2.2, (4000, 2)) + np.array([cx, cy])
    th = rng.uniform(0, 2 * np.pi, 1500)
    side = rng.choice([-1.0, 1.0], 1500)
    for eps in (1e-8, 3e-9):                       # just outside the band (2.2 tol)
        rho = r + side * eps
        pts = np.vstack([pts, np.stack([cx + rho * np.cos(th), cy + rho * np.sin(th)], 1)])
    truth = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) < r
    for reg in (arcs, one, two):
        assert np.array_equal(reg.contains(pts), truth)
        assert np.array_equal(reg.contains(pts, "open"), truth)
        assert np.array_equal(reg.winding(pts) != 0, truth)
    assert np.array_equal(one.winding(pts[:800], "angle"), arcs.winding(pts[:800], "angle"))
    # the band: within tol always on the boundary (closed in, open out)
    rho = r + side * 0.9 * TOL.param
    band = np.stack([cx + rho * np.cos(th), cy + rho * np.sin(th)], 1)
    for reg in (one, two):
        assert reg.contains(band).all() and not reg.contains(band, "open").any()
    # distances: within tol of the exact one, never below it
    d = np.abs(np.hypot(pts[:600, 0] - cx, pts[:600, 1] - cy) - r)
    for reg in (one, two):
        got = reg.boundary_distance(pts[:600])
        assert np.all(got >= d - 1e-13) and np.all(got <= d + TOL.param)


def test_cubic_blob_against_dense_sampling_and_near_points():
    lp = blob()
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1.4, 1.4, (1000, 2))
    ref = brute_winding(lp, pts)
    # keep points clear of the sampling's error (chord sagitta of 4000 samples)
    clear = Region(loops=[lp]).boundary_distance(pts) > 1e-4
    got = lp.winding(pts)
    assert np.array_equal(got[clear], ref[clear])
    assert clear.sum() > 950
    # points at 1e-8 on either side of the curve, by the normal
    c = lp.curves[0]
    t = rng.uniform(*c.domain, 400)
    x, dx = c.derivatives(t, 1)
    nrm = np.stack([dx[:, 1], -dx[:, 0]], 1) / np.hypot(*dx.T)[:, None]  # right normal
    sgn = np.sign(lp.area)                     # right of a CCW loop is outside
    out = x + 1e-8 * sgn * nrm
    inn = x - 1e-8 * sgn * nrm
    reg = Region(loops=[lp])
    # both sides are 1e-8 from this point of the curve, but another part of
    # the curve might be nearer: keep the ones whose distance is 1e-8
    ok_o = np.abs(reg.boundary_distance(out) - 1e-8) < 1e-9
    ok_i = np.abs(reg.boundary_distance(inn) - 1e-8) < 1e-9
    assert ok_o.sum() > 330 and ok_i.sum() > 330
    assert not reg.contains(out[ok_o]).any()
    assert reg.contains(inn[ok_i]).all()
    assert np.array_equal(winding_number(inn[ok_i], lp), np.full(ok_i.sum(), int(sgn)))


def test_distance_against_dense_sampling():
    lp = blob()
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1.5, 1.5, (300, 2))
    c = lp.curves[0]
    dense = c.points(np.linspace(*c.domain, 200001))
    ref = np.array([np.hypot(*(dense - p).T).min() for p in pts[:60]])
    got = Region(loops=[lp]).boundary_distance(pts[:60])
    # the sampling only overestimates (by at most its spacing's sagitta)
    assert np.all(got <= ref + TOL.param) and np.all(got >= ref - 1e-7)


def test_holes_and_islands_with_curve_loops():
    outer = Loop([[-3, -3], [3, -3], [3, 3], [-3, 3]])
    hole = circle_curve_loop(0.0, 0.0, 2.0)
    island = Loop([[1.0, 0.0]], None, [nurbs_circle(0, 0, 1.0)]).reversed()
    reg = Region(loops=[outer, hole, island])
    rng = np.random.default_rng(4)
    pts = rng.uniform(-3.2, 3.2, (3000, 2))
    r = np.hypot(*pts.T)
    box = np.all(np.abs(pts) < 3, axis=1)
    truth = box & ((r > 2) | (r < 1))
    assert np.array_equal(reg.contains(pts), truth)


# --------------------------------------------------------------- scene contract
def _disk_attrs(loop: Loop) -> dict:
    attrs = {"surface": "plane", "loops:points": loop.points.tolist(),
             "loops:counts": [len(loop)]}
    attrs.update({k: v.tolist() for k, v in curve_arrays([loop]).items()})
    return attrs


def test_make_entity_and_mapped_attributes():
    lp = circle_curve_loop(0.5, 0.0, 1.0)
    e = make_entity("/S/disk", _disk_attrs(lp))
    assert e.region.loops[0] == lp
    D = np.diag([2.0, 3.0, 1.0])                    # an unequal scale: an ellipse
    out, _ = mapped_attributes("plane", _disk_attrs(lp), e.frame, D)
    em = make_entity("/S/disk", out)
    rng = np.random.default_rng(5)
    pts = rng.uniform(-3, 4, (2000, 2))
    ell = ((pts[:, 0] - 1.0) / 2.0) ** 2 + (pts[:, 1] / 3.0) ** 2
    far = np.abs(ell - 1) > 1e-6
    assert np.array_equal(em.region.contains(pts)[far], (ell < 1)[far])


@pytest.mark.parametrize("edit, named", [
    (lambda a: a.update({"loops:curveCounts": [5, 4]}), "loops:curveCounts"),
    (lambda a: a.update({"loops:curveKnots": a["loops:curveKnots"][:-1]}),
     "loops:curveKnots"),
    (lambda a: a.update({"loops:curveWeights": [1.0] * 9 + [-1.0]}), "loops:curveWeights"),
    (lambda a: a.update({"loops:curveEdges": [0, 7]}), "loops:curveEdges"),
    (lambda a: a.update({"loops:curveDegrees": [2]}), "loops:curveDegrees"),
    (lambda a: a["loops:curvePoints"].__setitem__(0, [1.0, 0.5]), "loops:curvePoints"),
    (lambda a: a.pop("loops:curveKnots"), "loops:curveKnots"),
])
def test_malformed_curve_arrays_name_their_attribute(edit, named):
    attrs = _disk_attrs(circle_curve_loop(0.0, 0.0, 1.0))
    edit(attrs)
    with pytest.raises(GeometryError) as err:
        make_entity("/S/disk", attrs)
    assert err.value.parameter == named


def _disk_solid(loop: Loop, name: str = "Disk") -> Solid:
    return Solid(name, [Entity(Plane(), Region(loops=[loop]), name="disk")], closed=False)


def test_usd_round_trip_and_cli_exit_2(tmp_path, capsys):
    from pxr import Usd, Vt

    from cadlink.cli import main
    from cadlink.entities import sphere_solid
    from cadlink.scene import load_scene
    from cadlink.usd import author_solid, new_stage

    lp = circle_curve_loop(0.0, 0.0, 1.0)
    path = tmp_path / "disk.usda"
    stage = new_stage(str(path))
    author_solid(stage, _disk_solid(lp), "/Disk")
    ball = sphere_solid("Ball", 0.5)
    author_solid(stage, ball, "/Ball")
    stage.GetRootLayer().Save()
    scene = load_scene(path)
    disk = next(s for s in scene.solids if s.solid.name.endswith("Disk")).solid
    assert disk.entities[0].region.loops[0] == lp
    assert main(["check", str(path), "--no-progress"]) in (0, 1)
    capsys.readouterr()
    good = path.read_text()
    # each malformed array: exit 2 naming file, prim and attribute
    for i, (name, edit) in enumerate((
                       ("loops:curveKnots", lambda v: Vt.DoubleArray(list(v)[:-1])),
                       ("loops:curveWeights", lambda v: Vt.DoubleArray([0.0, *list(v)[1:]])),
                       ("loops:curveEdges", lambda v: Vt.IntArray([0, 5])),
                       ("loops:curveCounts", lambda v: Vt.IntArray([5, 6])))):
        path = tmp_path / f"bad{i}.usda"          # a new layer (USD caches opened ones)
        path.write_text(good)
        stage = Usd.Stage.Open(str(path))
        prim = next(p for p in stage.Traverse() if p.HasAttribute(f"cadlink:{name}"))
        attr = prim.GetAttribute(f"cadlink:{name}")
        attr.Set(edit(attr.Get()))
        stage.GetRootLayer().Save()
        status = main(["check", str(path), "--no-progress"])
        err = capsys.readouterr().err
        assert status == 2 and "Traceback" not in err, (name, err)
        assert name in err and str(prim.GetPath()) in err and str(path) in err, (name, err)
    # a curve array of the wrong USD type is named with the type expected
    path = tmp_path / "typed.usda"
    path.write_text(good.replace("int[] cadlink:loops:curveDegrees", "double[] "
                                 "cadlink:loops:curveDegrees"))
    with pytest.raises(SceneError, match=r"must be of type int\[\]"):
        load_scene(path)


# ------------------------------------------------------------------- detector
def _verdicts(pairs, poses):
    from cadlink.detector import check_solids

    return [[check_solids(a, o, pose_b=p).colliding for a in pairs] for o, p in poses]


def test_planar_face_with_a_nurbs_outline_gives_the_arc_loops_verdicts():
    from cadlink.entities import Transform, box_solid, cylinder_solid, sphere_solid

    disks = [_disk_solid(circle_loop(1.0), "Arc"),
             _disk_solid(circle_curve_loop(0.0, 0.0, 1.0), "Two"),
             _disk_solid(Loop([[1.0, 0.0]], None, [nurbs_circle()]), "One")]
    ball, block, post = sphere_solid("S", 0.4), box_solid("B", (0.5, 0.6, 0.7)), \
        cylinder_solid("C", 0.3, 1.0)
    rng = np.random.default_rng(7)
    poses, truth = [], []
    for i in range(3):                                   # random poses near the rim
        ang, rad, z = rng.uniform(0, 2 * np.pi), rng.uniform(0.9, 1.5), rng.uniform(-.3, .3)
        poses.append(((ball, block, post)[i % 3], Transform.from_rotvec(
            rng.normal(size=3), [rad * np.cos(ang), rad * np.sin(ang), z])))
        truth.append(None)
    for eps in (1e-6, -1e-6):                            # grazing: apart / overlapping
        a = rng.uniform(0, 2 * np.pi)
        e = np.array([np.cos(a), np.sin(a), 0.0])
        rz = Transform.from_rotvec([0.0, 0.0, a], (1.4 + eps) * e)
        poses += [(ball, rz),                            # the ball against the rim
                  (post, Transform.from_rotvec([0.0, 0.0, a], (1.3 + eps) * e)),
                  (block, Transform.from_rotvec([0.0, 0.0, a], (1.25 + eps) * e)),
                  (ball, Transform.from_rotvec([0.0, 0.0, 0.0], [0.2, -0.3, 0.4 + eps]))]
        truth += [eps < 0] * 4
    got = _verdicts(disks, poses)
    for (o, _), row, want in zip(poses, got, truth, strict=True):
        assert row[1] == row[0] and row[2] == row[0], (o.name, row)
        if want is not None:
            assert row[0] == want, (o.name, row)


def test_cylinder_window_trimmed_by_a_nurbs_loop():
    from cadlink.entities import Cylinder, Transform, sphere_solid

    def window(loop: Loop, name: str) -> Solid:
        return Solid(name, [Entity(Cylinder(1.0), Region(loops=[loop]), name="side")],
                     closed=False)

    arc = window(circle_loop(0.5, (np.pi, 0.0)), "Arc")
    nur = window(circle_curve_loop(np.pi, 0.0, 0.5), "Nurbs")
    ball = sphere_solid("S", 0.2)
    rng = np.random.default_rng(8)
    poses = []
    for _ in range(5):
        # a ball poking 0.05 through the side, its footprint near the window's rim
        phi = rng.uniform(0, 2 * np.pi)
        rho = 0.5 + rng.uniform(-0.25, 0.25)
        u, v = np.pi + rho * np.cos(phi), rho * np.sin(phi)
        r = 1.0 + 0.2 - 0.05
        poses.append((ball, Transform(None, [r * np.cos(u), r * np.sin(u), v])))
    got = _verdicts([arc, nur], poses)
    assert all(row[0] == row[1] for row in got), got
    assert any(row[0] for row in got) and not all(row[0] for row in got)


def test_tessellation_follows_curve_edges():
    from cadlink.entities import tessellate_solid

    for lp in (circle_curve_loop(0.0, 0.0, 1.0), blob()):
        mesh = tessellate_solid(_disk_solid(lp), 1e-3)
        reg = Region(loops=[lp])
        # every mesh vertex is in the region, the boundary ones on the curves
        # (to rounding), and the area is the loop's to the tolerance's band
        uv = np.asarray(mesh.vertices)[:, :2]
        assert reg.contains(uv, tol=1e-12).all()
        perimeter = float(np.sum(np.hypot(*np.diff(lp.polyline(np.pi / 256), axis=0).T)))
        assert abs(mesh.area - abs(lp.area)) <= perimeter * 1e-3
        assert abs(mesh.area - abs(lp.area)) > 0             # a polygon, not the curve


def _polygon_winding(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    d = poly[None, :, :] - pts[:, None, :]
    a, b = d, np.roll(d, -1, axis=1)
    ang = np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], np.sum(a * b, axis=2))
    return np.rint(ang.sum(axis=1) / (2 * np.pi)).astype(int)


def test_periodic_and_mixed_loops_against_a_fine_polygon():
    ang = np.linspace(0, 2 * np.pi, 8)[:-1]
    rad = np.array([1.0, 0.5, 1.2, 0.7, 1.1, 0.45, 0.9])
    ring = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    P = np.vstack([ring, ring[:3]])                      # periodic cubic: wrap 3 points
    per = NurbsCurve(3, np.arange(len(P) + 4, dtype=float), P, periodic=True)
    periodic = Loop(per.points([per.domain[0]]), None, [per])
    # a square whose bottom side is a rational cubic bump, right side an arc
    bump = NurbsCurve(3, [0, 0, 0, 0, 1, 1, 1, 1], [[-1, -1], [-0.3, -2.0], [0.4, 0.2], [1, -1]],
                      [1.0, 2.0, 0.5, 1.0])
    mixed = Loop([[-1, -1], [1, -1], [1, 1], [-1, 1]], [0, 0.4, 0, 0], [bump, None, None, None])
    rng = np.random.default_rng(9)
    pts = rng.uniform(-1.6, 1.6, (700, 2))
    for lp in (periodic, mixed):
        poly = lp.polyline(np.pi / 720, 2e-3)
        ref = _polygon_winding(poly, pts)
        reg = Region(loops=[lp])
        clear = reg.boundary_distance(pts) > 1e-4
        assert clear.sum() > 650
        assert np.array_equal(lp.winding(pts)[clear], ref[clear])
        assert np.array_equal(reg.contains(pts)[clear], (ref != 0)[clear])
        # the polyline's vertices lie on the loop's boundary
        assert np.all(reg.boundary_distance(poly[::9]) <= TOL.param)


def _occt_face(curve: NurbsCurve):
    """An OCCT planar face bounded by one closed 2-D B-spline edge (its pcurve)."""
    from OCP.BRepBuilderAPI import (
        BRepBuilderAPI_MakeEdge,
        BRepBuilderAPI_MakeFace,
        BRepBuilderAPI_MakeWire,
    )
    from OCP.BRepLib import BRepLib
    from OCP.collections import Array1_double, Array1_gp_Pnt2d, Array1_int
    from OCP.Geom import Geom_Plane
    from OCP.Geom2d import Geom2d_BSplineCurve
    from OCP.gp import gp_Dir, gp_Pln, gp_Pnt, gp_Pnt2d

    P, w = curve.control_points, curve.weights
    knots, mult = np.unique(curve.knots, return_counts=True)
    poles, W = Array1_gp_Pnt2d(1, len(P)), Array1_double(1, len(P))
    for i, (p, x) in enumerate(zip(P, w, strict=True)):
        poles.SetValue(i + 1, gp_Pnt2d(float(p[0]), float(p[1])))
        W.SetValue(i + 1, float(x))
    K, M = Array1_double(1, len(knots)), Array1_int(1, len(knots))
    for i, (k, m) in enumerate(zip(knots, mult, strict=True)):
        K.SetValue(i + 1, float(k))
        M.SetValue(i + 1, int(m))
    plane = Geom_Plane(gp_Pln(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)))
    edge = BRepBuilderAPI_MakeEdge(Geom2d_BSplineCurve(poles, W, K, M, curve.degree),
                                   plane).Edge()
    BRepLib.BuildCurves3d_s(edge)
    return BRepBuilderAPI_MakeFace(plane, BRepBuilderAPI_MakeWire(edge).Wire(), True).Face()


def test_indicator_agrees_with_occt_face_classifier():
    pytest.importorskip("OCP")
    from OCP.BRepClass import BRepClass_FaceClassifier
    from OCP.gp import gp_Pnt2d
    from OCP.TopAbs import TopAbs_IN, TopAbs_OUT

    rng = np.random.default_rng(10)
    for lp in (blob(), Loop([[0.7, 0.1]], None, [nurbs_circle(0.2, 0.1, 0.5)])):
        c = lp.curves[0]
        face = _occt_face(c)
        t = rng.uniform(*c.domain, 300)
        x, dx = c.derivatives(t, 1)
        nrm = np.stack([dx[:, 1], -dx[:, 0]], 1) / np.hypot(*dx.T)[:, None]
        near = x + rng.choice([-1e-6, 1e-6], 300)[:, None] * nrm
        pts = np.vstack([rng.uniform(-1.4, 1.4, (400, 2)), near])
        states = np.array([int(BRepClass_FaceClassifier(face, gp_Pnt2d(*map(float, p)),
                                                        1e-9).State()) for p in pts])
        inside, outside = states == int(TopAbs_IN), states == int(TopAbs_OUT)
        assert inside.sum() > 100 and outside.sum() > 200
        mine = Region(loops=[lp]).contains(pts)
        assert mine[inside].all() and not mine[outside].any()


def test_boundary_curve_of_a_nurbs_edge():
    from cadlink.detector.boundary_curves import boundary_curves

    lp = blob()
    ent = Entity(Plane(), Region(loops=[lp]), name="blob")
    (bc,) = boundary_curves(ent)
    c = lp.curves[0]
    assert bc.kind == "nurbs" and bc.nurbs is c
    assert np.array_equal(bc.uv([0.0, 1.0]), np.vstack([lp.points, lp.points]))
    tau = np.linspace(0, 1, 2001)
    uv = bc.uv(tau)
    assert np.allclose(uv[1:-1], c.points(np.linspace(*c.domain, 2001))[1:-1], atol=1e-15)
    h = 1e-6
    fd = (bc.uv(tau[1:-1] + h) - bc.uv(tau[1:-1] - h)) / (2 * h)
    assert np.allclose(bc.duv(tau[1:-1]), fd, atol=1e-6)
    # boxes and supports of pieces hold every sample of the piece
    rng = np.random.default_rng(11)
    t0 = np.sort(rng.uniform(0, 1, (50, 2)), axis=1)
    box = bc.param_box(t0[:, 0], t0[:, 1])
    e = rng.normal(size=(50, 2))
    lo, hi = bc.support2d(e, t0[:, 0], t0[:, 1])
    for i in range(50):
        s = bc.uv(np.linspace(t0[i, 0], t0[i, 1], 200))
        assert np.all(s[:, 0] >= box[i, 0]) and np.all(s[:, 0] <= box[i, 1])
        assert np.all(s[:, 1] >= box[i, 2]) and np.all(s[:, 1] <= box[i, 3])
        f = s @ e[i]
        assert f.min() >= lo[i] and f.max() <= hi[i]
        assert hi[i] - lo[i] <= (f.max() - f.min()) * 1.5 + 1e-3   # and tight-ish
    moved = bc.transformed(np.array([[0.0, -1.0], [1.0, 0.0]]), np.array([2.0, 0.0]))
    assert np.allclose(moved.uv(tau[::50]), uv[::50] @ np.array([[0.0, 1.0], [-1.0, 0.0]])
                       + [2.0, 0.0], atol=1e-14)
    with pytest.raises(NotImplementedError):
        bc.line_intersections(np.zeros(2), np.array([1.0, 0.0]))


def test_trimmed_curves_are_exact_pieces():
    c = nurbs_circle()
    for a, b in ((0.1, 0.9), (0.0, 1.0), (0.25, 0.5), (0.3, 0.31)):
        tc = trimmed_curve(c, a, b)
        t = np.linspace(a, b, 101)
        assert tc.domain == pytest.approx((a, b), abs=1e-15)
        assert np.abs(tc.points(t) - c.points(t)).max() < 1e-15
    # three thirds of one NURBS circle make the circle's loop
    thirds = [trimmed_curve(c, x, x + 1 / 3) for x in (0.0, 1 / 3, 2 / 3)]
    lp = Loop(np.vstack([p.points([p.domain[0]]) for p in thirds]), None, thirds)
    assert lp.area == pytest.approx(np.pi, abs=1e-14)
    rng = np.random.default_rng(12)
    pts = rng.uniform(-1.2, 1.2, (2000, 2))
    r = np.hypot(*pts.T)
    far = np.abs(r - 1) > 1e-9
    assert np.array_equal(Region(loops=[lp]).contains(pts)[far], (r < 1)[far])
    # a periodic curve trimmed across its seam
    ang = np.linspace(0, 2 * np.pi, 8)[:-1]
    ring = np.stack([np.cos(ang), 0.6 * np.sin(ang)], axis=1)
    per = NurbsCurve(3, np.arange(len(ring) + 7, dtype=float), np.vstack([ring, ring[:3]]),
                     periodic=True)
    hi = per.domain[1]
    tc = trimmed_curve(per, hi - 1.5, hi + 0.5)
    t = np.linspace(hi - 1.5, hi + 0.5, 41)
    assert np.abs(tc.points(t) - per.points(t)).max() < 1e-14


def test_distances_to_a_nurbs_outlined_face():
    from cadlink.detector import distance
    from cadlink.entities import Transform, sphere_solid

    arc = _disk_solid(circle_loop(1.0), "Arc")
    nur = _disk_solid(circle_curve_loop(0.0, 0.0, 1.0), "Nurbs")
    ball = sphere_solid("S", 0.3)
    for pos in ([1.5, 0.2, 0.1], [0.9, 0.6, 0.35]):
        exact = np.hypot(max(np.hypot(pos[0], pos[1]) - 1.0, 0.0), pos[2]) - 0.3
        got = distance(nur, ball, pose_b=Transform(None, pos)).distance
        ref = distance(arc, ball, pose_b=Transform(None, pos)).distance
        assert got == pytest.approx(exact, abs=1e-12) and got == pytest.approx(ref, abs=1e-12)


def test_a_hole_cut_by_a_nurbs_loop_gives_the_arc_holes_verdicts():
    from cadlink.entities import Sign, Transform, cylinder_solid, plate_with_holes, sphere_solid

    arcs = plate_with_holes("P", (2.0, 1.0), 0.2, ((0.1, 0.0, 0.2),))
    ents = [e if not e.is_negative else
            Entity(region=Region(loops=[circle_curve_loop(*e.region.loops[0].points.mean(0),
                                                          0.2)]),
                   sign=Sign.NEGATIVE, host=e.host, name=e.name) for e in arcs.entities]
    nurbs = Solid("PN", ents)
    assert sum(e.region.has_curves for e in nurbs.entities) == 2
    ball = sphere_solid("b", 0.25)       # rests on the rim circle at z = 0.1 when at 0.25
    cases = [(cylinder_solid("pin", 0.2 - 1e-6, 0.6), Transform(None, [0.1, 0, 0]), False),
             (ball, Transform(None, [0.1, 0.0, 0.25]), True),
             (ball, Transform(None, [0.1, 0.0, 0.25 + 1e-7]), False)]
    got = _verdicts([arcs, nurbs], [(o, p) for o, p, _ in cases])
    assert [row[1] for row in got] == [row[0] for row in got] == [w for _, _, w in cases]
