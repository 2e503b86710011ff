"""The detector on NURBS entities, against closed forms.

Every analytic solid here has an exact NURBS twin: the rational quadratic
circle (9 control points, weights 1 and sqrt(1/2), four quarter spans) swept
along a line is the cylinder's side, revolved about the axis through a
semicircle it is the sphere, through a circle the torus; planes are NURBS
of degree (3, 2) with several spans and their control points at the Greville
abscissae, which reproduce ``x(u, v) = (u, v, 0)`` exactly, so the analytic
faces' loops carry over unchanged. Placements are built so that the
clearance is known in closed form (a sphere above a box face, a cylinder or
torus lying on it, a sphere resting in a drilled hole's rim), then moved by a
random rigid motion: the NURBS solids must give the analytic verdicts at
clearances of +-1e-6, and their certified distance intervals must contain
the closed-form distance, with the witness distance equal to it to 1e-12 of
the size.
"""

from __future__ import annotations

from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scenes import (
    W,
    nurbs_box,
    nurbs_cylinder,
    nurbs_plane,
    nurbs_sphere,
    nurbs_torus,
)
from scipy.interpolate import NdBSpline
from scipy.spatial.transform import Rotation

from cadlink.crossvalidation import crossval
from cadlink.detector import CollisionRequest, DistanceRequest, check_solids, distance
from cadlink.entities import (
    Nurbs,
    Transform,
    box_solid,
    cylinder_solid,
    plate_with_holes,
    sphere_solid,
    torus_solid,
)
from cadlink.scene import load_scene
from cadlink.usd import author_solid, new_stage

VERDICT = CollisionRequest(first_only=True, curves=False)    # a verdict: no polylines
# ---------------------------------------------------------------------------
# placements with a closed-form clearance g
# ---------------------------------------------------------------------------
HALF_BOX = np.array([0.4, 0.25, 0.3])


def motion(seed: int, scale: float = 1.0) -> Transform:
    rng = np.random.default_rng(seed)
    return Transform(Rotation.random(random_state=seed).as_matrix(),
                     scale * rng.normal(size=3))


def placement(kind: str, g: float, seed: int, s: float = 1.0):
    """``(nurbs solid, analytic solid, other solid)`` at clearance ``g`` (all
    lengths times ``s``), moved together by a random rigid motion."""
    M = motion(seed, s)
    hz = HALF_BOX[2] * s
    box = box_solid("b", 2 * HALF_BOX * s, pose=M)
    if kind == "sphere":
        p = M @ Transform.from_translation([0.1 * s, -0.05 * s, hz + s + g])
        return nurbs_sphere("a", s, p), sphere_solid("a", s, pose=p), box
    if kind == "cylinder":
        p = (M @ Transform.from_translation([0.05 * s, 0.02 * s, hz + s + g])
             @ Transform.from_euler("z", 0.3) @ Transform.from_euler("x", np.pi / 2))
        return nurbs_cylinder("a", s, 2 * s, p), cylinder_solid("a", s, 2 * s, pose=p), box
    if kind == "torus":
        p = M @ Transform.from_translation([1.02 * s, 0.03 * s, hz + 0.3 * s + g])
        return nurbs_torus("a", s, 0.3 * s, p), torus_solid("a", s, 0.3 * s, p), box
    if kind == "box":            # the NURBS box under an analytic sphere
        p = M @ Transform.from_translation([0.1 * s, -0.05 * s, hz + s + g])
        ball = sphere_solid("a", s, pose=p)
        return nurbs_box("b", 2 * HALF_BOX * s, M), box, ball
    if kind == "hole":           # a sphere of radius 0.5 resting on the rim of a hole
        t, rh, R = 0.1 * s, 0.2 * s, 0.5 * s
        plate = plate_with_holes("b", (2 * s, s), 2 * t, ((0.0, 0.0, rh),), pose=M)
        p = M @ Transform.from_translation([0, 0, t + np.sqrt((R + g) ** 2 - rh ** 2)])
        return nurbs_sphere("a", R, p), sphere_solid("a", R, pose=p), plate
    if kind == "edge":           # a sphere off the box's edge x = hx, z = hz
        c = np.array([HALF_BOX[0] * s, 0.07 * s, hz]) + (s + g) * np.array([W, 0, W])
        p = M @ Transform.from_translation(c)
        return nurbs_sphere("a", s, p), sphere_solid("a", s, pose=p), box
    if kind == "cyl-edge":       # a cylinder parallel to the box's edge y = hy, z = hz
        c = np.array([0.03 * s, HALF_BOX[1] * s, hz]) + (0.4 * s + g) * np.array([0, W, W])
        p = M @ Transform.from_translation(c) @ Transform.from_euler("y", np.pi / 2)
        return (nurbs_cylinder("a", 0.4 * s, 2 * s, p), cylinder_solid("a", 0.4 * s, 2 * s,
                                                                       pose=p), box)
    if kind == "pair":           # a NURBS sphere beside a NURBS cylinder's side
        p = M @ Transform.from_translation([s + 0.5 * s + g, 0, 0.1 * s])
        cyl = nurbs_cylinder("b", s, 2 * s, M)
        return nurbs_sphere("a", 0.5 * s, p), sphere_solid("a", 0.5 * s, pose=p), cyl
    raise ValueError(kind)


