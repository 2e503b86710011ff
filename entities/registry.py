"""Surfaces by their contract names: build one from attributes, and back.

The scene contract names each surface kind (``cadlink:surface``) and its
attributes (``cadlink:radius``, ``cadlink:halfAngle``, ...). This table is
the one place that maps those names to the Python classes, so that the USD
and STEP code read and write surfaces without knowing their constructors.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .analytic import Catenoid, Cone, Cylinder, Plane, Sphere, Torus
from .bicubic import Bicubic
from .derived import CurveRevolution, Offset
from .entity import Entity
from .errors import GeometryError, entity_context
from .nurbs import Nurbs
from .regions import CURVE_ATTRIBUTES, Region, curves_from_arrays
from .splines import Revolution, Ruled
from .surface import Surface
from .transform import Transform

__all__ = ["BASIS_PREFIX", "OFFSET_BASES", "SURFACES", "make_entity", "make_surface",
           "mapped_attributes", "surface_attributes"]

#: kind -> (class, [(contract attribute, constructor keyword / object attribute,
#: default or None when required)])
SURFACES: dict[str, tuple[type[Surface], list[tuple[str, str, Any]]]] = {
    "plane": (Plane, []),
    "cylinder": (Cylinder, [("radius", "radius", None)]),
    "cone": (Cone, [("radius", "radius", None), ("halfAngle", "half_angle", None)]),
    "sphere": (Sphere, [("radius", "radius", None)]),
    "torus": (Torus, [("majorRadius", "major_radius", None),
                      ("minorRadius", "minor_radius", None)]),
    "catenoid": (Catenoid, [("a", "a", None)]),
    "revolution": (Revolution, [("profileParams", "profile_params", None),
                                ("profile", "profile", None)]),
    "ruled": (Ruled, [("ruledParams", "ruled_params", None), ("directrix", "directrix", None),
                      ("director", "director", None)]),
    "bicubic": (Bicubic, [("controlPoints", "control_points", None),
                          ("basis", "basis", "hermite")]),
    "nurbs": (Nurbs, [("uDegree", "u_degree", None), ("vDegree", "v_degree", None),
                      ("uKnots", "u_knots", None), ("vKnots", "v_knots", None),
                      ("points", "control_points", None), ("weights", "weights", ()),
                      ("uPeriodic", "u_periodic", False), ("vPeriodic", "v_periodic", False)]),
    "curveRevolution": (CurveRevolution, [
        ("curveDegree", "curve_degree", None), ("curveKnots", "curve_knots", None),
        ("curvePoints", "curve_points", None), ("curveWeights", "curve_weights", ()),
        ("curvePeriodic", "curve_periodic", False)]),
    # the basis surface's own attributes follow, prefixed "basis:" (BASIS_PREFIX)
    "offset": (Offset, [("offsetDistance", "distance", None),
                        ("basis:surface", "basis", None)]),
}

#: The prefix of an offset's basis attributes (``cadlink:basis:uDegree``, ...).
BASIS_PREFIX = "basis:"
#: The kinds an offset may have as its basis (the others map to analytic kinds).
OFFSET_BASES = ("nurbs", "curveRevolution")


_LINEAR_TOL = 1e-9


def _similar(G: np.ndarray, tol: float = _LINEAR_TOL) -> float | None:
    """``c`` when the Gram matrix ``G`` is ``c^2 I`` (a similarity), else None."""
    c2 = float(np.trace(G)) / len(G)
    return float(np.sqrt(c2)) if np.allclose(G, c2 * np.eye(len(G)), rtol=0,
                                             atol=tol * c2) else None


def _map_surface(kind: str, attrs: dict, frame: Transform, linear: np.ndarray
                 ) -> tuple[Transform, np.ndarray]:
    """The surface attributes (in place) and frame of an entity under a
    linear map of its solid, and the map of its (u, v) plane."""
    R, D = frame.matrix3, linear
    DR = D @ R
    G = DR.T @ DR
    t = D @ frame.translation
    if kind == "plane":
        n = np.linalg.solve(D.T, R[:, 2])
        n /= np.linalg.norm(n)
        e1 = DR[:, 0] / np.linalg.norm(DR[:, 0])
        Rn = np.column_stack([e1, np.cross(n, e1), n])
        return Transform(Rn, t), Rn[:, :2].T @ DR[:, :2]
    if kind in ("bicubic", "ruled", "nurbs"):
        M = R.T @ D @ R       # affine-invariant: map the control data
        for name in ("controlPoints", "directrix", "director", "points"):
            if attrs.get(name) is not None:
                attrs[name] = np.asarray(attrs[name], dtype=float) @ M.T
        return Transform(R, t), np.eye(2)
    if kind in ("cylinder", "cone"):
        c = _similar(G[:2, :2])
        if c is None or not np.allclose(G[:2, 2], 0.0, atol=_LINEAR_TOL * G[2, 2]):
            raise GeometryError(f"a {kind} stays circular only under an equal scale across "
                                "its axis", "radius")
        a = float(np.sqrt(G[2, 2]))
        if attrs.get("radius") is not None:
            attrs["radius"] = float(attrs["radius"]) * c
        if kind == "cone" and attrs.get("halfAngle") is not None:
            attrs["halfAngle"] = float(np.arctan(np.tan(float(attrs["halfAngle"])) * c / a))
        return Transform(DR / [c, c, a], t), np.diag([1.0, a])
    c = _similar(G)
    if c is None:
        raise GeometryError(f"a {kind} keeps its shape only under a uniform scale", "surface")
    if kind == "offset":     # scale the distance and the basis's control data
        names = [BASIS_PREFIX + n for n in ("points", "curvePoints")] + ["offsetDistance"]
    else:
        names = _ROUND_LENGTHS[kind]
    for name in names:
        if attrs.get(name) is not None:
            attrs[name] = np.asarray(attrs[name], dtype=float) * c
    return Transform(DR / c, t), np.eye(2)


#: What a uniform scale multiplies in the kinds that take one only.
_ROUND_LENGTHS = {"sphere": ("radius",), "torus": ("majorRadius", "minorRadius"),
                  "catenoid": ("a",), "revolution": ("profile",),
                  "curveRevolution": ("curvePoints",)}


def _map_region(attrs: dict, uv: np.ndarray) -> None:
    """Ranges and loops (in place) under the map ``uv`` of the (u, v) plane."""
    off = abs(uv[0, 1]) + abs(uv[1, 0]) > _LINEAR_TOL * np.abs(uv).max()
    for axis, name in ((0, "uRange"), (1, "vRange")):
        if attrs.get(name) is not None:
            if off:
                raise GeometryError("a range does not stay a range under a scale that "
                                    "turns the (u, v) plane", name)
            attrs[name] = np.asarray(attrs[name], dtype=float) * uv[axis, axis]
    if attrs.get("loops:points") is not None:
        bulges = attrs.get("loops:bulges")
        if bulges is not None and np.any(np.asarray(bulges) != 0) and _similar(uv.T @ uv) is None:
            raise GeometryError("arcs of the loops do not stay circular under this scale "
                                "(only an equal one within their plane keeps them)",
                                "loops:bulges")
        attrs["loops:points"] = np.asarray(attrs["loops:points"], dtype=float) @ uv.T
    if attrs.get("loops:curvePoints") is not None and np.size(attrs["loops:curvePoints"]):
        # a NURBS curve follows a linear map exactly through its control points
        attrs["loops:curvePoints"] = (np.asarray(attrs["loops:curvePoints"], dtype=float)
                                      .reshape(-1, 2) @ uv.T)


def mapped_attributes(kind: str, attributes: Mapping[str, Any], frame: Transform,
                      linear, host_frame: Transform | None = None) -> tuple[dict, Transform]:
    """An entity's contract attributes and frame under a linear map of its
    solid (a scale; ``linear`` (3, 3), non-singular), exactly where the
    entity stays of its kind, as the scene contract lists (``docs/scene.md``):
    planes and bicubic, ruled and NURBS surfaces under any map (straight edges stay
    straight, control data is mapped), arcs only where the map is a
    similarity within their plane, cylinders and cones under an equal scale
    across their axis, the other kinds under a uniform scale.

    ``kind`` is the entity's surface (its host's for a negative entity,
    which passes ``host_frame``, the host's frame before the map: only its
    region is mapped, by the host's (u, v) map).

    Raises
    ------
    GeometryError
        Naming the attribute that cannot follow the map.
    """
    D = np.asarray(linear, dtype=float)
    out = dict(attributes)
    if kind not in SURFACES:
        return out, frame  # make_entity reports the unknown kind
    new_frame, uv = _map_surface(kind, out, frame if host_frame is None else host_frame, D)
    _map_region(out, uv)
    return out, new_frame


def make_surface(kind: str, attributes: Mapping[str, Any]) -> Surface:
    """Build a surface from its contract kind and attributes.

    Parameters
    ----------
    kind : str
        A ``cadlink:surface`` token.
    attributes : mapping
        Contract attribute names without the ``cadlink:`` prefix (extra keys
        are ignored: they belong to the region or to other tools).

    Raises
    ------
    GeometryError
        Naming ``surface`` for an unknown kind, or the missing or invalid
        attribute.
    """
    if kind not in SURFACES:
        raise GeometryError(f"unknown surface {kind!r}; expected one of {sorted(SURFACES)}",
                            "surface")
    cls, spec = SURFACES[kind]
    if kind == "offset":
        return _make_offset(attributes)
    kwargs = {}
    for attr, kw, default in spec:
        if attr in attributes and attributes[attr] is not None:
            kwargs[kw] = attributes[attr]
        elif default is not None:
            kwargs[kw] = default
        else:
            raise GeometryError(f"is required for a {kind} surface", attr)
    return cls(**kwargs)


def _make_offset(attributes: Mapping[str, Any]) -> Offset:
    """An offset from ``offsetDistance``, ``basis:surface`` and the basis's
    attributes prefixed ``basis:`` (errors name the prefixed attribute)."""
    kind = attributes.get(BASIS_PREFIX + "surface")
    if kind is None:
        raise GeometryError("is required for an offset surface (nurbs or curveRevolution)",
                            BASIS_PREFIX + "surface")
    if kind not in OFFSET_BASES:
        raise GeometryError(f"an offset's basis must be one of {list(OFFSET_BASES)} (got "
                            f"{kind!r}; offsets of analytic surfaces are analytic kinds)",
                            BASIS_PREFIX + "surface")
    if attributes.get("offsetDistance") is None:
        raise GeometryError("is required for an offset surface", "offsetDistance")
    own = {k[len(BASIS_PREFIX):]: v for k, v in attributes.items()
           if k.startswith(BASIS_PREFIX)}
    try:
        basis = make_surface(kind, own)
    except GeometryError as exc:
        name = None if exc.parameter is None else BASIS_PREFIX + exc.parameter
        raise GeometryError(exc.message, name) from None
    return Offset(basis, attributes["offsetDistance"])


def surface_attributes(surface: Surface) -> dict[str, Any]:
    """The contract attributes of a surface (inverse of :func:`make_surface`)."""
    if isinstance(surface, Offset):
        out = {"offsetDistance": surface.distance,
               BASIS_PREFIX + "surface": surface.basis.kind}
        out.update({BASIS_PREFIX + k: v for k, v in surface_attributes(surface.basis).items()})
        return out
    _, spec = SURFACES[surface.kind]
    out = {}
    for attr, kw, _ in spec:
        value = getattr(surface, kw)
        out[attr] = value.tolist() if isinstance(value, np.ndarray) else value
    return out


def _loop_curves(n_points: int, attributes: Mapping[str, Any]) -> list | None:
    """The loops' curve edges (``loops:curve*``), one item per vertex, or None."""
    given = {a: attributes.get(a) for a in CURVE_ATTRIBUTES
             if attributes.get(a) is not None and np.size(attributes[a])}
    if not given:
        return None
    for a in CURVE_ATTRIBUTES[:-1]:
        if a not in given:
            raise GeometryError(f"is required with {sorted(given)[0]} (curve edges)", a)
    return curves_from_arrays(n_points, *(given.get(a) for a in CURVE_ATTRIBUTES))


