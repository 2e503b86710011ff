"""The curveRevolution and offset surface kinds against closed forms, finite
differences and brute force; their contract attributes round trip."""

from __future__ import annotations

import numpy as np
import pytest

from cadlink.detector import check_solids
from cadlink.entities import (
    Cone,
    Cylinder,
    Entity,
    GeometryError,
    Nurbs,
    Region,
    Solid,
    Sphere,
    Torus,
    Transform,
    make_surface,
    mapped_attributes,
    sphere_solid,
    surface_attributes,
)
from cadlink.entities.derived import CurveRevolution, Offset, normal_cone, partial_keys

W45 = np.sqrt(0.5)
RNG = np.random.default_rng(17)


def _arcs(center, radius, start, count, plane=(0, 2)):
    """Rational quadratic arcs of 90 deg each (points in 3-D, the circle in the
    coordinate plane ``plane``), from angle ``start``, knots 0..count."""
    pts, wts = [], []
    for i in range(2 * count + 1):
        a = start + i * np.pi / 4
        f = 1.0 if i % 2 == 0 else 1.0 / W45
        p = np.array(center, dtype=float)
        p[plane[0]] += radius * f * np.cos(a)
        p[plane[1]] += radius * f * np.sin(a)
        pts.append(p)
        wts.append(1.0 if i % 2 == 0 else W45)
    knots = [0.0, 0.0, 0.0] + [float(k) for k in range(1, count) for _ in (0, 1)] + [count] * 3
    return knots, np.array(pts), np.array(wts)


def _theta(t, start):
    """Angle and its first two derivatives of the arcs at parameter t
    (each 90 deg arc: theta = phi + 2 atan((2 s - 1) tan(phi / 2)), phi = pi / 4)."""
    j = np.minimum(np.floor(t), 3)
    s = t - j
    k = np.tan(np.pi / 8)
    x = (2 * s - 1) * k
    th = start + j * np.pi / 2 + np.pi / 4 + 2 * np.arctan(x)
    d1 = 4 * k / (1 + x * x)
    d2 = -4 * k * 2 * x * 2 * k / (1 + x * x) ** 2
    return th, d1, d2


def _fd(f, u, v, key, h=1e-5):
    """Central difference of f(u, v) along u (key 'u') or v."""
    if key == "u":
        return (f(u + h, v) - f(u - h, v)) / (2 * h)
    return (f(u, v + h) - f(u, v - h)) / (2 * h)


# --------------------------------------------------------------------------
# curveRevolution
# --------------------------------------------------------------------------
@pytest.mark.parametrize("half_angle", [0.0, 0.4, -0.3])
def test_revolved_line_is_the_cone_and_cylinder(half_angle):
    r0, v0, v1 = 1.3, -0.5, 2.0
    line = [[r0 + v0 * np.tan(half_angle), 0.0, v0], [r0 + v1 * np.tan(half_angle), 0.0, v1]]
    s = CurveRevolution(1, [v0, v0, v1, v1], line)
    ref = Cylinder(r0) if half_angle == 0 else Cone(r0, half_angle)
    u = RNG.uniform(-7, 7, 200)
    v = RNG.uniform(v0, v1, 200)
    a, b = s.evaluate(u, v, 2), ref.evaluate(u, v, 2)
    for name in ("p", "du", "dv", "duu", "duv", "dvv"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12,
                                   err_msg=name)
    # a line revolved: its extents are exact (the analytic cone's), to rounding
    rects = np.column_stack([np.sort(RNG.uniform(-4, 4, (30, 2)), axis=1),
                             np.sort(RNG.uniform(v0, v1, (30, 2)), axis=1)])
    d = RNG.normal(size=(9, 3))
    lo, hi = s.extent(d, rects)
    rlo, rhi = ref.extent(d, rects)
    assert np.all(lo <= rlo + 1e-15) and np.all(hi >= rhi - 1e-15)
    np.testing.assert_allclose(lo, rlo, rtol=0, atol=1e-11)
    np.testing.assert_allclose(hi, rhi, rtol=0, atol=1e-11)