KINDS = ("sphere", "cylinder", "torus", "box", "hole", "pair", "edge", "cyl-edge")


# ---------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------
def _reference(s: Nurbs, u, v) -> dict:
    """Partials up to order 2 by scipy's B-splines of the homogeneous net and
    the quotient rule."""
    spl = NdBSpline((s.u_knots, s.v_knots), s.homogeneous, (s.u_degree, s.v_degree))
    xi = np.column_stack([u, v])
    H = {(a, b): spl(xi, nu=(a, b)) for a in range(3) for b in range(3 - a)}
    X = {}
    for a, b in sorted(H, key=lambda k: (sum(k), -k[0])):
        acc = H[a, b][:, :3].copy()
        for i in range(a + 1):
            for j in range(b + 1):
                if i or j:
                    acc -= comb(a, i) * comb(b, j) * H[i, j][:, 3:] * X[a - i, b - j]
        X[a, b] = acc / H[0, 0][:, 3:]
    return X


@pytest.mark.parametrize("degrees", [(3, 3, 4, 4), (2, 3, 9, 7), (6, 10, 20, 30)])
@pytest.mark.parametrize("rational", [False, True])
def test_evaluation_matches_scipy(degrees, rational):
    p, q, nu, nv = degrees
    rng = np.random.default_rng(p * 100 + q + rational)
    ku = np.concatenate([np.zeros(p + 1), np.sort(rng.uniform(0, 1, nu - p - 1)), np.ones(p + 1)])
    kv = np.concatenate([np.zeros(q + 1), np.sort(rng.uniform(0, 1, nv - q - 1)), np.ones(q + 1)])
    w = rng.uniform(0.5, 2.0, (nu, nv)) if rational else None
    s = Nurbs(p, q, ku, kv, rng.normal(size=(nu, nv, 3)), w)
    u, v = rng.uniform(0, 1, 2000), rng.uniform(0, 1, 2000)
    ref = _reference(s, u, v)
    got = s.derivatives(u, v, 2)
    for k, x in ref.items():
        assert np.abs(got[k] - x).max() <= 1e-12 * np.abs(x).max(), k
    ev = s.evaluate(u, v, 2)
    for k, name in zip([(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)],
                       ["p", "du", "dv", "duu", "duv", "dvv"], strict=True):
        np.testing.assert_array_equal(getattr(ev, name), got[k])


