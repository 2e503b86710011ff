"""Scenes shared by several test modules."""

from pxr import Gf, Sdf, UsdPhysics

from cadlink.entities import Entity, Plane, Region, Transform, rectangle_loop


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