def test_revolved_semicircle_is_the_sphere():
    R = 2.5
    knots, pts, wts = _arcs([0, 0, 0], R, -np.pi / 2, 2)
    s = CurveRevolution(2, knots, pts, wts)
    sph = Sphere(R)
    u = RNG.uniform(0, 2 * np.pi, 300)
    t = RNG.uniform(0, 2, 300)
    th, d1, d2 = _theta(t, -np.pi / 2)
    a, b = s.evaluate(u, t, 2), sph.evaluate(u, th, 2)
    d1, d2 = d1[:, None], d2[:, None]
    np.testing.assert_allclose(a.p, b.p, atol=1e-12)
    np.testing.assert_allclose(a.du, b.du, atol=1e-12)
    np.testing.assert_allclose(a.dv, b.dv * d1, atol=1e-12)
    np.testing.assert_allclose(a.duu, b.duu, atol=1e-12)
    np.testing.assert_allclose(a.duv, b.duv * d1, atol=1e-12)
    np.testing.assert_allclose(a.dvv, b.dvv * d1 ** 2 + b.dv * d2, atol=1e-11)
    # the whole sphere's box is exact: the poles and the equator's corners are control points
    lo, hi = s.extent(np.eye(3), [[0, 2 * np.pi, 0, 2]])
    np.testing.assert_allclose(hi[0], [R, R, R], rtol=1e-12)
    np.testing.assert_allclose(lo[0], [-R, -R, -R], rtol=1e-12)


def test_revolved_circle_is_the_torus_and_wraps():
    R, r = 3.0, 0.8
    knots, pts, wts = _arcs([R, 0, 0], r, 0.0, 4)
    s = CurveRevolution(2, knots, pts, wts, curve_periodic=True)
    assert s.periods == (2 * np.pi, 4.0)
    tor = Torus(R, r)
    u = RNG.uniform(-1, 7, 300)
    t = RNG.uniform(0, 4, 300)
    th, d1, d2 = _theta(t, 0.0)
    a, b = s.evaluate(u, t, 2), tor.evaluate(th, u, 2)    # the torus's u is the tube's
    d1, d2 = d1[:, None], d2[:, None]
    np.testing.assert_allclose(a.p, b.p, atol=1e-12)
    np.testing.assert_allclose(a.du, b.dv, atol=1e-12)
    np.testing.assert_allclose(a.dv, b.du * d1, atol=1e-12)
    np.testing.assert_allclose(a.duu, b.dvv, atol=1e-12)
    np.testing.assert_allclose(a.duv, b.duv * d1, atol=1e-12)
    np.testing.assert_allclose(a.dvv, b.duu * d1 ** 2 + b.du * d2, atol=1e-11)
    np.testing.assert_allclose(s.points(u, t + 4.0), a.p, atol=1e-12)   # v wraps
    lo, hi = s.extent([[0, 0, 1.0]], [[0, 1, 0, 4]])
    np.testing.assert_allclose([lo[0, 0], hi[0, 0]], [-r, r], atol=1e-12 * R)


def _skew_curve():
    """A rational cubic space curve, two spans, not in a meridian plane."""
    pts = [[1.0, 0.2, -1.0], [1.6, -0.4, -0.3], [0.7, 0.9, 0.2], [1.4, 0.5, 0.8],
           [0.9, -0.6, 1.5]]
    return CurveRevolution(3, [0, 0, 0, 0, 0.4, 1, 1, 1, 1], pts, [1.0, 0.7, 1.6, 0.9, 1.2])


def test_revolved_space_curve_partials_match_finite_differences():
    s = _skew_curve()
    u = RNG.uniform(0, 2 * np.pi, 40)
    v = RNG.uniform(0.05, 0.95, 40)
    X = s.derivatives(u, v, 4)
    for (a, b) in partial_keys(3):
        f = lambda uu, vv, k=(a, b): s.derivatives(uu, vv, 3)[k]   # noqa: E731
        np.testing.assert_allclose(_fd(f, u, v, "u"), X[(a + 1, b)], atol=2e-7)
        np.testing.assert_allclose(_fd(f, u, v, "v"), X[(a, b + 1)], atol=2e-6)
    ev = s.evaluate(u, v, 3)
    np.testing.assert_array_equal(ev.duuv, X[(2, 1)])
    np.testing.assert_array_equal(ev.dvvv, X[(0, 3)])


