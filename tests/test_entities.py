"""Entities and solids: construction rules, periodic regions, the combined
indicator on the paper's four-entity example, bounds under random poses."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scenes import paper_four_entities
from scipy.spatial.transform import Rotation

from cadlink.entities import (
    Bicubic,
    Catenoid,
    Cone,
    Cylinder,
    Entity,
    GeometryError,
    Loop,
    Plane,
    Region,
    Revolution,
    Ruled,
    Solid,
    Sphere,
    Torus,
    Transform,
    box_solid,
    circle_loop,
    combined_indicator,
    make_entity,
    make_surface,
    plate_with_holes,
    rectangle_loop,
    surface_attributes,
)
from cadlink.entities.registry import SURFACES

# ---------------------------------------------------------------- construction


def test_unbounded_directions_need_a_range():
    with pytest.raises(GeometryError) as err:
        Entity(Cylinder(1.0), name="/W/peg/side")
    assert err.value.parameter == "vRange" and err.value.entity == "/W/peg/side"
    with pytest.raises(GeometryError) as err:
        Entity(Plane(), Region(u_range=(0, 1)), name="p")
    assert err.value.parameter == "vRange"
    # loops bound every direction
    Entity(Cylinder(1.0), Region(loops=[rectangle_loop(0, 1, 0, 1)]))


def test_defaults_fill_missing_ranges():
    e = Entity(Sphere(2.0))
    np.testing.assert_allclose(e.rect, [0, 2 * np.pi, -np.pi / 2, np.pi / 2])
    e = Entity(Cylinder(1.0), Region(v_range=(-1, 2)))
    np.testing.assert_allclose(e.rect, [0, 2 * np.pi, -1, 2])
    assert e.kind == "I"
    assert Entity(Plane(), Region(loops=[circle_loop(1.0)])).kind == "II"


def test_negative_entity_rules():
    host = Entity(Plane(), Region(loops=[rectangle_loop(-1, 1, -1, 1)]), name="top")
    hole = Entity(region=Region(loops=[circle_loop(0.2)]), sign="negative", host=host,
                  name="hole")
    assert hole.surface is host.surface and hole.frame is host.frame
    with pytest.raises(GeometryError) as err:
        Entity(Plane(), Region(loops=[circle_loop(0.2)]), sign="negative", name="h")
    assert err.value.parameter == "host" and err.value.entity == "h"
    with pytest.raises(GeometryError) as err:       # not on the host's surface
        Entity(Cylinder(1.0), Region(v_range=(0, 1)), sign="negative", host=host, name="h")
    assert err.value.parameter == "host"
    with pytest.raises(GeometryError) as err:       # host must be positive
        Entity(region=Region(loops=[circle_loop(0.1)]), sign="negative", host=hole)
    assert err.value.parameter == "host"
    with pytest.raises(GeometryError) as err:
        Entity(Plane(), Region(loops=[circle_loop(0.1)]), sign="sideways")
    assert err.value.parameter == "sign"
    # a solid must hold the host of each of its negative entities
    with pytest.raises(GeometryError) as err:
        Solid("S", [hole])
    assert err.value.parameter == "host"
    s = Solid("S", [host, hole])
    assert s.holes(host) == (hole,) and s.positives == (host,) and s.negatives == (hole,)


def test_equal_surface_counts_as_same_surface():
    host = Entity(Cylinder(1.0), Region(v_range=(0, 2)))
    Entity(Cylinder(1.0), Region(loops=[circle_loop(0.1, (1, 1))]), sign="negative", host=host)


def test_region_may_not_span_more_than_a_period():
    with pytest.raises(GeometryError) as err:
        Entity(Cylinder(1.0), Region(u_range=(0, 7), v_range=(0, 1)), name="c")
    assert err.value.parameter == "uRange"


def test_registry_round_trip_and_errors():
    params = {
        "plane": {}, "cylinder": {"radius": 1.5}, "cone": {"radius": 1.0, "halfAngle": 0.2},
        "sphere": {"radius": 2.0}, "torus": {"majorRadius": 2.0, "minorRadius": 0.5},
        "catenoid": {"a": 0.5},
        "revolution": {"profileParams": [0, 1, 2, 3], "profile": [[1, 0], [2, 1], [1.5, 2],
                                                                   [1, 3]]},
        "ruled": {"ruledParams": [0, 1, 2], "directrix": [[0, 0, 0], [1, 0, 0], [2, 1, 0]],
                  "director": [[0, 0, 1], [0, 0, 1], [0, 0.5, 1]]},
        "bicubic": {"controlPoints": np.arange(48.0).reshape(16, 3).tolist(),
                    "basis": "bezier"},
        "nurbs": {"uDegree": 1, "vDegree": 1, "uKnots": [0, 0, 1, 1], "vKnots": [0, 0, 1, 1],
                  "points": [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 1]]},
        "curveRevolution": {"curveDegree": 1, "curveKnots": [0, 0, 1, 1],
                            "curvePoints": [[1, 0, 0], [2, 0, 1]]},
        "offset": {"offsetDistance": 0.1, "basis:surface": "curveRevolution",
                   "basis:curveDegree": 1, "basis:curveKnots": [0, 0, 1, 1],
                   "basis:curvePoints": [[1, 0, 0], [2, 0, 1]]},
    }
    assert set(params) == set(SURFACES)
    for kind, attrs in params.items():
        s = make_surface(kind, attrs)
        assert s.kind == kind
        assert make_surface(kind, surface_attributes(s)) == s
    with pytest.raises(GeometryError) as err:
        make_surface("spline", {})
    assert err.value.parameter == "surface"
    with pytest.raises(GeometryError) as err:
        make_surface("torus", {"majorRadius": 1.0})
    assert err.value.parameter == "minorRadius"


def test_make_entity_names_the_prim():
    with pytest.raises(GeometryError) as err:
        make_entity("/World/Plate/top", {"surface": "plane", "loops:points": [[0, 0], [1, 0]],
                                         "loops:counts": [2]})
    assert err.value.entity == "/World/Plate/top"
    assert err.value.parameter.startswith("loops")
    assert "/World/Plate/top" in str(err.value)
    e = make_entity("/W/S/f", {"surface": "plane", "loops:points": [[0, 0], [1, 0], [1, 1]],
                               "loops:counts": [3], "loops:bulges": [0, 0, 0.3]})
    assert e.kind == "II"


# ---------------------------------------------------------------- periodic regions


def test_periodic_region_across_the_seam():
    """A window on a cylinder straddling u = 0 contains points given with any
    representative of their angle."""
    e = Entity(Cylinder(1.0), Region(loops=[rectangle_loop(-0.5, 0.5, 0, 1)]))
    u = np.array([0.2, -0.2, 2 * np.pi - 0.2, 4 * np.pi + 0.2, 1.0, np.pi])
    inside = e.contains(np.column_stack([u, np.full(6, 0.5)]))
    np.testing.assert_array_equal(inside, [True, True, True, True, False, False])


def test_closed_range_boundary_survives_wrapping():
    e = Entity(Cylinder(1.0), Region(u_range=(0.0, 1.0), v_range=(0, 1)))
    pts = np.array([[-1e-12, 0.5], [1 + 1e-12, 0.5], [-1e-6, 0.5], [2 * np.pi, 0.5]])
    np.testing.assert_array_equal(e.contains(pts), [True, True, False, True])


def test_full_period_seam_is_not_a_boundary_of_a_hole():
    """A band cut right round a cylinder: points on the seam u = 0 are in the
    band (open convention applies to its real edges v = 0.4, 0.6 only)."""
    host = Entity(Cylinder(1.0), Region(v_range=(0, 1)))
    band = Entity(region=Region(u_range=(0, 2 * np.pi), v_range=(0.4, 0.6)), sign="negative",
                  host=host)
    pts = np.array([[0.0, 0.5], [2 * np.pi, 0.5], [3.0, 0.5], [3.0, 0.4], [3.0, 0.7]])
    np.testing.assert_array_equal(band.contains(pts), [True, True, True, False, False])
    np.testing.assert_array_equal(host.material(pts, [band]), [0, 0, 0, 1, 1])


def test_torus_doubly_periodic_patch():
    e = Entity(Torus(2.0, 0.5), Region(u_range=(-0.3, 0.3), v_range=(6.0, 6.5)))
    pts = np.array([[0.0, 6.2], [2 * np.pi, 6.2 - 2 * np.pi], [0.0, 0.1], [1.0, 6.2]])
    np.testing.assert_array_equal(e.contains(pts), [True, True, True, False])


# ---------------------------------------------------------------- the paper's example


def _plane_crossings(entity, other_frame):
    """Points where the straight edges of ``entity``'s loops cross the plane
    z = 0 of ``other_frame`` (both frames in world coordinates)."""
    out = []
    to_other = other_frame.inverse() @ entity.frame
    for loop in entity.region.loops:
        a = to_other.apply(np.column_stack([loop.points, np.zeros(len(loop))]))
        b = np.roll(a, -1, axis=0)
        cross = (a[:, 2] * b[:, 2]) < 0
        t = a[cross, 2] / (a[cross, 2] - b[cross, 2])
        out.append(other_frame.apply(a[cross] + t[:, None] * (b[cross] - a[cross])))
    return np.vstack(out)


def test_paper_four_entity_example():
    """Sec. 3.1, Fig. 3–4: solid 1 has positive entity 1 and negative entity 2 on
    plane Ω1, solid 2 positive entity 3 and negative entity 4 on Ω2. Along the
    planes' common line the boundary crossings p1..p8 come in the paper's order
    (c3, c1, c4, c2, c4, c3, c2, c1); at s1 = mid(p1, p2) the combined
    indicator is 0, at s2 = mid(p2, p3) it is 1, and s2's segment is the only
    interfering one."""
    e1, e2, e3, e4 = paper_four_entities()
    crossings = {}
    for ent, other in ((e1, e3.frame), (e2, e3.frame), (e3, e1.frame), (e4, e1.frame)):
        for p in _plane_crossings(ent, other):
            crossings[round(float(p[1]), 12)] = ent.name
    ys = np.array(sorted(crossings))
    assert [crossings[y] for y in ys] == ["3", "1", "4", "2", "4", "3", "2", "1"]
    mids = 0.5 * (ys[:-1] + ys[1:])
    pts = np.column_stack([np.zeros_like(mids), mids, np.zeros_like(mids)])

    def zeta(ent):
        return ent.indicator(ent.frame.inverse().apply(pts)[:, :2])

    z1, z2, z3, z4 = (zeta(e) for e in (e1, e2, e3, e4))
    assert (z1[0], z2[0], z3[0], z4[0]) == (0, 0, 1, 0)           # s1
    assert (z1[1], z2[1], z3[1], z4[1]) == (1, 0, 1, 0)           # s2
    pi = combined_indicator([z1, z3], [z2, z4])
    np.testing.assert_array_equal(pi, [0, 1, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(pi, e1.material(
        e1.frame.inverse().apply(pts)[:, :2], [e2]) * e3.material(
        e3.frame.inverse().apply(pts)[:, :2], [e4]))


def test_boundaries_are_material():
    """A point on a hole's rim is material; a point on the outer edge too."""
    plate = plate_with_holes("P", (2.0, 1.0), 0.2, ((0.0, 0.0, 0.25),))
    top = next(e for e in plate.positives if e.name == "P/zPlus")
    holes = plate.holes(top)
    uv = np.array([[0.25, 0.0], [0.2, 0.0], [0.3, 0.0], [1.0, 0.1], [1.0 + 1e-6, 0.1]])
    np.testing.assert_array_equal(top.material(uv, holes), [1, 0, 1, 1, 0])


