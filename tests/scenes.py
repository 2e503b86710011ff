"""Scenes shared by several test modules."""

import numpy as np
from pxr import Gf, Sdf, UsdPhysics

from cadlink.entities import (
    Entity,
    Nurbs,
    Plane,
    Region,
    Solid,
    Transform,
    circle_loop,
    rectangle_loop,
)


def hinge(stage, path: str, body0: str, body1: str, local_pos1, axis: str = "Z",
          limits: tuple[float, float] | None = None):
    """A UsdPhysics revolute joint at body0's origin, body1's frame at
    ``local_pos1`` from the joint; ``limits`` in degrees."""
    j = UsdPhysics.RevoluteJoint.Define(stage, path)
    j.CreateBody0Rel().SetTargets([Sdf.Path(body0)])
    j.CreateBody1Rel().SetTargets([Sdf.Path(body1)])
    j.CreateLocalPos0Attr(Gf.Vec3f(0, 0, 0))
    j.CreateLocalPos1Attr(Gf.Vec3f(*local_pos1))
    j.CreateAxisAttr(axis)
    if limits is not None:
        j.CreateLowerLimitAttr(limits[0])
        j.CreateUpperLimitAttr(limits[1])
    return j


def paper_four_entities():
    """The paper's Fig. 3–4 example: positive entity 1 with negative entity 2
    on plane Ω1 (z = 0), positive entity 3 with negative entity 4 on Ω2
    (x = 0). Along the common line (the y axis) the boundary crossings are
    p1..p8 = -3 (c3), -2 (c1), -1 (c4), 0 (c2), 1.5 (c4), 2.5 (c3), 2.8 (c2),
    3 (c1); only the segment p2–p3 interferes."""
    f1 = Transform()                                             # Ω1: (u, v) = (x, y)
    f2 = Transform.from_frame([0, 0, 0], [1, 0, 0], [0, 1, 0])   # Ω2: (u, v) = (y, z)
    e1 = Entity(Plane(), Region(loops=[rectangle_loop(-1, 1, -2, 3)]), name="1", frame=f1)
    e2 = Entity(region=Region(loops=[rectangle_loop(-0.5, 0.5, 0, 2.8)]), sign="negative",
                host=e1, name="2")
    e3 = Entity(Plane(), Region(loops=[rectangle_loop(-3, 2.5, -1, 1)]), name="3", frame=f2)
    e4 = Entity(region=Region(loops=[rectangle_loop(-1, 1.5, -0.5, 0.5)]), sign="negative",
                host=e3, name="4")
    return e1, e2, e3, e4


# NURBS twins of the analytic solids (tests/test_nurbs_detector.py explains them)
W = np.sqrt(0.5)
# the unit circle: 9 control points, knots at the quarter turns (t in [0, 4])
CIRCLE_KNOTS = np.array([0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], float)
CIRCLE = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1],
                   [1, 0]], float)
CIRCLE_W = np.array([1, W, 1, W, 1, W, 1, W, 1])
# the half circle from the south pole to the north pole in the (rho, z) plane
HALF_KNOTS = np.array([0, 0, 0, 1, 1, 2, 2, 2], float)
HALF = np.array([[0, -1], [1, -1], [1, 0], [1, 1], [0, 1]], float)
HALF_W = np.array([1, W, 1, W, 1])


def revolved(profile: np.ndarray, weights: np.ndarray, knots: np.ndarray,
             periodic: bool) -> Nurbs:
    """The (rho, z) NURBS profile (u, degree 2) revolved about z (v)."""
    P = np.zeros((len(profile), 9, 3))
    P[..., 0] = profile[:, None, 0] * CIRCLE[None, :, 0]
    P[..., 1] = profile[:, None, 0] * CIRCLE[None, :, 1]
    P[..., 2] = profile[:, None, 1]
    return Nurbs(2, 2, knots, CIRCLE_KNOTS, P, weights[:, None] * CIRCLE_W[None, :],
                 u_periodic=periodic, v_periodic=True)


def nurbs_plane(a: float, b: float, spans: int = 3) -> Nurbs:
    """``(u, v, 0)`` on ``[-a, a] x [-b, b]`` as a degree (3, 2) B-spline with
    uneven interior knots: control points at the Greville abscissae (the mean
    of each point's p interior knots) reproduce the linear map exactly."""
    def basis(p: int, h: float) -> tuple[np.ndarray, np.ndarray]:
        inner = -h + 2 * h * np.sort(np.random.default_rng(spans + p).uniform(0.1, 0.9,
                                                                           spans - 1))
        knots = np.concatenate([np.full(p + 1, -h), inner, np.full(p + 1, h)])
        n = len(knots) - p - 1
        return knots, np.array([knots[i + 1:i + p + 1].mean() for i in range(n)])
    ku, gu = basis(3, a)
    kv, gv = basis(2, b)
    P = np.stack(np.broadcast_arrays(gu[:, None], gv[None, :], 0.0), axis=-1)
    return Nurbs(3, 2, ku, kv, P)


def nurbs_face(name: str, origin, normal, loop, x_hint, a: float, b: float) -> Entity:
    return Entity(nurbs_plane(a, b), Region(loops=[loop]), name=name,
                  frame=Transform.from_frame(origin, normal, x_hint))


def nurbs_box(name: str, size, pose: Transform | None = None) -> Solid:
    """:func:`box_solid` with every face a multi-span NURBS plane."""
    half = np.asarray(size, float) / 2
    faces = []
    for k in range(3):
        a, b = half[(k + 1) % 3], half[(k + 2) % 3]
        for sgn in (1.0, -1.0):
            n = np.zeros(3)
            n[k] = sgn
            hint = np.zeros(3)
            hint[(k + 1) % 3] = 1.0
            tag = f"{'xyz'[k]}{'pos' if sgn > 0 else 'neg'}"
            faces.append(nurbs_face(f"{name}/{tag}", n * half[k], n,
                                    rectangle_loop(-a, a, -b, b), hint, a, b))
    return Solid(name, faces, pose)


def nurbs_cylinder(name: str, r: float, h: float, pose: Transform | None = None) -> Solid:
    """:func:`cylinder_solid` (axis z): the circle x line side, NURBS discs."""
    P = np.zeros((9, 2, 3))
    P[:, :, :2] = r * CIRCLE[:, None]
    P[:, 0, 2], P[:, 1, 2] = -h / 2, h / 2
    side = Nurbs(2, 1, CIRCLE_KNOTS, [0, 0, 1, 1], P, np.repeat(CIRCLE_W[:, None], 2, 1),
                 u_periodic=True)
    ents = [Entity(side, name=f"{name}/side")]
    for tag, z, up in (("top", h / 2, 1.0), ("bottom", -h / 2, -1.0)):
        ents.append(nurbs_face(f"{name}/{tag}", [0, 0, z], [0, 0, up], circle_loop(r),
                               [1.0, 0.0, 0.0], r, r))
    return Solid(name, ents, pose)


def nurbs_sphere(name: str, R: float, pose: Transform | None = None) -> Solid:
    return Solid(name, [Entity(revolved(R * HALF, HALF_W, HALF_KNOTS, False),
                               name=f"{name}/surface")], pose)


def nurbs_torus(name: str, R: float, r: float, pose: Transform | None = None) -> Solid:
    prof = np.column_stack([R + r * CIRCLE[:, 0], r * CIRCLE[:, 1]])
    return Solid(name, [Entity(revolved(prof, CIRCLE_W, CIRCLE_KNOTS, True),
                               name=f"{name}/surface")], pose)