def test_revolution_extents_never_below_brute_force():
    s = _skew_curve()
    rects = np.column_stack([np.sort(RNG.uniform(-3, 9, (25, 2)), axis=1),
                             np.sort(RNG.uniform(0, 1, (25, 2)), axis=1)])
    d = RNG.normal(size=(6, 3))
    lo, hi = s.extent(d, rects)
    g = np.linspace(0, 1, 60)
    for i, (u0, u1, v0, v1) in enumerate(rects):
        U, V = np.meshgrid(u0 + (u1 - u0) * g, v0 + (v1 - v0) * g)
        vals = s.points(U.ravel(), V.ravel()) @ d.T
        assert np.all(lo[i] <= vals.min(0)) and np.all(hi[i] >= vals.max(0))
        # and not loose: within the net's reach of the samples
        assert np.all(hi[i] - vals.max(0) < 0.5 * np.linalg.norm(d, axis=1))


def test_paired_extent_is_the_diagonal():
    s = _skew_curve()
    rects = np.column_stack([np.sort(RNG.uniform(-3, 9, (15, 2)), axis=1),
                             np.sort(RNG.uniform(0, 1, (15, 2)), axis=1)])
    d = RNG.normal(size=(15, 3))
    lo, hi = s.extent(d, rects)
    plo, phi = s.paired_extent(d, rects)
    np.testing.assert_array_equal(plo, np.diag(lo))
    np.testing.assert_array_equal(phi, np.diag(hi))
    o = Offset(s, 0.2)
    lo, hi = o.extent(d, rects)
    plo, phi = o.paired_extent(d, rects)
    np.testing.assert_allclose(plo, np.diag(lo), rtol=1e-15)
    np.testing.assert_allclose(phi, np.diag(hi), rtol=1e-15)


def test_revolution_validation_names_the_attribute():
    with pytest.raises(GeometryError) as e:
        CurveRevolution(2, [0, 0, 0, 1, 1, 1], [[1, 0], [1, 1], [0, 1]])
    assert e.value.parameter == "curvePoints"
    with pytest.raises(GeometryError) as e:
        CurveRevolution(2, [0, 0, 1, 1, 1], [[1, 0, 0], [1, 1, 0], [0, 1, 0]])
    assert e.value.parameter == "curveKnots"
    with pytest.raises(GeometryError) as e:
        CurveRevolution(2, [0, 0, 0, 1, 1, 1], [[1, 0, 0], [1, 1, 0], [0, 1, 0]], [1, -1, 1])
    assert e.value.parameter == "curveWeights"
    with pytest.raises(GeometryError) as e:
        CurveRevolution(0, [0, 1, 1], [[1, 0, 0], [1, 1, 0]])
    assert e.value.parameter == "curveDegree"
    s = CurveRevolution(1, [0, 0, 1, 1], [[1, 0, 0], [1, 0, 1]])
    both = CurveRevolution(1, [0, 0, 1, 1], [[1, 1, -1], [-1, -1, 1]])   # through the axis
    both.check_rect([0, 2 * np.pi, 0, 0.5])                  # up to the apex: allowed
    with pytest.raises(GeometryError) as e:
        both.check_rect([0, 2 * np.pi, 0.2, 0.7])
    assert e.value.parameter == "vRange"
    knots, pts, wts = _arcs([0, 0, 0], 1.0, -np.pi / 2, 2)
    CurveRevolution(2, knots, pts, wts).check_rect([0, 2 * np.pi, 0, 2])   # poles touch
    knots, pts, wts = _arcs([0.5, 0, 0], 1.0, 0.0, 4)          # a circle across the axis
    with pytest.raises(GeometryError):
        CurveRevolution(2, knots, pts, wts).check_rect([0, 1, 0, 4])
    _skew_curve().check_rect([0, 1, 0, 1])                    # not in a meridian plane
    with pytest.raises(GeometryError) as e:
        s.check_rect([0, 1, 0, 1.5])
    assert e.value.parameter == "vRange"
    with pytest.raises(GeometryError) as e:
        s.check_rect([0, 7, 0, 1])
    assert e.value.parameter == "uRange"