# ---------------------------------------------------------------- bounds


def _entity_cases():
    t = np.linspace(0.0, 2.0, 7)
    rng = np.random.default_rng(11)
    loops = [Loop([[0.2, -0.5], [1.5, -0.4], [1.2, 0.8], [0.5, 0.3]], [0.0, 0.4, -0.3, 0.0])]
    return {
        "plane loops": Entity(Plane(), Region(loops=[circle_loop(1.0, (0.5, 0.2))])),
        "cylinder window": Entity(Cylinder(1.2), Region(loops=loops)),
        "sphere cap": Entity(Sphere(1.0), Region(v_range=(0.3, np.pi / 2))),
        "torus patch": Entity(Torus(2.0, 0.6), Region(u_range=(-1, 2), v_range=(4.0, 6.0))),
        "plate": box_solid("B", (1, 2, 3)).positives[0],
        "catenoid band": Entity(Catenoid(0.5), Region(v_range=(-1.0, 0.8))),
        "cone window": Entity(Cone(1.0, 0.3), Region(loops=loops)),
        "revolution": Entity(Revolution(t, np.column_stack([1.2 + 0.4 * np.sin(2 * t), t]))),
        "ruled": Entity(Ruled(t, np.column_stack([np.cos(t), np.sin(t), 0.3 * t]),
                              np.column_stack([0.2 * t, np.ones_like(t), 1 + 0 * t])),
                        Region(v_range=(-0.5, 1.0))),
        "bezier": Entity(Bicubic(rng.normal(size=(16, 3)), "bezier")),
        "hermite": Entity(Bicubic(rng.normal(size=(16, 3)), "hermite")),
    }