def test_twins_lie_on_their_analytic_surfaces():
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 4, 500), rng.uniform(0, 1, 500)
    side = nurbs_cylinder("c", 0.7, 2.0).entities[0].surface
    x = side.points(u, v)
    assert np.abs(np.hypot(x[:, 0], x[:, 1]) - 0.7).max() < 1e-15
    n = side.normals(u, v)                              # outward: radial
    np.testing.assert_allclose(n[:, :2], x[:, :2] / 0.7, atol=1e-14)
    ball = nurbs_sphere("s", 1.3).entities[0].surface
    x = ball.points(rng.uniform(0.01, 1.99, 500), u)
    assert np.abs(np.linalg.norm(x, axis=1) - 1.3).max() < 1e-15
    ring = nurbs_torus("t", 1.0, 0.3).entities[0].surface
    x = ring.points(u, rng.uniform(0, 4, 500))
    rho = np.hypot(x[:, 0], x[:, 1])
    assert np.abs(np.hypot(rho - 1.0, x[:, 2]) - 0.3).max() < 1e-15
    plane = nurbs_plane(0.4, 0.25)
    uu, vv = rng.uniform(-0.4, 0.4, 500), rng.uniform(-0.25, 0.25, 500)
    np.testing.assert_allclose(plane.points(uu, vv), np.column_stack([uu, vv, 0 * uu]),
                               atol=1e-15)


@pytest.mark.parametrize("make", [lambda: nurbs_torus("t", 1, .3).entities[0].surface,
                                  lambda: nurbs_plane(0.4, 0.25, 4)])
def test_extents_contain_the_surface_and_are_tight(make):
    s = make()
    (u0, u1), (v0, v1) = s.default_u_range, s.default_v_range
    rng = np.random.default_rng(3)
    a = np.sort(rng.uniform(u0, u1, (40, 2)), axis=1)
    b = np.sort(rng.uniform(v0, v1, (40, 2)), axis=1)
    a[20:, 1] = a[20:, 0] + 0.02 * (u1 - u0)       # and small ones, across span ends
    b[20:, 1] = b[20:, 0] + 0.02 * (v1 - v0)
    rects = np.column_stack([a, b])
    D = rng.normal(size=(5, 3))
    lo, hi = s.extent(D, rects)
    f = np.linspace(0, 1, 41)
    for i, r in enumerate(rects):
        uu, vv = np.meshgrid(r[0] + (r[1] - r[0]) * f, r[2] + (r[3] - r[2]) * f)
        val = s.points(uu.ravel(), vv.ravel()) @ D.T
        assert np.all(val >= lo[i] - 1e-15) and np.all(val <= hi[i] + 1e-15)
        if i >= 20:   # the Bezier hull of a small piece is close to the surface
            slack = 1e-2 * np.linalg.norm(D, axis=1)
            assert np.all(hi[i] - lo[i] <= val.max(0) - val.min(0) + slack)
    plo, phi = s.paired_extent(D[rng.integers(0, 5, 40)], rects)
    assert np.all(np.isfinite(plo)) and np.all(plo <= phi)


# ---------------------------------------------------------------------------
# verdicts and distances
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("g", [1e-6, -1e-6])
def test_grazing_verdicts_equal_the_analytic_ones(kind, g):
    nurbs, analytic, other = placement(kind, g, seed=KINDS.index(kind))
    want = check_solids(analytic, other, VERDICT)
    got = check_solids(nurbs, other, VERDICT)
    assert want.colliding == (g < 0)
    assert got.colliding == want.colliding and got.kind == want.kind


def test_traced_curves_lie_on_both_surfaces():
    # the NURBS cylinder (radius 1) 0.05 into the box's top face: the curves
    # run where the side cuts the top face and the side faces' upper band;
    # every point is on the side (radius 1) and on the box's boundary
    nurbs, _, box = placement("cylinder", -0.05, seed=2)
    res = check_solids(nurbs, box)
    assert res.colliding and not res.touching and res.polylines
    inv_a, inv_b = nurbs.pose.inverse(), box.pose.inverse()
    tol = 1e-9 * max(nurbs.size, box.size)          # the tracer's corrector tolerance
    for line in res.polylines:
        xa, xb = inv_a.apply(line), inv_b.apply(line)
        assert np.abs(np.hypot(xa[:, 0], xa[:, 1]) - 1.0).max() < tol
        assert np.abs((np.abs(xb) - HALF_BOX).max(axis=1)).max() < tol
        assert np.all(xb[:, 2] >= HALF_BOX[2] - 0.05 - tol)