# --------------------------------------------------------------------------
# offset
# --------------------------------------------------------------------------
def _plane_nurbs():
    """The plane z = 0.3, as a degree (2, 3) B-spline with a non-linear
    parametrization (uneven control spacing)."""
    xs = np.array([0.0, 0.2, 1.1, 1.5])
    ys = np.array([0.0, 0.1, 0.5, 1.4, 2.0])
    net = np.array([[[x, y + 0.3 * x, 0.3] for y in ys] for x in xs])
    return Nurbs(2, 3, [0, 0, 0, 0.5, 1, 1, 1], [0, 0, 0, 0, 0.6, 1, 1, 1, 1], net)


def _cylinder_nurbs(radius):
    """A NURBS cylinder (rational quadratic circle in u, ccw; a line in v):
    its normal b_u x b_v points outward."""
    knots, pts, wts = _arcs([0, 0, 0], radius, 0.0, 4, plane=(0, 1))
    net = np.stack([pts + np.array([0, 0, -1.0]), pts + np.array([0, 0, 2.0])], axis=1)
    w = np.stack([wts, wts], axis=1)
    return Nurbs(2, 1, knots, [0, 0, 1, 1], net, w, u_periodic=True)


@pytest.mark.parametrize("d", [0.25, -0.1])
def test_offset_of_a_plane_is_the_shifted_plane(d):
    b = _plane_nurbs()
    o = Offset(b, d)
    u, v = RNG.uniform(0, 1, 200), RNG.uniform(0, 1, 200)
    X, B = o.derivatives(u, v, 3), b.derivatives(u, v, 3)
    np.testing.assert_allclose(X[(0, 0)], B[(0, 0)] + [0, 0, d], atol=1e-12)
    for k in partial_keys(3)[1:]:
        np.testing.assert_allclose(X[k], B[k], atol=1e-12, err_msg=str(k))
    lo, hi = o.extent([[0, 0, 1.0]], [[0, 1, 0, 1]])
    assert lo[0, 0] <= 0.3 + d <= hi[0, 0]
    assert hi[0, 0] - lo[0, 0] <= 2 * abs(d) * (1 + 1e-12) + 1e-12


@pytest.mark.parametrize("d", [0.3, -0.4])
def test_offset_of_a_cylinder_is_the_cylinder_of_radius_r_plus_d(d):
    r = 1.2
    o = Offset(_cylinder_nurbs(r), d)
    ref = _cylinder_nurbs(r + d)      # the same parametrization, radius r + d
    assert o.periods == ref.periods
    u, v = RNG.uniform(-1, 5, 300), RNG.uniform(0, 1, 300)
    X, Y = o.derivatives(u, v, 2), ref.derivatives(u, v, 2)
    for k in partial_keys(2):
        np.testing.assert_allclose(X[k], Y[k], atol=1e-12, err_msg=str(k))
    ev = o.evaluate(u, v, 2)
    np.testing.assert_allclose(np.hypot(ev.p[:, 0], ev.p[:, 1]), r + d, rtol=1e-13)
    # the analytic cylinder of radius r + d has the same normal and point at the same angle
    ang = np.arctan2(ev.p[:, 1], ev.p[:, 0])
    np.testing.assert_allclose(ev.p, Cylinder(r + d).points(ang, ev.p[:, 2]), atol=1e-12)


def _wavy_patch():
    """A rational bicubic patch with two spans each way, curved."""
    rng = np.random.default_rng(5)
    g = np.linspace(0, 1, 5)
    net = np.array([[[x, y, 0.3 * np.sin(3 * x + 2 * y)] for y in g] for x in g])
    net += rng.normal(scale=0.05, size=net.shape)
    w = rng.uniform(0.6, 1.5, (5, 5))
    k = [0, 0, 0, 0, 0.45, 1, 1, 1, 1]
    return Nurbs(3, 3, k, k, net, w)