def make_entity(name: str | None, attributes: Mapping[str, Any], *, host: Entity | None = None,
                frame: Transform | None = None) -> Entity:
    """Build an entity from the contract's attributes of one entity prim.

    Parameters
    ----------
    name : str
        Prim path, named in every error.
    attributes : mapping
        ``surface``, ``sign``, ``uRange``, ``vRange``, ``loops:points``,
        ``loops:counts``, ``loops:bulges``, the curve edges' ``loops:curve*``
        (``curveEdges``, ``curveDegrees``, ``curveCounts``, ``curvePoints``,
        ``curveKnots``, ``curveWeights``) and the surface's own attributes,
        without the ``cadlink:`` prefix. A negative entity needs no
        ``surface``: it uses its host's.
    host : Entity, optional
        The resolved ``cadlink:host`` of a negative entity.
    frame : Transform, optional
        The entity's placement in its solid.
    """
    with entity_context(name):
        sign = attributes.get("sign") or "positive"
        surface = None
        kind = attributes.get("surface")
        if kind is not None or sign != "negative":
            surface = make_surface(kind if kind is not None else "", attributes)
        points = attributes.get("loops:points")
        if points is not None and len(points):
            counts = attributes.get("loops:counts")
            if counts is None:
                counts = [len(points)]
            region = Region.from_arrays(points, counts, attributes.get("loops:bulges"),
                                        attributes.get("uRange"), attributes.get("vRange"),
                                        _loop_curves(len(points), attributes))
        else:
            given = [a for a in CURVE_ATTRIBUTES if attributes.get(a) is not None
                     and np.size(attributes[a])]
            if given:
                raise GeometryError("curve edges need loops (loops:points is missing)",
                                    given[0])
            region = Region(attributes.get("uRange"), attributes.get("vRange"))
        return Entity(surface, region, sign=sign, host=host, name=name, frame=frame)
