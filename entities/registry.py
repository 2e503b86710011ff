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
from .entity import Entity
from .errors import GeometryError, entity_context
from .regions import Region
from .splines import Revolution, Ruled
from .surface import Surface
from .transform import Transform

__all__ = ["SURFACES", "make_entity", "make_surface", "scaled_attributes",
           "surface_attributes"]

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
}


#: kind -> (its attributes that are lengths, (u is a length, v is a length)):
#: what a uniform scale multiplies. Every other parameter is an angle or a
#: dimensionless curve parameter.
_LENGTHS: dict[str, tuple[tuple[str, ...], tuple[bool, bool]]] = {
    "plane": ((), (True, True)),
    "cylinder": (("radius",), (False, True)),
    "cone": (("radius",), (False, True)),
    "sphere": (("radius",), (False, False)),
    "torus": (("majorRadius", "minorRadius"), (False, False)),
    "catenoid": (("a",), (False, False)),
    "revolution": (("profile",), (False, False)),
    "ruled": (("directrix", "director"), (False, False)),
    "bicubic": (("controlPoints",), (False, False)),
}


def scaled_attributes(kind: str, attributes: Mapping[str, Any], scale: float) -> dict:
    """An entity's contract attributes under a uniform ``scale`` of its
    solid, exactly: lengths (radii, control data, the length directions of
    the region — ranges and loop points) multiplied, angles and curve
    parameters kept. ``kind`` is the entity's surface (its host's for a
    negative entity). Arcs of loops stay arcs only where both directions
    scale alike.

    Raises
    ------
    GeometryError
        For an arc (``loops:bulges``) on a surface whose directions scale
        differently (a cylinder's angle and length).
    """
    lengths, (su, sv) = _LENGTHS[kind]
    out = dict(attributes)
    for name in lengths:
        if out.get(name) is not None:
            out[name] = np.asarray(out[name], dtype=float) * scale
    for name, on in (("uRange", su), ("vRange", sv)):
        if on and out.get(name) is not None:
            out[name] = np.asarray(out[name], dtype=float) * scale
    if out.get("loops:points") is not None and (su or sv):
        bulges = out.get("loops:bulges")
        if su != sv and bulges is not None and np.any(np.asarray(bulges) != 0):
            raise GeometryError(f"arcs in the (u, v) plane of a {kind} do not stay arcs under "
                                "a scale of its length direction only", "loops:bulges")
        out["loops:points"] = np.asarray(out["loops:points"], dtype=float) * [
            scale if su else 1.0, scale if sv else 1.0]
    return out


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
    kwargs = {}
    for attr, kw, default in spec:
        if attr in attributes and attributes[attr] is not None:
            kwargs[kw] = attributes[attr]
        elif default is not None:
            kwargs[kw] = default
        else:
            raise GeometryError(f"is required for a {kind} surface", attr)
    return cls(**kwargs)


def surface_attributes(surface: Surface) -> dict[str, Any]:
    """The contract attributes of a surface (inverse of :func:`make_surface`)."""
    _, spec = SURFACES[surface.kind]
    out = {}
    for attr, kw, _ in spec:
        value = getattr(surface, kw)
        out[attr] = value.tolist() if isinstance(value, np.ndarray) else value
    return out


def make_entity(name: str | None, attributes: Mapping[str, Any], *, host: Entity | None = None,
                frame: Transform | None = None) -> Entity:
    """Build an entity from the contract's attributes of one entity prim.

    Parameters
    ----------
    name : str
        Prim path, named in every error.
    attributes : mapping
        ``surface``, ``sign``, ``uRange``, ``vRange``, ``loops:points``,
        ``loops:counts``, ``loops:bulges`` and the surface's own attributes,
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
                                        attributes.get("uRange"), attributes.get("vRange"))
        else:
            region = Region(attributes.get("uRange"), attributes.get("vRange"))
        return Entity(surface, region, sign=sign, host=host, name=name, frame=frame)