@pytest.mark.parametrize("basis", ["patch", "revolution"])
def test_offset_partials_match_finite_differences(basis):
    b = _wavy_patch() if basis == "patch" else _skew_curve()
    o = Offset(b, 0.15)
    u = RNG.uniform(0.05, 0.95, 40)
    v = RNG.uniform(0.05, 0.95, 40)
    X = o.derivatives(u, v, 3)
    for (a, c) in partial_keys(2):
        f = lambda uu, vv, k=(a, c): o.derivatives(uu, vv, 2)[k]   # noqa: E731
        np.testing.assert_allclose(_fd(f, u, v, "u"), X[(a + 1, c)], atol=1e-5)
        np.testing.assert_allclose(_fd(f, u, v, "v"), X[(a, c + 1)], atol=1e-5)
    # the offset point is at distance d from the basis along the basis normal
    np.testing.assert_allclose(o.points(u, v) - b.points(u, v), 0.15 * b.normals(u, v),
                               atol=1e-13)
    ev = o.evaluate(u, v, 3)
    np.testing.assert_array_equal(ev.duuu, X[(3, 0)])


def test_offset_extents_never_below_brute_force():
    o = Offset(_wavy_patch(), -0.2)
    rects = np.column_stack([np.sort(RNG.uniform(0, 1, (20, 2)), axis=1),
                             np.sort(RNG.uniform(0, 1, (20, 2)), axis=1)])
    d = RNG.normal(size=(5, 3))
    lo, hi = o.extent(d, rects)
    g = np.linspace(0, 1, 40)
    for i, (u0, u1, v0, v1) in enumerate(rects):
        U, V = np.meshgrid(u0 + (u1 - u0) * g, v0 + (v1 - v0) * g)
        vals = o.points(U.ravel(), V.ravel()) @ d.T
        assert np.all(lo[i] <= vals.min(0)) and np.all(hi[i] >= vals.max(0))


def test_offset_is_nan_where_the_basis_normal_is_undefined():
    knots, pts, wts = _arcs([0, 0, 0], 1.0, -np.pi / 2, 2)
    o = Offset(CurveRevolution(2, knots, pts, wts), 0.1)
    X = o.derivatives([0.3, 0.3], [0.0, 1.0], 2)     # the pole, the equator
    assert np.all(np.isnan(X[(0, 0)][0])) and np.all(np.isnan(X[(1, 1)][0]))
    np.testing.assert_allclose(np.linalg.norm(X[(0, 0)][1]), 1.1, rtol=1e-14)


def test_offset_refuses_bases_without_derivatives():
    with pytest.raises(GeometryError) as e:
        Offset(Cylinder(1.0), 0.1)
    assert e.value.parameter == "basis:surface"
    with pytest.raises(GeometryError) as e:
        Offset(_plane_nurbs(), float("nan"))
    assert e.value.parameter == "offsetDistance"


def test_order_three_only_where_the_surface_has_it():
    with pytest.raises(ValueError):
        Cylinder(1.0).evaluate(0.1, 0.2, 3)
    ev = _wavy_patch().evaluate([[0.2, 0.4]], [[0.3, 0.7]], 3)
    assert ev.dvvv.shape == (1, 2, 3) and ev.duu.shape == (1, 2, 3)
    assert Cylinder(1.0).evaluate(0.1, 0.2, 2).duuu is None


# --------------------------------------------------------------------------
# the contract
# --------------------------------------------------------------------------
def test_contract_attributes_round_trip():
    for s in (_skew_curve(), Offset(_wavy_patch(), 0.3), Offset(_skew_curve(), -0.1)):
        a = surface_attributes(s)
        t = make_surface(s.kind, a)
        assert t == s and t != make_surface("curveRevolution", surface_attributes(
            CurveRevolution(1, [0, 0, 1, 1], [[1, 0, 0], [1, 0, 1]])))
        u, v = RNG.uniform(0.1, 0.9, 10), RNG.uniform(0.1, 0.9, 10)
        np.testing.assert_array_equal(t.points(u, v), s.points(u, v))
    a = surface_attributes(Offset(_wavy_patch(), 0.3))
    assert a["basis:surface"] == "nurbs" and "basis:uKnots" in a


