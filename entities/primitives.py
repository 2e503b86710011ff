"""Solids of the common primitives, enveloped by exact entities.

These are the envelopes the scene contract gives native UsdGeom gprims — a
cube by six planar squares, a cylinder by its side and two discs, a cone by
its side and base disc, a capsule by its side and two hemispheres — plus a
sphere, a torus and a plate with drilled holes (negative entities with the
holes' cylindrical walls). All are centred on the solid's origin, axis z.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import numpy as np

from .analytic import Cone, Cylinder, Plane, Sphere, Torus
from .convex import (
    BoxSupport,
    CapsuleSupport,
    ConeSupport,
    ConvexSupport,
    CylinderSupport,
    SphereSupport,
)
from .entity import Entity, Sign
from .errors import GeometryError
from .hull import Hull, hull_of_extents
from .mesh import TriangleMesh
from .regions import Loop, Region
from .solid import Solid
from .surface import positive
from .transform import Transform

__all__ = [
    "box_solid",
    "capsule_solid",
    "circle_loop",
    "cone_solid",
    "cylinder_solid",
    "mesh_solid",
    "plate_with_holes",
    "rectangle_loop",
    "sphere_solid",
    "torus_solid",
]

# Frames whose local z is the solid's X, Y or Z axis; cyclic permutations keep
# them right-handed.
_AXIS_FRAMES = {"Z": Transform(np.eye(3)),
                "X": Transform(np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)),
                "Y": Transform(np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], float))}


def rectangle_loop(u0: float, u1: float, v0: float, v1: float) -> Loop:
    """The counter-clockwise rectangle ``[u0, u1] x [v0, v1]``."""
    return Loop([[u0, v0], [u1, v0], [u1, v1], [u0, v1]])


def circle_loop(radius: float, center: Sequence[float] = (0.0, 0.0)) -> Loop:
    """A full circle as two counter-clockwise semicircular arcs (bulge 1)."""
    cx, cy = center
    return Loop([[cx + radius, cy], [cx - radius, cy]], [1.0, 1.0])


def _axis_frame(axis: str) -> Transform:
    """Frame whose local z is the world ``axis`` (X, Y or Z)."""
    if axis not in _AXIS_FRAMES:
        raise GeometryError(f"must be 'X', 'Y' or 'Z' (got {axis!r})", "axis")
    return _AXIS_FRAMES[axis]


def _exact_hull(shape: ConvexSupport) -> Hull:
    """The hull of entities whose extents are the support values of ``shape``."""
    return hull_of_extents(shape.extents, shape.centre)


def _face(name: str, origin, normal, loop: Loop, x_hint=None) -> Entity:
    frame = Transform.from_frame(origin, normal, x_hint)
    return Entity(Plane(), Region(loops=[loop]), name=name, frame=frame)


def box_solid(name: str, size: Sequence[float] = (1.0, 1.0, 1.0),
              pose: Transform | None = None) -> Solid:
    """An axis-aligned box of edge lengths ``size`` by six planar faces."""
    half = np.array([positive(s, "size") / 2 for s in size])
    cvx = BoxSupport(half)
    return Solid.deferred(name, partial(_box_faces, name, half), cvx, _exact_hull(cvx), pose)


def _box_faces(name: str, half: np.ndarray) -> Solid:
    sx, sy, sz = half
    faces = []
    for k, (h, (a, b)) in enumerate(((sx, (sy, sz)), (sy, (sz, sx)), (sz, (sx, sy)))):
        for sgn in (1.0, -1.0):
            n = np.zeros(3)
            n[k] = sgn
            hint = np.zeros(3)
            hint[(k + 1) % 3] = 1.0
            # With x_hint along the next axis the face's (u, v) span (a, b).
            faces.append(_face(f"{name}/{'xyz'[k]}{'Plus' if sgn > 0 else 'Minus'}", n * h, n,
                               rectangle_loop(-a, a, -b, b), hint))
    return Solid(name, faces)


def _disc(name: str, z: float, up: bool, radius: float, frame: Transform) -> Entity:
    rot = Transform() if up else Transform.from_euler("x", np.pi)
    return Entity(Plane(), Region(loops=[circle_loop(radius)]), name=name,
                  frame=frame @ Transform.from_translation([0, 0, z]) @ rot)


def cylinder_solid(name: str, radius: float = 1.0, height: float = 2.0, axis: str = "Z",
                   pose: Transform | None = None) -> Solid:
    """A capped cylinder: side and two discs."""
    r, h = positive(radius, "radius"), positive(height, "height")
    f = _axis_frame(axis)
    # the discs' rects are their bounding squares: the entities' hull is the prism's
    prism = BoxSupport(np.abs(f.matrix3) @ [r, r, h / 2])
    return Solid.deferred(name, partial(_cylinder_entities, name, r, h, f),
                          CylinderSupport(r, h / 2, f.matrix3[:, 2]), _exact_hull(prism), pose)


def _cylinder_entities(name: str, r: float, h: float, f: Transform) -> Solid:
    side = Entity(Cylinder(r), Region(v_range=(-h / 2, h / 2)), name=f"{name}/side", frame=f)
    return Solid(name, [side, _disc(f"{name}/top", h / 2, True, r, f),
                        _disc(f"{name}/bottom", -h / 2, False, r, f)])


def cone_solid(name: str, radius: float = 1.0, height: float = 2.0, axis: str = "Z",
               pose: Transform | None = None) -> Solid:
    """A cone with its base disc at ``-height/2`` and apex at ``+height/2``."""
    r, h = positive(radius, "radius"), positive(height, "height")
    f = _axis_frame(axis)
    cvx, axis = ConeSupport(r, h / 2, f.matrix3[:, 2]), f.matrix3[:, 2]
    base = BoxSupport(np.abs(f.matrix3) @ [r, r, 0.0])      # the base disc's rect
    hull = hull_of_extents(lambda D: np.maximum(cvx.extents(D),
                                                base.extents(D) - h / 2 * (D @ axis)), cvx.centre)
    return Solid.deferred(name, partial(_cone_entities, name, r, h, f), cvx, hull, pose)


def _cone_entities(name: str, r: float, h: float, f: Transform) -> Solid:
    side = Entity(Cone(r, -np.arctan2(r, h)), Region(v_range=(0.0, h)), name=f"{name}/side",
                  frame=f @ Transform.from_translation([0, 0, -h / 2]))
    return Solid(name, [side, _disc(f"{name}/base", -h / 2, False, r, f)])


def sphere_solid(name: str, radius: float = 1.0, pose: Transform | None = None) -> Solid:
    """A sphere: one entity over the whole (u, v) domain."""
    r = positive(radius, "radius")
    cvx = SphereSupport(r)
    return Solid.deferred(name, partial(_sphere_entity, name, r), cvx, _exact_hull(cvx), pose)


def _sphere_entity(name: str, r: float) -> Solid:
    return Solid(name, [Entity(Sphere(r), name=f"{name}/surface")])


def capsule_solid(name: str, radius: float = 0.5, height: float = 1.0, axis: str = "Z",
                  pose: Transform | None = None) -> Solid:
    """A capsule (UsdGeom.Capsule): side of length ``height`` and two hemispheres."""
    r, h = positive(radius, "radius"), positive(height, "height")
    f = _axis_frame(axis)
    cvx = CapsuleSupport(r, h / 2, f.matrix3[:, 2])
    return Solid.deferred(name, partial(_capsule_entities, name, r, h, f), cvx,
                          _exact_hull(cvx), pose)


def _capsule_entities(name: str, r: float, h: float, f: Transform) -> Solid:
    side = Entity(Cylinder(r), Region(v_range=(-h / 2, h / 2)), name=f"{name}/side", frame=f)
    caps = [Entity(Sphere(r), Region(v_range=rng), name=f"{name}/{tag}",
                   frame=f @ Transform.from_translation([0, 0, z]))
            for tag, rng, z in (("top", (0.0, np.pi / 2), h / 2),
                                ("bottom", (-np.pi / 2, 0.0), -h / 2))]
    return Solid(name, [side, *caps])


def torus_solid(name: str, major_radius: float = 1.0, minor_radius: float = 0.25,
                pose: Transform | None = None) -> Solid:
    """A ring torus about the z axis."""
    return Solid(name, [Entity(Torus(major_radius, minor_radius), name=f"{name}/surface")],
                 pose)


def plate_with_holes(name: str, size: Sequence[float] = (2.0, 1.0), thickness: float = 0.2,
                     holes: Sequence[tuple[float, float, float]] = ((0.0, 0.0, 0.2),),
                     pose: Transform | None = None) -> Solid:
    """A plate ``size`` x ``thickness`` with through holes ``(x, y, radius)``.

    The top and bottom faces carry one negative circular entity per hole;
    each hole's wall is a cylindrical entity.
    """
    sx, sy = (positive(s, "size") / 2 for s in size)
    t = positive(thickness, "thickness") / 2
    box = box_solid(name, (2 * sx, 2 * sy, 2 * t))
    ents = list(box.entities)
    for top in [e for e in ents if e.name in (f"{name}/zPlus", f"{name}/zMinus")]:
        for i, (x, y, r) in enumerate(holes):
            c = top.frame.inverse().apply([x, y, top.frame.translation[2]])
            ents.append(Entity(region=Region(loops=[circle_loop(r, c[:2])]),
                               sign=Sign.NEGATIVE, host=top, name=f"{top.name}Hole{i}"))
    for i, (x, y, r) in enumerate(holes):
        ents.append(Entity(Cylinder(r), Region(v_range=(-t, t)), name=f"{name}/wall{i}",
                           frame=Transform.from_translation([x, y, 0.0])))
    return Solid(name, ents, pose)


def mesh_solid(name: str, vertices, triangles, pose: Transform | None = None) -> Solid:
    """A solid of a triangle mesh (solid frame; :class:`entities.mesh.TriangleMesh`
    cleans it): closed when the mesh is, else a surface; its entities are the
    mesh's planar faces, built on first use."""
    return Solid.of_mesh(name, TriangleMesh(vertices, triangles, name), pose)