@pytest.mark.parametrize("kind", ["cylinder", "hole", "pair", "edge"])
def test_distances_contain_the_closed_form(kind):
    g = 1e-6 if kind != "pair" else 0.05
    nurbs, analytic, other = placement(kind, g, seed=7 + KINDS.index(kind))
    size = max(nurbs.size, other.size)
    r = distance(nurbs, other, DistanceRequest(rel=1e-3))
    assert not r.colliding
    # g itself carries the placement's rounding (a few ulps of the size)
    ulps = 8 * np.finfo(float).eps * size
    assert r.lower <= g + ulps and g <= r.upper + ulps
    assert abs(r.upper - g) <= 1e-12 * size
    # the witness points are on the two surfaces, r.upper apart
    assert np.linalg.norm(r.points[0] - r.points[1]) == pytest.approx(r.upper, rel=1e-12)
    if kind == "cylinder":        # and the analytic solid's value is the same
        ra = distance(analytic, other, DistanceRequest(rel=1e-3))
        assert abs(ra.upper - r.upper) <= 1e-12 * size


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**16), log_scale=st.floats(-2.0, 2.0),
       kind=st.sampled_from(["sphere", "box", "torus"]), sign=st.sampled_from([1.0, -1.0]))
def test_rigid_motion_and_scaling_keep_the_verdict(seed, log_scale, kind, sign):
    s = 10.0 ** log_scale
    nurbs, analytic, other = placement(kind, sign * 1e-6 * s, seed, s)
    got = check_solids(nurbs, other, VERDICT)
    assert got.colliding == (sign < 0)
    assert got.colliding == check_solids(analytic, other, VERDICT).colliding


# ---------------------------------------------------------------------------
# meshes for crossval
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["cylinder", "sphere", "box"])
def test_nurbs_solids_tessellate_watertight(name):
    tol = 2e-3
    make, volume, area = {
        "cylinder": (lambda: nurbs_cylinder("c", 0.5, 2.0), np.pi * 0.25 * 2,
                     2 * np.pi * 0.5 * 2 + 2 * np.pi * 0.25),
        "sphere": (lambda: nurbs_sphere("s", 0.8), 4 / 3 * np.pi * 0.8**3, 4 * np.pi * 0.64),
        "box": (lambda: nurbs_box("b", (1.0, 2.0, 0.5)), 1.0, 2 * (2 + 0.5 + 1)),
    }[name]
    mesh = make().tessellate(tol)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert abs(mesh.volume - volume) <= area * tol
    assert mesh.euler_number == 2


def test_crossval_on_a_scene_with_a_nurbs_solid(tmp_path):
    path = tmp_path / "nurbs.usda"
    stage = new_stage(str(path))
    # a NURBS cylinder 0.05 into a box, and a sphere 0.05 clear of the box
    cyl, _, box = placement("cylinder", -0.05, seed=1)
    ball = sphere_solid("/World/Ball", 0.3, pose=box.pose @ Transform.from_translation(
        [0, 0, -HALF_BOX[2] - 0.35]))
    for solid, p in ((cyl, "/World/Cyl"), (box, "/World/Box"), (ball, None)):
        author_solid(stage, solid, p)
    stage.GetRootLayer().Save()
    scene = load_scene(str(path))
    kinds = {s.path: [e.surface.kind for e in s.solid.entities] for s in scene.solids}
    assert set(kinds["/World/Cyl"]) == {"nurbs"}
    run = crossval(scene, (0.01,), progress=False)
    pairs = {frozenset((p.a, p.b)): p for p in run.frames[0].pairs}
    hit = pairs[frozenset(("/World/Cyl", "/World/Box"))]
    assert hit.exact.colliding and hit.mesh[0].colliding
    assert hit.mesh[0].cls == "agree"
