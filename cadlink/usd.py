"""USD authoring of solids and entities per the scene contract.

This module writes cadlink's entity model to a USD stage exactly as
``docs/scene.md`` describes it (``cadlink:role``, ``cadlink:surface``,
ranges, loops, hosts, surface attributes), so that bundled samples, STEP
imports and round-trip tests produce scenes any USD tool opens.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from cadlink.entities import Entity, Solid, Transform, surface_attributes
from cadlink.entities.regions import curve_arrays

__all__ = ["EXACT_VOLUME", "author_solid", "new_stage"]

# A solid prim's closed-form volume (stage units cubed), authored on the
# bundled sample solids by ``samples/make_shapes.py`` so that ``cadlink
# describe`` can judge their tessellations; documentation only, the detector
# never reads it.
EXACT_VOLUME = "cadlink:exactVolume"

_T = Sdf.ValueTypeNames
# Contract attribute -> USD value type (surface attributes and regions).
_TYPES = {
    "radius": _T.Double, "halfAngle": _T.Double, "majorRadius": _T.Double,
    "minorRadius": _T.Double, "a": _T.Double,
    "profileParams": _T.DoubleArray, "profile": _T.Double2Array,
    "ruledParams": _T.DoubleArray, "directrix": _T.Double3Array, "director": _T.Double3Array,
    "controlPoints": _T.Double3Array, "basis": _T.Token,
    "uRange": _T.Double2, "vRange": _T.Double2,
    "loops:points": _T.Double2Array, "loops:counts": _T.IntArray,
    "loops:bulges": _T.DoubleArray,
    "uDegree": _T.Int, "vDegree": _T.Int, "uKnots": _T.DoubleArray, "vKnots": _T.DoubleArray,
    "points": _T.Double3Array, "weights": _T.DoubleArray, "uPeriodic": _T.Bool,
    "vPeriodic": _T.Bool, "omitted": _T.StringArray,
    "curveDegree": _T.Int, "curveKnots": _T.DoubleArray, "curvePoints": _T.Double3Array,
    "curveWeights": _T.DoubleArray, "curvePeriodic": _T.Bool,
    "offsetDistance": _T.Double, "basis:surface": _T.Token,
    "loops:curveEdges": _T.IntArray, "loops:curveDegrees": _T.IntArray,
    "loops:curveCounts": _T.IntArray, "loops:curvePoints": _T.Double2Array,
    "loops:curveKnots": _T.DoubleArray, "loops:curveWeights": _T.DoubleArray,
}
_UNIFORM = {"basis", "uDegree", "vDegree", "uPeriodic", "vPeriodic", "omitted", "curveDegree",
            "curvePeriodic"}
#: An offset's basis attributes: the basis kind's own, prefixed.
_BASIS = "basis:"


def new_stage(path: str | None = None, meters_per_unit: float = 1.0,
              up_axis: str = "Z") -> Usd.Stage:
    """A new stage (in memory when ``path`` is None) with units and up axis set."""
    stage = Usd.Stage.CreateInMemory() if path is None else Usd.Stage.CreateNew(path)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "Z" else UsdGeom.Tokens.y)
    return stage


def _matrix(tf: Transform) -> Gf.Matrix4d:
    # USD multiplies row vectors: its matrix is the transpose of ours.
    return Gf.Matrix4d(tf.as_matrix().T.tolist())


def _set(prim: Usd.Prim, name: str, value, type_name=None) -> None:
    own = name[len(_BASIS):] if name.startswith(_BASIS) and name not in _TYPES else name
    type_name = type_name or _TYPES[own]
    uniform = own in _UNIFORM or type_name == _T.Token
    attr = prim.CreateAttribute(f"cadlink:{name}", type_name, custom=False,
                                variability=Sdf.VariabilityUniform if uniform
                                else Sdf.VariabilityVarying)
    if type_name == _T.Double2:
        value = Gf.Vec2d(*map(float, value))
    elif type_name == _T.Double2Array:
        value = Vt.Vec2dArray([Gf.Vec2d(*map(float, p)) for p in value])
    elif type_name == _T.Double3Array:
        value = Vt.Vec3dArray([Gf.Vec3d(*map(float, p)) for p in np.reshape(value, (-1, 3))])
    elif type_name == _T.DoubleArray:
        value = Vt.DoubleArray([float(x) for x in value])
    elif type_name == _T.IntArray:
        value = Vt.IntArray([int(x) for x in value])
    elif type_name == _T.Int:
        value = int(value)
    elif type_name == _T.Bool:
        value = bool(value)
    elif type_name == _T.StringArray:
        value = Vt.StringArray([str(x) for x in value])
    attr.Set(value)


def _prim_path(solid_path: str, entity: Entity, index: int) -> str:
    leaf = (entity.name or f"entity{index}").rsplit("/", 1)[-1]
    return f"{solid_path}/{leaf}"


def author_solid(stage: Usd.Stage, solid: Solid, path: str | None = None,
                 omitted: Sequence[str] = ()) -> Usd.Prim:
    """Write ``solid`` as a ``cadlink:role = "solid"`` Xform with entity children.

    The solid's pose becomes its transform op, each positive entity's frame
    the entity prim's; negative entities carry their host's surface token, a
    ``cadlink:host`` relationship and their region only. ``omitted`` lists
    what the writer left out of the solid (``"what: why"``, a STEP face it
    could not map), as ``cadlink:omitted``: readers refuse such a solid as
    incomplete input, so a partial import is never checked as if whole.
    """
    path = path or solid.name
    prim = UsdGeom.Xform.Define(stage, path).GetPrim()
    UsdGeom.Xformable(prim).AddTransformOp().Set(_matrix(solid.pose))
    _set(prim, "role", "solid", _T.Token)
    if omitted:
        _set(prim, "omitted", omitted)
    if not solid.closed:
        prim.CreateAttribute("cadlink:closed", _T.Bool, custom=False,
                             variability=Sdf.VariabilityUniform).Set(False)
    paths = {id(e): _prim_path(path, e, i) for i, e in enumerate(solid.entities)}
    for e in solid.entities:
        ep = UsdGeom.Xform.Define(stage, paths[id(e)]).GetPrim()
        _set(ep, "surface", e.surface.kind, _T.Token)
        if e.is_negative:
            _set(ep, "sign", "negative", _T.Token)
            ep.CreateRelationship("cadlink:host", custom=False).SetTargets(
                [Sdf.Path(paths[id(e.host)])])
        else:
            if not e.frame.is_identity:
                UsdGeom.Xformable(ep).AddTransformOp().Set(_matrix(e.frame))
            for name, value in surface_attributes(e.surface).items():
                _set(ep, name, value)
        reg = e.region
        if reg.u_range is not None:
            _set(ep, "uRange", reg.u_range)
        if reg.v_range is not None:
            _set(ep, "vRange", reg.v_range)
        if reg.has_loops:
            _set(ep, "loops:points", np.vstack([lp.points for lp in reg.loops]))
            _set(ep, "loops:counts", [len(lp) for lp in reg.loops])
            bulges = np.concatenate([lp.bulges for lp in reg.loops])
            if bulges.any():
                _set(ep, "loops:bulges", bulges)
            for name, value in curve_arrays(reg.loops).items():
                _set(ep, name, value)
    return prim