@pytest.mark.parametrize("change, attribute", [
    ({"basis:surface": "cylinder"}, "basis:surface"),
    ({"basis:surface": None}, "basis:surface"),
    ({"basis:uKnots": [0, 1, 0.5, 1, 1, 1, 1, 1, 1]}, "basis:uKnots"),
    ({"basis:weights": [-1.0] * 25}, "basis:weights"),
    ({"offsetDistance": None}, "offsetDistance"),
    ({"offsetDistance": "far"}, "offsetDistance"),
])
def test_offset_contract_errors_name_the_attribute(change, attribute):
    a = surface_attributes(Offset(_wavy_patch(), 0.3))
    a.update(change)
    with pytest.raises(GeometryError) as e:
        make_surface("offset", a)
    assert e.value.parameter == attribute


def test_uniform_scale_maps_the_new_kinds_and_others_refuse():
    frame = Transform.identity()
    for s in (_skew_curve(), Offset(_wavy_patch(), 0.3), Offset(_skew_curve(), 0.2)):
        a = surface_attributes(s)
        out, new_frame = mapped_attributes(s.kind, a, frame, 2.5 * np.eye(3))
        t = make_surface(s.kind, out)
        u, v = RNG.uniform(0.1, 0.9, 10), RNG.uniform(0.1, 0.9, 10)
        np.testing.assert_allclose(new_frame.apply(t.points(u, v)), 2.5 * s.points(u, v),
                                   atol=1e-12)
        with pytest.raises(GeometryError):
            mapped_attributes(s.kind, a, frame, np.diag([1.0, 1.0, 2.0]))


@pytest.mark.parametrize("basis", ["patch", "revolution", "cylinder"])
def test_normal_cones_hold_every_normal_and_shrink(basis):
    b = {"patch": _wavy_patch, "revolution": _skew_curve,
         "cylinder": lambda: _cylinder_nurbs(1.0)}[basis]()
    u0, v0 = RNG.uniform(0, 0.9, 40), RNG.uniform(0, 0.9, 40)
    for size in (0.1, 0.01):
        rects = np.column_stack([u0, u0 + size, v0, v0 + size])
        axis, half = normal_cone(b, rects)
        g = np.linspace(0, 1, 12)
        for i, (a0, a1, c0, c1) in enumerate(rects):
            U, V = np.meshgrid(a0 + (a1 - a0) * g, c0 + (c1 - c0) * g)
            n = b.normals(U.ravel(), V.ravel())
            ang = np.arctan2(np.linalg.norm(np.cross(n, axis[i]), axis=1), n @ axis[i])
            assert np.all(ang <= half[i])
        assert np.median(half) < 40 * size          # tightens with the rectangle


def test_offset_extents_tighten_under_subdivision():
    o = Offset(_wavy_patch(), 0.3)
    rect = np.array([[0.4, 0.41, 0.5, 0.51]])
    n = o.basis.normals(0.405, 0.505)
    lo, hi = o.extent(n[None], rect)
    assert hi[0, 0] - lo[0, 0] < 0.05 * 0.3         # not the 2 |d| of a plain inflation


def _torus_pair():
    knots, pts, wts = _arcs([3.0, 0, 0], 0.8, 0.0, 4)
    nurbs = Solid("N", [Entity(CurveRevolution(2, knots, pts, wts, curve_periodic=True),
                               Region())])
    return nurbs, Solid("A", [Entity(Torus(3.0, 0.8), Region())])


def test_revolved_circle_gives_the_torus_verdicts():
    nurbs, exact = _torus_pair()
    rng = np.random.default_rng(8)
    ball = sphere_solid("B", 0.5)
    for gap in (-0.02, 0.02, -0.002, 0.002):
        th, ph = rng.uniform(0, 2 * np.pi, 2)
        rad = 1.3 + gap
        c = [(3 + rad * np.cos(ph)) * np.cos(th), (3 + rad * np.cos(ph)) * np.sin(th),
             rad * np.sin(ph)]
        pose = Transform.from_translation(c)
        a = check_solids(nurbs, ball, None, Transform(), pose).colliding
        b = check_solids(exact, ball, None, Transform(), pose).colliding
        assert a == b == (gap < 0)