CASES = _entity_cases()


@settings(max_examples=80, deadline=None)
@given(name=st.sampled_from(sorted(CASES)),
       rotvec=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       t=st.lists(st.floats(-10, 10), min_size=3, max_size=3),
       a=st.floats(0, 1), b=st.floats(0, 1), c=st.floats(0, 1), d=st.floats(0, 1))
def test_entity_boxes_contain_the_trimmed_surface(name, rotvec, t, a, b, c, d):
    ent = CASES[name]
    pose = Transform(Rotation.from_rotvec(rotvec), t)
    lo, hi = ent.bounds(pose)
    u0, u1, v0, v1 = ent.rect
    uu, vv = np.meshgrid(np.linspace(u0, u1, 80), np.linspace(v0, v1, 80))
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    uv = uv[ent.contains(uv)]
    pts = ent.points(uv[:, 0], uv[:, 1], pose)
    assert np.all(pts >= lo - 1e-9) and np.all(pts <= hi + 1e-9)
    # and any sub-rectangle's box holds its own samples
    ua, ub = sorted((u0 + a * (u1 - u0), u0 + b * (u1 - u0)))
    va, vb = sorted((v0 + c * (v1 - v0), v0 + d * (v1 - v0)))
    slo, shi = ent.bounds(pose, [[ua, ub, va, vb]])
    su, sv = np.meshgrid(np.linspace(ua, ub, 30), np.linspace(va, vb, 30))
    spts = ent.points(su, sv, pose).reshape(-1, 3)
    assert np.all(spts >= slo[0] - 1e-9) and np.all(spts <= shi[0] + 1e-9)


def test_solid_bounds_follow_the_pose():
    s = box_solid("B", (1.0, 2.0, 3.0))
    lo, hi = s.bounds()
    np.testing.assert_allclose(lo, [-0.5, -1, -1.5])
    np.testing.assert_allclose(hi, [0.5, 1, 1.5])
    moved = s.posed(Transform.from_euler("z", 90, degrees=True, translation=[10, 0, 0]))
    lo, hi = moved.bounds()
    np.testing.assert_allclose(lo, [9, -0.5, -1.5], atol=1e-12)
    np.testing.assert_allclose(hi, [11, 0.5, 1.5], atol=1e-12)
    assert s.pose.is_identity                         # the original is untouched


def test_evaluate_through_pose_rotates_derivatives():
    e = Entity(Cylinder(1.0), Region(v_range=(0, 1)),
               frame=Transform.from_euler("x", 90, degrees=True))
    pose = Transform.from_translation([1, 2, 3])
    ev = e.evaluate(0.0, 0.5, order=2, transform=pose)
    np.testing.assert_allclose(ev.p, [2, 2 - 0.5, 3], atol=1e-12)   # v runs along -y
    np.testing.assert_allclose(ev.dv, [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(ev.duu, [-1, 0, 0], atol=1e-12)
