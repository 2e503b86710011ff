"""The batched, step-adaptive curve tracer (detector.trace) against closed
forms: a tilted plane through a cylinder (an ellipse of known perimeter), a
plane through a torus's axis (two meridian circles), a curve cut by an
entity's boundary; and through the pair pipeline on the same."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.special import ellipe

from cadlink.detector.core import Context, PosedEntity
from cadlink.detector.pairs import entity_pair
from cadlink.detector.trace import trace_curves
from cadlink.entities import Cylinder, Entity, Plane, Region, Torus, Transform

CTX = Context()


def _plane(pose: Transform, half: float = 10.0) -> PosedEntity:
    return PosedEntity(Entity(Plane(), Region(u_range=(-half, half), v_range=(-half, half))),
                       pose)


def _root(plane: PosedEntity, other: PosedEntity, xyz: np.ndarray, guess: np.ndarray):
    """(u, v, s, t) of a world point on both: the plane's by its inverse pose,
    the other's given (closed form) as ``guess``."""
    uv = plane.world.inverse().apply(xyz[None])[0, :2]
    return np.concatenate([uv, guess])


@pytest.mark.parametrize("tilt", [0.3, 0.9])
def test_plane_cylinder_ellipse(tilt):
    """One closed polyline on both surfaces, its length the ellipse's
    perimeter, from two close roots (a shallow contact's seeds: a small
    first step) in a bounded number of points."""
    r = 1.0
    cyl = PosedEntity(Entity(Cylinder(r), Region(v_range=(-5.0, 5.0))), Transform())
    rot = Rotation.from_rotvec([tilt, 0.0, 0.0]).as_matrix()
    plane = _plane(Transform(rot, np.zeros(3)))
    # the plane z = tan(tilt) y meets the cylinder at angle s: (cos s, sin s, tan(tilt) sin s)
    roots = []
    for s in (0.2, 0.2 + 1e-4):
        p = np.array([np.cos(s), np.sin(s), np.tan(tilt) * np.sin(s)])
        roots.append(_root(plane, cyl, p, np.array([s, p[2]])))
    lines = trace_curves(plane, cyl, np.array(roots), CTX)
    assert len(lines) == 1
    line = lines[0]
    assert np.allclose(line[0], line[-1])                       # closed
    assert len(line) < 600                                      # not root-sized steps
    assert np.max(np.abs(np.hypot(line[:, 0], line[:, 1]) - r)) < 1e-8
    n = rot[:, 2]
    assert np.max(np.abs(line @ n)) < 1e-8
    a = r / np.cos(tilt)                                        # semi-axes a >= b = r
    perimeter = 4 * a * ellipe(1 - (r / a) ** 2)
    length = np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1))
    assert abs(length - perimeter) < 2e-3 * perimeter
    # chords stay near the curve: midpoints within 1 % of the radius
    mid = 0.5 * (line[1:] + line[:-1])
    assert np.max(r - np.hypot(mid[:, 0], mid[:, 1])) < 1e-2 * r


def test_plane_through_torus_axis_two_circles():
    """A plane containing a torus's axis cuts two meridian circles: two
    closed polylines from seeds on both (several per circle), each a circle
    of the minor radius about its centre."""
    R, r = 3.0, 1.0
    torus = PosedEntity(Entity(Torus(R, r)), Transform())
    # the plane y = 0 (its normal along y): the plane's (u, v) -> (u, 0, v)
    plane = _plane(Transform(Rotation.from_rotvec([np.pi / 2, 0, 0]).as_matrix(),
                             np.zeros(3)))
    seeds = []
    for phi in (0.0, np.pi):                    # the two circles at x = +R, -R
        for theta in (0.3, 0.31, 2.0):
            p = np.array([(R + r * np.cos(theta)) * np.cos(phi), 0.0, r * np.sin(theta)])
            seeds.append(_root(plane, torus, p, np.array([theta, phi])))   # u tube, v axis
    lines = trace_curves(plane, torus, np.array(seeds), CTX)
    assert len(lines) == 2
    centres = []
    for line in lines:
        assert np.allclose(line[0], line[-1])
        c = np.array([np.sign(line[0, 0]) * R, 0.0, 0.0])
        assert np.max(np.abs(np.linalg.norm(line - c, axis=1) - r)) < 1e-8
        assert np.max(np.abs(line[:, 1])) < 1e-8
        centres.append(c[0])
    assert sorted(centres) == [-R, R]


def test_open_curve_ends_at_the_boundary():
    """A plane cutting a half cylinder (u in [0, pi]): one open polyline from
    one boundary to the other, marched both ways from a middle root."""
    r = 2.0
    cyl = PosedEntity(Entity(Cylinder(r), Region(u_range=(0.0, np.pi), v_range=(-4.0, 4.0))),
                      Transform())
    plane = _plane(Transform(Rotation.from_rotvec([0.5, 0.0, 0.0]).as_matrix(), np.zeros(3)))
    s = 1.0
    p = np.array([r * np.cos(s), r * np.sin(s), np.tan(0.5) * r * np.sin(s)])
    lines = trace_curves(plane, cyl, _root(plane, cyl, p, np.array([s, p[2]]))[None], CTX)
    assert len(lines) == 1
    line = lines[0]
    assert not np.allclose(line[0], line[-1])
    ends = np.sort(np.arctan2(line[[0, -1], 1], line[[0, -1], 0]))
    # the ends are within a fine step (1/64 of the smaller box) of u = 0 and u = pi
    assert abs(ends[0]) < 0.1 and abs(ends[1] - np.pi) < 0.1
    assert np.max(np.abs(np.hypot(line[:, 0], line[:, 1]) - r)) < 1e-8


def test_pair_pipeline_traces_the_shallow_loop():
    """Two crossed cylinders overlapping by 1e-4 of the radius (the shallow
    penetration the tracer used to cross in thousands of root-sized steps):
    the pair collides, its polylines lie on both surfaces and close."""
    r = 1.0
    a = PosedEntity(Entity(Cylinder(r), Region(v_range=(-3.0, 3.0))), Transform())
    rot = Rotation.from_rotvec([np.pi / 2, 0.0, 0.0]).as_matrix()
    b = PosedEntity(Entity(Cylinder(r), Region(v_range=(-3.0, 3.0))),
                    Transform(rot, np.array([2 * r - 1e-4, 0.0, 0.0])))
    res = entity_pair(a, b, CTX)
    assert res.colliding and not res.touching and res.polylines
    for line in res.polylines:
        assert np.max(np.abs(np.hypot(line[:, 0], line[:, 1]) - r)) < 1e-8
        q = b.world.inverse().apply(line)
        assert np.max(np.abs(np.hypot(q[:, 0], q[:, 1]) - r)) < 1e-8
        assert len(line) < 600