def test_offset_cylinder_gives_the_cylinder_verdicts():
    off = Solid("O", [Entity(Offset(_cylinder_nurbs(1.2), 0.3), Region(v_range=(0, 1)))],
                closed=False)
    exact = Solid("C", [Entity(Cylinder(1.5), Region(v_range=(-1, 2)))], closed=False)
    ball = sphere_solid("B", 0.4)
    for th, gap in ((0.3, -0.01), (2.0, 0.01)):
        pose = Transform.from_translation([(1.9 + gap) * np.cos(th), (1.9 + gap) * np.sin(th),
                                           0.5])
        a = check_solids(off, ball, None, Transform(), pose).colliding
        b = check_solids(exact, ball, None, Transform(), pose).colliding
        assert a == b == (gap < 0)


# --------------------------------------------------------------------------
# OpenCASCADE: the same parametrizations (what the STEP importer maps to)
# --------------------------------------------------------------------------
def _occ_knots(knots):
    from OCP.collections import Array1_double, Array1_int
    k, m = np.unique(np.asarray(knots, dtype=float), return_counts=True)
    K, M = Array1_double(1, len(k)), Array1_int(1, len(k))
    for i, (a, b) in enumerate(zip(k, m, strict=True)):
        K.SetValue(i + 1, float(a))
        M.SetValue(i + 1, int(b))
    return K, M


def _occ_d2(surface, u, v) -> list[np.ndarray]:
    from OCP.gp import gp_Pnt, gp_Vec
    out = []
    for a, b in zip(u, v, strict=True):
        p, vs = gp_Pnt(), [gp_Vec() for _ in range(5)]
        surface.D2(float(a), float(b), p, *vs)       # p, du, dv, duu, dvv, duv
        out.append([p.Coord(), vs[0].Coord(), vs[1].Coord(), vs[2].Coord(), vs[4].Coord(),
                    vs[3].Coord()])
    return list(np.array(out).transpose(1, 0, 2))


def _ours_d2(surface, u, v) -> list[np.ndarray]:
    X = surface.derivatives(u, v, 2)
    return [X[k] for k in partial_keys(2)]


def test_curve_revolution_is_occts_surface_of_revolution():
    pytest.importorskip("OCP")
    from OCP.collections import Array1_double, Array1_gp_Pnt
    from OCP.Geom import Geom_BSplineCurve, Geom_SurfaceOfRevolution
    from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt
    s = _skew_curve()
    c = s.curve
    P, W = Array1_gp_Pnt(1, len(c.weights)), Array1_double(1, len(c.weights))
    for i, (p, w) in enumerate(zip(c.control_points, c.weights, strict=True)):
        P.SetValue(i + 1, gp_Pnt(*map(float, p)))
        W.SetValue(i + 1, float(w))
    occ = Geom_SurfaceOfRevolution(Geom_BSplineCurve(P, W, *_occ_knots(c.knots), c.degree),
                                   gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)))
    u, v = RNG.uniform(0, 2 * np.pi, 40), RNG.uniform(0, 1, 40)
    for a, b in zip(_ours_d2(s, u, v), _occ_d2(occ, u, v), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("d", [0.15, -0.2])
def test_offset_is_occts_offset_surface(d):
    pytest.importorskip("OCP")
    from OCP.collections import Array2_double, Array2_gp_Pnt
    from OCP.Geom import Geom_BSplineSurface, Geom_OffsetSurface
    from OCP.gp import gp_Pnt
    b = _wavy_patch()
    net, w = b.net, b.homogeneous[..., 3]
    nu, nv = net.shape[:2]
    P, W = Array2_gp_Pnt(1, nu, 1, nv), Array2_double(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            P.SetValue(i + 1, j + 1, gp_Pnt(*map(float, net[i, j])))
            W.SetValue(i + 1, j + 1, float(w[i, j]))
    UK, UM = _occ_knots(b.u_knots)
    VK, VM = _occ_knots(b.v_knots)
    occ = Geom_OffsetSurface(Geom_BSplineSurface(P, W, UK, VK, UM, VM, 3, 3), d)
    u, v = RNG.uniform(0.02, 0.98, 40), RNG.uniform(0.02, 0.98, 40)
    for a, c in zip(_ours_d2(Offset(b, d), u, v), _occ_d2(occ, u, v), strict=True):
        np.testing.assert_allclose(a, c, atol=1e-12)
