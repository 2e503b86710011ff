"""A USD scene as cadlink sees it: solids, their poses over time, filters.

:func:`load_scene` reads a stage per the scene contract (``docs/scene.md``):
``cadlink:role = "solid"`` prims with entity descendants (or a
``cadlink:meshFile``), native UsdGeom gprims enveloped by exact entities,
collision ``Mesh`` prims as mesh solids (their triangles, exactly:
:mod:`cadlink.meshfiles`), world poses from ``UsdGeom.XformCache``
at any time code, collision filters from ``UsdPhysicsFilteredPairsAPI`` and
joints, and ``cadlink:role = "mesh"`` meshes kept for comparisons. Bad data
raises :class:`entities.SceneError` naming the file, the prim and the
attribute.

Units and axes are those of the stage: poses, entity parameters and meshes
are in stage units (``Scene.meters_per_unit``) and stage axes
(``Scene.up_axis``) exactly as USD gives them; nothing is converted.

The stage is traversed with ``Usd.TraverseInstanceProxies()``, so instanced
solids appear once per instance under their instance-proxy paths; references
and payloads (all loaded) are composed by USD. Attributes outside the
``cadlink:`` namespace are ignored on entity prims.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt

from cadlink.detector import CollisionRequest, Context, context_for
from cadlink.detector.kinematics import Kinematics
from cadlink.detector.meshes import self_intersections
from cadlink.entities import (
    SURFACES,
    Entity,
    GeometryError,
    Nurbs,
    NurbsCurve,
    Region,
    SceneError,
    Solid,
    Transform,
    box_solid,
    capsule_solid,
    cone_solid,
    cylinder_solid,
    make_entity,
    mapped_attributes,
    mesh_solid,
    sphere_solid,
    trimmed_curve,
)

from .incomplete import Incomplete, refuse
from .meshfiles import MeshShape, read_mesh_file, triangulate
from .physics import kinematics_from_scene
from .step import STEP_SUFFIXES, import_step, step_stage

__all__ = ["Scene", "SceneSolid", "load_scene"]

_ROLES = ("solid", "mesh")
_SIGNS = ("positive", "negative")
_PREDICATE = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
_RIGID_TOL = 1e-9
_SCALE_TOL = 1e-6  # float (quatf, float3) transforms: scale within this is none
_EYE = np.eye(3)
_EYE.flags.writeable = False


@dataclass
class SceneSolid:
    """One solid of a scene.

    Attributes
    ----------
    path : str
        Prim path of the solid (its name in reports).
    solid : Solid
        The solid, entities in the solid prim's frame; its ``pose`` is the
        world pose at the scene's default time.
    gprims : list of str
        Prim paths of the solid's own geometry to colour in annotated layers
        (the native gprim itself, or the solid's ``cadlink:role = "mesh"``
        meshes and gprim descendants).
    mesh : (vertices (n, 3), faces (m, 3)) or None
        The ``cadlink:role = "mesh"`` mesh in the solid's frame, if any
        (several such meshes are concatenated; polygons fan-triangulated;
        a rigid body has one when each of its shapes has).
    stretch : (3, 3) ndarray
        The scale of the solid prim's world transform (``world = pose @
        stretch``, polar decomposition), carried exactly by the shapes; it
        must not change over time.
    mesh_shapes : list of MeshShape
        The solid's triangle-mesh shapes (collision ``Mesh`` prims,
        ``cadlink:meshFile`` solids), as the reports describe them
        (:class:`cadlink.meshfiles.MeshShape`); empty for analytic solids.
    """

    path: str
    solid: Solid
    gprims: list[str] = field(default_factory=list)
    mesh: tuple[np.ndarray, np.ndarray] | None = None
    stretch: np.ndarray = field(default_factory=lambda: np.eye(3))
    mesh_shapes: list[MeshShape] = field(default_factory=list)


@dataclass
class Scene:
    """Solids of a stage with their poses over time and the filtered pairs.

    Attributes
    ----------
    file : str
        The file the stage was opened from ("" for in-memory stages).
    stage : pxr.Usd.Stage
    solids : list of SceneSolid
        Sorted by path.
    filtered : set of frozenset of two paths
        Pairs never checked (FilteredPairsAPI, and jointed pairs without
        ``physics:collisionEnabled = true``).
    meters_per_unit : float
    up_axis : str
        ``"Y"`` or ``"Z"``.
    inline : bool
        The stage was made in memory from a file USD cannot read (a STEP
        file): annotated layers then carry the stage's content themselves
        instead of sublayering the file.
    incomplete : list of Incomplete
        What could not be read (``load_scene(..., allow_incomplete=True)``):
        the solids named there are checked on what was read of them.
    filter_reasons : dict
        Per filtered pair, why (sorted): ``joint``, ``filteredPairs``,
        ``group``.
    disabled : list of str
        Collision shapes left out by ``physics:collisionEnabled = false``.

    Poses are in stage units and stage axes, as USD gives them.
    """

    file: str
    stage: object
    solids: list[SceneSolid]
    filtered: set[frozenset[str]] = field(default_factory=set)
    meters_per_unit: float = 1.0
    up_axis: str = "Z"
    inline: bool = False
    incomplete: list[Incomplete] = field(default_factory=list)
    filter_reasons: dict[frozenset[str], list[str]] = field(default_factory=dict)
    disabled: list[str] = field(default_factory=list)
    _caches: dict = field(default_factory=dict, repr=False, compare=False)
    _loaded_poses: dict | None = field(default=None, repr=False, compare=False)

    def _cache(self, time: float | None) -> UsdGeom.XformCache:
        key = None if time is None else float(time)
        cache = self._caches.get(key)
        if cache is None:
            code = Usd.TimeCode.Default() if key is None else Usd.TimeCode(key)
            cache = self._caches[key] = UsdGeom.XformCache(code)
        return cache

    def _prim(self, path: str) -> Usd.Prim:
        return self.stage.GetPrimAtPath(path)

    def skipped_pairs(self, extra=()) -> list[tuple[str, str]]:
        """The filtered pairs of solids of this scene and ``extra`` ones (a
        robot's jointed links), each as a sorted ``(a, b)``, sorted; pairs
        naming anything but two of the scene's solids are left out."""
        names = {s.path for s in self.solids}
        return sorted({tuple(sorted(p)) for p in (*self.filtered, *extra)
                       if len(p) == 2 and set(p) <= names})

    def poses(self, time: float | None = None) -> dict[str, Transform]:
        """World pose of every solid at a time code (default: the stage's
        default time), from ``UsdGeom.XformCache``: the rigid part of the
        solid prim's world transform (its scale is in the shapes).

        Raises
        ------
        SceneError
            When a solid's world transform is singular or mirrored, or its
            scale at ``time`` is not the one its shapes were built with.
        """
        if time is None and self._loaded_poses is not None:
            return dict(self._loaded_poses)   # read at load from the same XformCache
        cache = self._cache(time)
        out = {}
        for s in self.solids:
            prim = self._prim(s.path)
            pose, K = _polar(self.file, _matrix(cache.GetLocalToWorldTransform(prim)), prim,
                             time)
            if not np.abs(K - s.stretch).max() <= _SCALE_TOL * np.abs(s.stretch).max():
                raise SceneError(
                    f"the scale of the solid changes over time (singular values "
                    f"{np.round(np.linalg.svd(K)[1], 9).tolist()} at time {time}, "
                    f"{np.round(np.linalg.svd(s.stretch)[1], 9).tolist()} at the default "
                    "time); solids are rigid bodies", self.file, s.path, "xformOpOrder")
            out[s.path] = pose
        return out

    @property
    def mesh_shapes(self) -> list[MeshShape]:
        """Every mesh shape of the scene's solids, in solid order."""
        return [m for s in self.solids for m in s.mesh_shapes]

    def stage_length(self, metres: float | None) -> float | None:
        """A length given in metres (``--margin``) in stage units."""
        return None if metres is None else float(metres) / self.meters_per_unit

    def kinematics(self, time: float | None = None) -> Kinematics:
        """The kinematic tree of the scene's UsdPhysics joints, reproducing
        the authored poses at ``time`` (:func:`cadlink.physics.kinematics_from_scene`)."""
        return kinematics_from_scene(self, time)

    @property
    def size(self) -> float:
        """The size of the largest solid (:attr:`entities.Solid.size`), which
        bounds every pair's relative tolerance and sizes the layers' marks."""
        return max((s.solid.size for s in self.solids), default=1.0)

    def context(self, request: CollisionRequest) -> Context:
        """The request resolved for this scene (one context for every frame
        and pose): each pair's tolerance relative to the pair's own solids
        (:func:`cadlink.detector.context_for`)."""
        return context_for([s.solid for s in self.solids], request)

    def posed(self, time: float | None = None) -> list[Solid]:
        """The solids posed at a time code, in path order."""
        poses = self.poses(time)
        return [s.solid.posed(poses[s.path]) for s in self.solids]

    def time_samples(self) -> list[float]:
        """Union of the authored time samples of every solid's transform and
        its ancestors' (sorted; empty when nothing is animated)."""
        times: set[float] = set()
        seen: set[str] = set()
        for s in self.solids:
            prim = self._prim(s.path)
            while prim and not prim.IsPseudoRoot():
                key = str(prim.GetPath())
                if key in seen:
                    break
                seen.add(key)
                if prim.IsA(UsdGeom.Xformable):
                    for op in UsdGeom.Xformable(prim).GetOrderedXformOps():
                        times.update(float(t) for t in op.GetAttr().GetTimeSamples())
                prim = prim.GetParent()
        return sorted(times)


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def _py(value):
    """A USD value as plain Python / numpy (Vt arrays -> ndarray, Gf vectors -> ndarray)."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (Gf.Vec2d, Gf.Vec2f, Gf.Vec3d, Gf.Vec3f, Gf.Vec2i, Gf.Vec3i,
                          Gf.Vec4d, Gf.Vec4f)):
        return np.array(list(value), dtype=float)
    if isinstance(value, Vt.TokenArray | Vt.StringArray):
        return [str(x) for x in value]
    if isinstance(value, Vt.BoolArray):
        return [bool(x) for x in value]
    if type(value).__module__.startswith("pxr.Vt"):
        return np.array(value)
    if isinstance(value, Sdf.AssetPath):
        return value.path
    return value


def _get(attr: Usd.Attribute):
    value = attr.Get()
    if value is None and attr.GetNumTimeSamples():
        value = attr.Get(Usd.TimeCode.EarliestTime())
    return value


def _matrix(m: Gf.Matrix4d) -> np.ndarray:
    """A USD (row-vector) matrix as a column-vector 4x4 ndarray."""
    return np.array(m, dtype=float).T


def _is_rigid(M: np.ndarray) -> bool:
    R = M[:3, :3]
    return bool(np.all(np.isfinite(M))
                and np.allclose(M[3], [0, 0, 0, 1], rtol=0, atol=_RIGID_TOL)
                and np.allclose(R @ R.T, np.eye(3), rtol=0, atol=_RIGID_TOL)
                and np.linalg.det(R) > 0)


def _culprit(prim: Usd.Prim, stop: Usd.Prim | None, time, ok) -> Usd.Prim:
    """The first prim from ``prim`` up (to ``stop``, excluded) whose own
    transform fails ``ok``; ``prim`` when none is alone."""
    code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    p = prim
    while p and not p.IsPseudoRoot() and (stop is None or p != stop):
        if p.IsA(UsdGeom.Xformable):
            local = UsdGeom.Xformable(p).GetLocalTransformation(code)
            if not ok(_matrix(local)):
                return p
        p = p.GetParent()
    return prim


def _rigid(file: str, M: np.ndarray, prim: Usd.Prim, stop: Usd.Prim | None, time,
           what: str) -> Transform:
    if not _is_rigid(M):
        bad = _culprit(prim, stop, time, _is_rigid)
        R = M[:3, :3]
        scale = np.linalg.norm(R, axis=0) if np.all(np.isfinite(R)) else R[0]
        raise SceneError(
            f"{what} is not rigid (scale {np.round(scale, 12).tolist()} or shear); "
            "entity prims are placed rigidly in their solid: remove scale from the xformOps",
            file, str(bad.GetPath()), "xformOpOrder")
    try:
        return Transform.from_matrix(M)
    except GeometryError as exc:  # pragma: no cover - _is_rigid is stricter
        raise SceneError(exc.message, file, str(prim.GetPath()), "xformOpOrder") from None


def _affine(M: np.ndarray) -> bool:
    """Whether a 4x4 matrix is a finite, non-singular, orientation-keeping
    affine map (rigid motion with any scale or shear)."""
    return bool(np.all(np.isfinite(M)) and np.allclose(M[3], [0, 0, 0, 1], rtol=0, atol=_RIGID_TOL)
                and np.linalg.det(M[:3, :3]) > 1e-300)


def _polar(file: str, M: np.ndarray, prim: Usd.Prim, time) -> tuple[Transform, np.ndarray]:
    """A world transform split as rigid pose x stretch (:meth:`Transform.polar`),
    the prim whose own transform is singular or mirrored named otherwise."""
    try:
        return Transform.polar(M, _SCALE_TOL)
    except GeometryError:
        bad = _culprit(prim, None, time, _affine)
        raise SceneError("the world transform is singular, mirrored or not affine "
                         "(a zero or negative scale, or a projective row)", file,
                         str(bad.GetPath()), "xformOpOrder") from None


def _scales(B: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``B = Q @ diag(s)`` with ``Q`` a rotation (scale along the shape's own
    axes), as ``(Q, s)``; None when ``B`` shears them."""
    if (B == _EYE).all():   # unscaled (the common case)
        return _EYE, np.ones(3)
    s = np.linalg.norm(B, axis=0)
    Q = B / s
    if not np.abs(Q.T @ Q - np.eye(3)).max() <= _SCALE_TOL or np.linalg.det(Q) <= 0:
        return None
    s = np.where(np.abs(s - 1.0) <= _SCALE_TOL, 1.0, s)
    U, _, Vt = np.linalg.svd(Q)
    return U @ Vt, s


def _role(file: str, prim: Usd.Prim) -> str | None:
    attr = prim.GetAttribute("cadlink:role")
    if not attr or not attr.HasAuthoredValue():
        return None
    _typed(file, attr)
    value = attr.Get()
    if value not in _ROLES:
        raise SceneError(f"unknown role {value!r}; expected one of {list(_ROLES)}",
                         file, str(prim.GetPath()), "cadlink:role")
    return str(value)


def _types(*names: str) -> tuple[str, frozenset]:
    """A contract type: the name the contract gives it and the USD value
    types it admits (compared by their C++ type, so a role name such as
    ``point3d[]`` is ``double3[]``)."""
    return names[0], frozenset(Sdf.ValueTypeNames.Find(n).type for n in names)


_REAL = _types("double", "float", "half")
_TOKEN = _types("token", "string")
#: The typed contract (docs/scene.md): the USD types each cadlink attribute
#: of an entity or solid prim may have; a real number may be authored as
#: double, float or half, a token as a token or a string.
_CONTRACT_TYPES = {
    **dict.fromkeys(("surface", "sign", "basis", "role"), _TOKEN),
    **dict.fromkeys(("radius", "halfAngle", "majorRadius", "minorRadius", "a"), _REAL),
    **dict.fromkeys(("uRange", "vRange"), _types("double2", "float2", "half2")),
    **dict.fromkeys(("loops:points", "profile", "loops:curvePoints"),
                    _types("double2[]", "float2[]", "half2[]")),
    **dict.fromkeys(("loops:bulges", "profileParams", "ruledParams", "uKnots", "vKnots",
                     "weights", "loops:curveKnots", "loops:curveWeights"),
                    _types("double[]", "float[]", "half[]")),
    **dict.fromkeys(("loops:curveEdges", "loops:curveDegrees", "loops:curveCounts"),
                    _types("int[]", "uint[]", "int64[]", "uint64[]")),
    **dict.fromkeys(("directrix", "director", "controlPoints", "points"),
                    _types("double3[]", "float3[]", "half3[]")),
    **dict.fromkeys(("uDegree", "vDegree"), _types("int", "uint", "int64", "uint64")),
    **dict.fromkeys(("uPeriodic", "vPeriodic", "curvePeriodic"), _types("bool")),
    **dict.fromkeys(("curveKnots", "curveWeights"), _types("double[]", "float[]", "half[]")),
    "curvePoints": _types("double3[]", "float3[]", "half3[]"),
    "curveDegree": _types("int", "uint", "int64", "uint64"),
    "offsetDistance": _REAL,
    "basis:surface": _TOKEN,
    "omitted": _types("string[]", "token[]"),
    "loops:counts": _types("int[]", "uint[]", "int64[]", "uint64[]"),
    "closed": _types("bool"),
    "meshFile": _types("asset"),
    "meshScale": _types("double3", "float3", "half3"),
}


def _typed(file: str, attr: Usd.Attribute) -> None:
    """A cadlink attribute of the wrong USD type is bad input naming the
    type the contract expects (a ``string`` radius is not a number)."""
    name = attr.GetName()
    own = name[len("cadlink:"):]
    if own not in _CONTRACT_TYPES and own.startswith("basis:"):
        own = own[len("basis:"):]          # an offset's basis attributes
    spec = _CONTRACT_TYPES.get(own)
    if spec is not None and attr.GetTypeName().type not in spec[1]:
        raise SceneError(f"must be of type {spec[0]} (authored as {attr.GetTypeName()})",
                         file, str(attr.GetPrim().GetPath()), name)


def _cadlink_attributes(file: str, prim: Usd.Prim) -> dict:
    out = {}
    for attr in prim.GetAttributes():
        name = attr.GetName()
        if not name.startswith("cadlink:"):
            continue
        _typed(file, attr)
        value = _get(attr)
        if value is not None:
            out[name[len("cadlink:"):]] = _py(value)
    return out


def _is_entity(prim: Usd.Prim) -> bool:
    return bool(prim.GetAttribute("cadlink:surface").HasAuthoredValue()
                or prim.GetRelationship("cadlink:host"))


# ---------------------------------------------------------------------------
# cadlink solids
# ---------------------------------------------------------------------------
def _subtree(solid_prim: Usd.Prim, file: str):
    """Descendants of a solid prim, not entering nested solids."""
    it = iter(Usd.PrimRange(solid_prim, _PREDICATE))
    next(it)  # the solid itself
    for prim in it:
        if _role(file, prim) == "solid":
            it.PruneChildren()
            continue
        yield prim


def _geometry_error(file: str, prim: str, exc: GeometryError) -> SceneError:
    param = exc.parameter
    if param in ("rotation", "translation", "matrix"):
        attr = "xformOpOrder"
    else:
        attr = None if param is None else f"cadlink:{param}"
    return SceneError(exc.message, file, prim, attr)


def _cadlink_shape(file: str, prim: Usd.Prim, cache: UsdGeom.XformCache,
                   scale: np.ndarray | None = None) -> tuple[Solid, list[str], tuple | None]:
    """A ``cadlink:role = "solid"`` prim as a solid in its own frame, scaled
    along its axes by ``scale`` (3,) exactly where its entities allow
    (:func:`entities.mapped_attributes`), with its gprims and its
    ``cadlink:role = "mesh"`` mesh (solid frame)."""
    D = None if scale is None or np.all(scale == 1.0) else np.diag(scale)
    path = str(prim.GetPath())
    if not prim.IsA(UsdGeom.Xformable):
        raise SceneError("a solid must be an Xformable prim", file, path, "cadlink:role")
    closed_attr = prim.GetAttribute("cadlink:closed")
    closed = True
    if closed_attr and closed_attr.HasAuthoredValue():
        _typed(file, closed_attr)
        closed = bool(closed_attr.Get())

    entity_prims, meshes, patches = [], [], []
    gprims = [path] if prim.IsA(UsdGeom.Gprim) else []
    for p in _subtree(prim, file):
        role = _role(file, p)
        if _is_entity(p):
            entity_prims.append(p)
        elif (p.IsA(UsdGeom.NurbsPatch) and role is None
              and UsdGeom.Imageable(p).ComputePurpose() not in _DISPLAY_PURPOSES):
            patches.append(p)        # exact geometry: an entity of the solid
        if p.IsA(UsdGeom.Gprim):
            gprims.append(str(p.GetPath()))
        if role == "mesh":
            if not p.IsA(UsdGeom.Mesh):
                raise SceneError("cadlink:role = \"mesh\" needs a UsdGeom.Mesh prim", file,
                                 str(p.GetPath()), "cadlink:role")
            meshes.append(p)
    if not entity_prims and not patches:
        raise SceneError("a solid needs entity prims (descendants with cadlink:surface, or "
                         "NurbsPatch prims)", file, path, "cadlink:surface")

    attrs, signs = {}, {}
    for p in entity_prims:
        ep = str(p.GetPath())
        a = _cadlink_attributes(file, p)
        sign = a.get("sign", "positive")
        if sign not in _SIGNS:
            raise SceneError(f"unknown sign {sign!r}; expected one of {list(_SIGNS)}",
                             file, ep, "cadlink:sign")
        attrs[ep], signs[ep] = a, sign

    built: dict[str, object] = {}
    frames: dict[str, Transform] = {}  # the hosts' frames before the scale
    for p in entity_prims:  # hosts (positive entities) first
        ep = str(p.GetPath())
        if signs[ep] != "positive":
            continue
        rel = p.GetRelationship("cadlink:host")
        if rel and rel.GetTargets():
            raise SceneError("only negative entities have a host (cadlink:sign = "
                             "\"negative\")", file, ep, "cadlink:host")
        M = _matrix(cache.ComputeRelativeTransform(p, prim)[0])
        frame0 = frame = _rigid(file, M, p, prim, None, "the entity's transform in its solid")
        a, frame = _mapped(file, ep, attrs[ep], attrs[ep].get("surface"), frame, D)
        built[ep] = _entity(file, ep, a, None, frame)
        frames[ep] = frame0
    for p in entity_prims:
        ep = str(p.GetPath())
        if signs[ep] != "negative":
            continue
        host = _host(file, p, built)
        a = dict(attrs[ep])
        kind = a.get("surface")
        if kind is not None and host is not None:
            if kind != host.surface.kind:
                raise SceneError(f"a negative entity lies on its host's surface "
                                 f"({host.surface.kind!r}); got {kind!r}", file, ep,
                                 "cadlink:surface")
            own = [name for name, _, _ in SURFACES[kind][1] if name in a]
            if not own:  # only the token: the host's surface is meant
                del a["surface"]
        if host is not None:
            host_frame = frames[str(p.GetRelationship("cadlink:host").GetTargets()[0])]
            a, _ = _mapped(file, ep, a, host.surface.kind, host_frame, D, host_frame)
        built[ep] = _entity(file, ep, a, host, None)

    entities = [built[str(p.GetPath())] for p in entity_prims]
    for p in patches:       # the prim's transform in the solid and the scale, baked in
        A = _matrix(cache.ComputeRelativeTransform(p, prim)[0])
        if D is not None:
            A = np.diag([*np.diag(D), 1.0]) @ A
        entities.append(_patch_entity(file, p, A))
    try:
        solid = Solid(path, entities, closed=closed)
    except GeometryError as exc:
        raise _geometry_error(file, exc.entity or path, exc) from None
    mesh = _mesh(file, meshes, prim, cache)
    if mesh is not None and D is not None:
        mesh = (mesh[0] @ D, mesh[1])
    return solid, gprims, mesh


def _mapped(file: str, path: str, attrs: dict, kind, frame: Transform, D, host_frame=None):
    """An entity prim's attributes and frame under the scale ``D`` of its
    solid (None: unscaled)."""
    if D is None:
        return attrs, frame
    try:
        return mapped_attributes(kind, attrs, frame, D, host_frame)
    except GeometryError as exc:
        raise SceneError(f"scale {np.round(np.diag(D), 9).tolist()} on its solid: "
                         f"{exc.message}", file, path, f"cadlink:{exc.parameter}") from None


def _entity(file: str, path: str, attrs: dict, host, frame):
    try:
        return make_entity(path, attrs, host=host, frame=frame)
    except GeometryError as exc:
        raise _geometry_error(file, path, exc) from None
    except (TypeError, ValueError) as exc:
        raise SceneError(f"invalid entity data: {exc}", file, path, None) from None


def _host(file: str, prim: Usd.Prim, built: dict):
    rel = prim.GetRelationship("cadlink:host")
    ep = str(prim.GetPath())
    targets = rel.GetTargets() if rel else []
    if not targets:
        return None  # make_entity reports the missing host
    if len(targets) != 1:
        raise SceneError(f"needs exactly one target (got {len(targets)})", file, ep,
                         "cadlink:host")
    target = str(targets[0])
    if target not in built:
        raise SceneError(f"target {target!r} is not a positive entity of the same solid",
                         file, ep, "cadlink:host")
    return built[target]


def _mesh(file: str, meshes, solid_prim: Usd.Prim, cache) -> tuple | None:
    """The ``cadlink:role = "mesh"`` meshes of a solid, concatenated in the
    solid prim's frame (polygons triangulated by :func:`triangulate`)."""
    if not meshes:
        return None
    verts, faces, offset = [], [], 0
    for p in meshes:
        pts, tris = _mesh_data(file, p)
        M = _matrix(cache.ComputeRelativeTransform(p, solid_prim)[0])
        verts.append(pts @ M[:3, :3].T + M[:3, 3])
        faces.append(tris + offset)
        offset += len(pts)
    return np.vstack(verts), np.vstack(faces)


# ---------------------------------------------------------------------------
# mesh solids: collision Mesh prims and cadlink:meshFile
# ---------------------------------------------------------------------------
def _static(file: str, attr: Usd.Attribute):
    """An attribute's value (:func:`_get`) for geometry that cannot move
    within its solid: every time sample must hold that same value."""
    value = _get(attr)
    samples = attr.GetTimeSamples()
    if samples:
        first = np.asarray(value)
        for t in samples:
            other = np.asarray(attr.Get(t))
            if other.shape != first.shape or not np.array_equal(other, first):
                raise SceneError(
                    f"is time-sampled with different values ({len(samples)} samples, first "
                    f"differing at time {t:g}); a mesh is rigid in its solid: author one value",
                    file, str(attr.GetPrim().GetPath()), attr.GetName())
    return value


def _mesh_data(file: str, prim: Usd.Prim) -> tuple[np.ndarray, np.ndarray]:
    """A Mesh prim's points ``(n, 3)`` (its own frame) and triangles
    ``(m, 3)``: polygons triangulated, ``leftHanded`` flipped, validated
    naming the attribute (:func:`cadlink.meshfiles.triangulate`)."""
    m = UsdGeom.Mesh(prim)
    pts = _static(file, m.GetPointsAttr())
    counts = _static(file, m.GetFaceVertexCountsAttr())
    idx = _static(file, m.GetFaceVertexIndicesAttr())
    pts = np.zeros((0, 3)) if pts is None else np.array(pts, dtype=float).reshape(-1, 3)
    counts = np.zeros(0, np.int64) if counts is None else np.array(counts, dtype=np.int64)
    idx = np.zeros(0, np.int64) if idx is None else np.array(idx, dtype=np.int64)
    left = m.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
    return pts, triangulate(pts, counts, idx, left, file=file, prim=str(prim.GetPath()))


def _empty_mesh(prim: Usd.Prim) -> bool:
    """Whether a Mesh prim authors no points or no faces."""
    m = UsdGeom.Mesh(prim)
    pts, counts = _get(m.GetPointsAttr()), _get(m.GetFaceVertexCountsAttr())
    return pts is None or len(pts) == 0 or counts is None or len(counts) == 0


def _approximation(prim: Usd.Prim) -> str | None:
    """``physics:approximation`` (``PhysicsMeshCollisionAPI``) when authored
    or the API is applied, else None: what a physics engine would check
    instead of the triangles."""
    attr = prim.GetAttribute("physics:approximation")
    if prim.HasAPI(UsdPhysics.MeshCollisionAPI) or (attr and attr.HasAuthoredValue()):
        value = UsdPhysics.MeshCollisionAPI(prim).GetApproximationAttr().Get()
        return None if value is None else str(value)
    return None


def _mesh_shape(file: str, prim: Usd.Prim, owner: str, name: str, source: str,
                V: np.ndarray, T: np.ndarray, L: np.ndarray, polygons: int,
                mesh_file: str | None, attribute: str) -> tuple[Solid, MeshShape]:
    """A mesh solid named ``name`` of vertices ``V`` (the shape's frame)
    mapped by ``L`` (4x4: shape frame -> solid frame, any scale or shear,
    baked into the vertices exactly; a mirror flips the winding), and the
    report's record of it."""
    A = L[:3, :3]
    V = V @ A.T + L[:3, 3]
    if np.linalg.det(A) < 0:
        T = T[:, [0, 2, 1]]
    try:
        solid = mesh_solid(name, V, T)
    except GeometryError as exc:
        raise SceneError(exc.message, file, str(prim.GetPath()), attribute) from None
    tm = solid.meshes[0]
    # the properly crossing pairs of triangles not sharing a vertex
    crossings = len(self_intersections(tm))
    return solid, MeshShape(owner, str(prim.GetPath()), source, mesh_file, polygons,
                            len(tm.triangles), int(tm.dropped), bool(tm.closed), tm.problem,
                            _approximation(prim), crossings)


def _mesh_prim_shape(file: str, prim: Usd.Prim, owner: str, L: np.ndarray
                     ) -> tuple[Solid, MeshShape]:
    """A collision Mesh prim as a mesh solid in its solid's frame."""
    V, T = _mesh_data(file, prim)
    counts = _get(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr())
    return _mesh_shape(file, prim, owner, str(prim.GetPath()), "prim", V, T, L,
                       len(counts), None, "faceVertexIndices")


def _mesh_file_attr(prim: Usd.Prim) -> Usd.Attribute | None:
    attr = prim.GetAttribute("cadlink:meshFile")
    return attr if attr and attr.HasAuthoredValue() else None


def _mesh_file_shape(file: str, prim: Usd.Prim, owner: str, L: np.ndarray, cache
                     ) -> tuple[Solid, list[str], tuple | None, MeshShape]:
    """A ``cadlink:role = "solid"`` prim with ``asset cadlink:meshFile``: the
    file's triangles (stage units, times ``cadlink:meshScale``) as a mesh
    solid in its solid's frame, with the prim's gprims and its
    ``cadlink:role = "mesh"`` mesh."""
    path = str(prim.GetPath())
    attr = _mesh_file_attr(prim)
    _typed(file, attr)
    asset = _static(file, attr)
    where = asset.path if isinstance(asset, Sdf.AssetPath) else str(asset)
    resolved = asset.resolvedPath if isinstance(asset, Sdf.AssetPath) else ""
    if not resolved:
        layer = attr.GetPropertyStack()[0].layer if attr.GetPropertyStack() else None
        base = f" (relative to {layer.realPath or layer.identifier})" if layer else ""
        raise SceneError(f"mesh file {where!r} not found{base}", file, path, "cadlink:meshFile")
    try:
        V, T = read_mesh_file(resolved)
    except SceneError as exc:
        raise SceneError(f"{resolved}: {exc.message}", file, path, "cadlink:meshFile") from None
    scale_attr = prim.GetAttribute("cadlink:meshScale")
    if scale_attr and scale_attr.HasAuthoredValue():
        _typed(file, scale_attr)
        k = np.asarray(_py(_static(file, scale_attr)), dtype=float)
        if not (np.isfinite(k).all() and (k > 0).all()):
            raise SceneError(f"must be three finite numbers > 0 (got {k.tolist()})", file, path,
                             "cadlink:meshScale")
        V = V * k
    gprims = [path] if prim.IsA(UsdGeom.Gprim) else []
    meshes = []
    for p in _subtree(prim, file):
        if _is_entity(p):
            raise SceneError("a solid is its entity prims or its cadlink:meshFile, not both "
                             f"(entity {p.GetPath()})", file, path, "cadlink:meshFile")
        if p.IsA(UsdGeom.Gprim):
            gprims.append(str(p.GetPath()))
        if _role(file, p) == "mesh":
            if not p.IsA(UsdGeom.Mesh):
                raise SceneError("cadlink:role = \"mesh\" needs a UsdGeom.Mesh prim", file,
                                 str(p.GetPath()), "cadlink:role")
            meshes.append(p)
    solid, record = _mesh_shape(file, prim, owner, path, "file", V, T, L, len(T), resolved,
                                "cadlink:meshFile")
    mesh = _mesh(file, meshes, prim, cache)
    if mesh is not None:
        mesh = (mesh[0] @ L[:3, :3].T + L[:3, 3], mesh[1])
    return solid, gprims, mesh, record


# ---------------------------------------------------------------------------
# native gprims
# ---------------------------------------------------------------------------
_NATIVE = (UsdGeom.Cube, UsdGeom.Sphere, UsdGeom.Cylinder, UsdGeom.Cone, UsdGeom.Capsule)
_DISPLAY_PURPOSES = (UsdGeom.Tokens.render, UsdGeom.Tokens.proxy)


def _native_shape(file: str, prim: Usd.Prim, B: np.ndarray) -> tuple[Solid, np.ndarray]:
    """A native gprim as a solid in its own frame, its authored size scaled
    by ``B`` (the linear part of prim frame -> solid frame) wherever the
    scaled shape is still exactly of its kind; with the rotation of the
    shape's frame in the solid.

    A Cube takes any scale along its axes; a Cylinder or Cone any scale
    along its axis and an equal one across it; a Sphere and a Capsule a
    uniform scale only (caps and balls must stay round)."""
    path, kind = str(prim.GetPath()), str(prim.GetTypeName())
    split = _scales(B)
    if split is None:
        raise SceneError(f"the {kind} is sheared in its solid (a non-uniform scale above a "
                         "rotation); no cadlink entity is a sheared " + kind.lower(),
                         file, path, "xformOpOrder")
    Q, sc = split

    def val(name):
        # the schema's type, whatever was authored (USD hands back a
        # "string radius" as a str under the schema's double)
        value, want = prim.GetAttribute(name).Get(), ("token" if name == "axis" else "double")
        if not isinstance(value, str if want == "token" else float):
            raise SceneError(f"must be of type {want} (authored as {type(value).__name__} "
                             f"{value!r})", file, path, name)
        return value

    def refuse_scale(why: str):
        raise SceneError(f"scale {np.round(sc, 9).tolist()} in its solid: {why}", file, path,
                         "xformOp:scale")

    uniform = bool(np.abs(sc - sc[0]).max() <= _SCALE_TOL * sc[0])
    try:
        if prim.IsA(UsdGeom.Cube):
            solid = box_solid(path, val("size") * sc)
        elif prim.IsA(UsdGeom.Sphere) or prim.IsA(UsdGeom.Capsule):
            if not uniform:
                refuse_scale(f"a {kind} stays a {kind.lower()} only under a uniform scale")
            if prim.IsA(UsdGeom.Sphere):
                solid = sphere_solid(path, val("radius") * sc[0])
            else:
                solid = capsule_solid(path, val("radius") * sc[0], val("height") * sc[0],
                                      str(val("axis")))
        else:
            axis = str(val("axis"))
            k = "XYZ".index(axis) if axis in ("X", "Y", "Z") else 2
            across = np.delete(sc, k)
            if not abs(across[0] - across[1]) <= _SCALE_TOL * across[1]:
                refuse_scale(f"a {kind} stays circular only under an equal scale across its "
                             f"axis ({axis})")
            fn = cylinder_solid if prim.IsA(UsdGeom.Cylinder) else cone_solid
            solid = fn(path, val("radius") * across[0], val("height") * sc[k], axis)
    except GeometryError as exc:
        raise SceneError(exc.message, file, path, exc.parameter) from None
    return solid, Q


# ---------------------------------------------------------------------------
# NurbsPatch prims
# ---------------------------------------------------------------------------
#: Nurbs / Region parameters -> the NurbsPatch attribute they come from.
_PATCH_NAMES = {"uDegree": "uOrder", "vDegree": "vOrder", "uKnots": "uKnots",
                "vKnots": "vKnots", "points": "points", "weights": "pointWeights",
                "uPeriodic": "uForm", "vPeriodic": "vForm", "uRange": "uRange",
                "vRange": "vRange"}
_FORMS = ("open", "closed", "periodic")
#: Trim-curve ends closer than this (relative to the loop's size) meet.
_TRIM_CLOSE = 1e-9


def _patch_value(file: str, prim: Usd.Prim, name: str, kind: str, required: bool = True):
    """A NurbsPatch attribute as ``kind``: ``int``, ``ints`` (1-D int array),
    ``reals`` (1-D), ``rows2``/``rows3`` ((n, 2)/(n, 3)), ``pair`` (2,);
    None when not authored and not ``required``."""
    path = str(prim.GetPath())
    attr = prim.GetAttribute(name)
    value = _py(_get(attr)) if attr and attr.HasAuthoredValue() else None
    if value is None:
        if required:
            raise SceneError("is required for a NurbsPatch collision prim", file, path, name)
        return None
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise SceneError(f"must be an int (got {value!r})", file, path, name)
        return int(value)
    want = {"ints": (1,), "reals": (1,), "rows2": (2, 2), "rows3": (2, 3), "pair": (1, 2)}[kind]
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SceneError("must be an array of numbers", file, path, name) from None
    if kind != "pair" and a.size == 0:
        return a.reshape((0, *want[1:]))
    if a.ndim != want[0] or (a.ndim == 2 and a.shape[1] != want[1]) or (
            kind == "pair" and a.shape != (2,)):
        raise SceneError(f"has the wrong shape {a.shape}", file, path, name)
    if not np.all(np.isfinite(a)):
        raise SceneError("must be finite (NaN or infinity found)", file, path, name)
    if kind == "ints":
        if not np.all(a == np.round(a)):
            raise SceneError("must be integers", file, path, name)
        return a.astype(int)
    return a


def _form(file: str, prim: Usd.Prim, name: str) -> bool:
    """``uForm``/``vForm``: ``closed`` and ``periodic`` both wrap (the net
    closes on itself; the surface checks that it does), ``open`` does not."""
    value = prim.GetAttribute(name).Get()
    if value is None:
        return False
    if str(value) not in _FORMS:
        raise SceneError(f"must be one of {list(_FORMS)} (got {value!r})", file,
                         str(prim.GetPath()), name)
    return str(value) != "open"


def _trim_loops(file: str, prim: Usd.Prim) -> tuple[np.ndarray, list[int], list] | None:
    """The trim curves of a NurbsPatch as loop arrays: vertices ``(N, 2)``
    (each curve's start), counts per loop and one NurbsCurve per edge
    (from its vertex to the next one), or None without trim curves.

    The USD encoding (RenderMan's RiTrimCurve): ``trimCurve:counts`` curves
    per loop, then per curve its order, vertex count, ``count + order``
    knots and parameter range; ``trimCurve:points`` homogeneous ``(u w, v w,
    w)``. A loop's curves run end to start; a loop of fewer than three
    curves is split at mid-parameters into three or more edges."""
    path = str(prim.GetPath())
    counts = _patch_value(file, prim, "trimCurve:counts", "ints", False)
    if counts is None or counts.size == 0:
        return None

    def bad(message, name):
        return SceneError(message, file, path, name)

    if np.any(counts < 1):
        raise bad("every loop needs at least one curve", "trimCurve:counts")
    n = int(counts.sum())
    orders = _patch_value(file, prim, "trimCurve:orders", "ints")
    nverts = _patch_value(file, prim, "trimCurve:vertexCounts", "ints")
    knots = _patch_value(file, prim, "trimCurve:knots", "reals")
    points = _patch_value(file, prim, "trimCurve:points", "rows3")
    ranges = _patch_value(file, prim, "trimCurve:ranges", "rows2", False)
    for name, arr in (("trimCurve:orders", orders), ("trimCurve:vertexCounts", nverts)):
        if len(arr) != n:
            raise bad(f"needs one value per curve ({n}, the sum of trimCurve:counts; got "
                      f"{len(arr)})", name)
    if np.any(orders < 2):
        raise bad("every order must be >= 2", "trimCurve:orders")
    if np.any(nverts < orders):
        raise bad("every curve needs at least order vertices", "trimCurve:vertexCounts")
    if len(knots) != int((nverts + orders).sum()) and len(points) != int(nverts.sum()):
        raise bad(f"the vertex counts (sum {int(nverts.sum())}) match neither the "
                  f"{len(points)} trimCurve:points nor the {len(knots)} trimCurve:knots",
                  "trimCurve:vertexCounts")
    if len(knots) != int((nverts + orders).sum()):
        raise bad(f"needs {int((nverts + orders).sum())} knots (vertexCount + order per "
                  f"curve; got {len(knots)})", "trimCurve:knots")
    if len(points) != int(nverts.sum()):
        raise bad(f"needs {int(nverts.sum())} points (the sum of trimCurve:vertexCounts; "
                  f"got {len(points)})", "trimCurve:points")
    if ranges is not None and len(ranges) not in (0, n):
        raise bad(f"needs one range per curve ({n}; got {len(ranges)})", "trimCurve:ranges")
    if np.any(points[:, 2] <= 0):
        raise bad("every weight w (the third coordinate) must be > 0", "trimCurve:points")
    names = ("trimCurve:orders", "trimCurve:knots", "trimCurve:points", "trimCurve:points")
    curves = []
    ko = po = 0
    for i in range(n):
        k, m = int(orders[i]), int(nverts[i])
        h = points[po:po + m]
        try:
            c = NurbsCurve(k - 1, knots[ko:ko + m + k], h[:, :2] / h[:, 2:], h[:, 2],
                           names=names)
        except GeometryError as exc:
            raise bad(f"curve {i}: {exc.message}", exc.parameter) from None
        if ranges is not None and len(ranges):
            lo, hi = (float(x) for x in ranges[i])
            d0, d1 = c.domain
            slack = 1e-12 * max(1.0, d1 - d0)
            if not (d0 - slack <= lo < hi <= d1 + slack):
                raise bad(f"curve {i}: [{lo!r}, {hi!r}] must be increasing within the "
                          f"curve's knot domain [{d0!r}, {d1!r}]", "trimCurve:ranges")
            c = trimmed_curve(c, max(lo, d0), min(hi, d1))
        curves.append(c)
        ko += m + k
        po += m
    verts, edges, out_counts = [], [], []
    start = 0
    for li, cnt in enumerate(counts):
        loop = curves[start:start + cnt]
        start += cnt
        while len(loop) < 3:       # split the longest-spanned curve at its middle
            j = int(np.argmax([c.domain[1] - c.domain[0] for c in loop]))
            c = loop[j]
            mid = 0.5 * (c.domain[0] + c.domain[1])
            loop[j:j + 1] = [trimmed_curve(c, c.domain[0], mid), trimmed_curve(c, mid, c.domain[1])]
        ends = np.array([[c.points(c.domain[0])[0], c.points(c.domain[1])[0]] for c in loop])
        size = max(float(np.ptp(ends.reshape(-1, 2), axis=0).max()), 1e-300)
        gap = np.linalg.norm(ends[:, 1] - np.roll(ends[:, 0], -1, axis=0), axis=1)
        if gap.max() > _TRIM_CLOSE * size:
            j = int(np.argmax(gap))
            raise bad(f"loop {li} does not close: its curve {j} ends at "
                      f"{ends[j, 1].tolist()}, the next starts at "
                      f"{ends[(j + 1) % len(loop), 0].tolist()}", "trimCurve:points")
        verts.append(ends[:, 0])
        edges.extend(loop)
        out_counts.append(len(loop))
    return np.vstack(verts), out_counts, edges


def _patch_entity(file: str, prim: Usd.Prim, A: np.ndarray) -> Entity:
    """A NurbsPatch prim as a positive ``nurbs`` entity whose control points
    are mapped by the affine ``A`` (4, 4) (prim frame -> solid frame: a
    B-spline takes any affine map exactly, weights unchanged); its region
    the ``uRange``/``vRange`` and the trim loops. USD orders ``points`` with
    u varying fastest (v the row): the net is their transpose."""
    path = str(prim.GetPath())
    nu = _patch_value(file, prim, "uVertexCount", "int")
    nv = _patch_value(file, prim, "vVertexCount", "int")
    for name, count in (("uVertexCount", nu), ("vVertexCount", nv)):
        if count < 2:
            raise SceneError(f"must be >= 2 (got {count})", file, path, name)
    order = {}
    for name in ("uOrder", "vOrder"):
        order[name] = _patch_value(file, prim, name, "int")
        if order[name] < 2:
            raise SceneError(f"must be >= 2 (got {order[name]})", file, path, name)
    uk = _patch_value(file, prim, "uKnots", "reals")
    vk = _patch_value(file, prim, "vKnots", "reals")
    P = _patch_value(file, prim, "points", "rows3")
    if len(P) != nu * nv:
        raise SceneError(f"needs uVertexCount x vVertexCount = {nu * nv} points (got "
                         f"{len(P)})", file, path, "points")
    w = _patch_value(file, prim, "pointWeights", "reals", False)
    if w is not None and w.size:
        if len(w) != nu * nv:
            raise SceneError(f"needs one weight per point ({nu * nv}; got {len(w)})", file,
                             path, "pointWeights")
        w = w.reshape(nv, nu).T
    P = P @ A[:3, :3].T + A[:3, 3]
    net = P.reshape(nv, nu, 3).transpose(1, 0, 2)
    u_range = _patch_value(file, prim, "uRange", "pair", False)
    v_range = _patch_value(file, prim, "vRange", "pair", False)
    trims = _trim_loops(file, prim)
    try:
        surface = Nurbs(order["uOrder"] - 1, order["vOrder"] - 1, uk, vk, net,
                        None if w is None or not w.size else w,
                        _form(file, prim, "uForm"), _form(file, prim, "vForm"))
        if trims is None:
            region = Region(u_range, v_range)
        else:
            region = Region.from_arrays(trims[0], trims[1], None, u_range, v_range,
                                        curves=trims[2])
        return Entity(surface, region, name=path)
    except GeometryError as exc:
        name = exc.parameter or ""
        name = _PATCH_NAMES.get(name, "trimCurve:points" if name.startswith("loops") else name)
        raise SceneError(exc.message, file, path, name or None) from None


# ---------------------------------------------------------------------------
# collision semantics (UsdPhysics) and bodies
# ---------------------------------------------------------------------------
def _display_only(prim: Usd.Prim, collision_api: bool) -> str | None:
    """Why a native gprim or mesh is not collision geometry (None when it
    is): on a stage using ``PhysicsCollisionAPI`` that API alone decides
    (``"no CollisionAPI"``, ``"disabled"`` for ``physics:collisionEnabled =
    false``); elsewhere ``purpose = "render"``/``"proxy"`` prims are display
    only."""
    if collision_api:
        if not prim.HasAPI(UsdPhysics.CollisionAPI):
            return "no CollisionAPI"
        if UsdPhysics.CollisionAPI(prim).GetCollisionEnabledAttr().Get() is False:
            return "disabled"
        return None
    purpose = UsdGeom.Imageable(prim).ComputePurpose()
    return "display purpose" if purpose in _DISPLAY_PURPOSES else None


def _owner(prim: Usd.Prim, bodies: set[str]) -> str | None:
    """The rigid body holding ``prim`` (itself included), None outside bodies."""
    p = prim
    while p and not p.IsPseudoRoot():
        if str(p.GetPath()) in bodies:
            return str(p.GetPath())
        p = p.GetParent()
    return None


@dataclass
class _Shapes:
    """What a stage's traversal found: collision shapes per solid (a rigid
    body's path, or the shape's own), every gprim per body, what was left
    out."""

    owners: dict[str, list[tuple[str, Usd.Prim]]] = field(default_factory=dict)
    body_gprims: dict[str, list[str]] = field(default_factory=dict)
    disabled: list[str] = field(default_factory=list)
    incomplete: list[Incomplete] = field(default_factory=list)


def _shapes(file: str, stage: Usd.Stage, bodies: set[str], collision_api: bool) -> _Shapes:
    out = _Shapes()
    it = iter(Usd.PrimRange(stage.GetPseudoRoot(), _PREDICATE))
    next(it)
    for prim in it:
        path = str(prim.GetPath())
        body = _owner(prim, bodies)
        if body is not None and prim.IsA(UsdGeom.Gprim):
            out.body_gprims.setdefault(body, []).append(path)
        role = _role(file, prim)
        if role == "solid":  # nested solids are solids of their own
            out.owners.setdefault(body or path, []).append(("solid", prim))
            out.incomplete += _omitted(file, prim, body or path)
        if role is not None:
            continue
        mesh = prim.IsA(UsdGeom.Mesh)
        patch = prim.IsA(UsdGeom.NurbsPatch)
        if not (mesh or patch or any(prim.IsA(t) for t in _NATIVE)) or _under_role(prim):
            continue
        if mesh and prim.GetAttribute("cadlink:display").Get() is True:
            continue              # an annotated layer's display mesh: a picture only
        why = _display_only(prim, collision_api)
        if why == "disabled":
            out.disabled.append(path)
        if why is not None:
            continue
        if mesh and _empty_mesh(prim):
            out.incomplete.append(Incomplete(
                body or path, f"collision Mesh {path}",
                "the Mesh has no points or no faces: nothing to check (author its geometry, "
                "or mark display meshes purpose = \"render\")"))
            continue
        out.owners.setdefault(body or path, []).append(
            ("mesh" if mesh else "patch" if patch else "native", prim))
    return out


def _omitted(file: str, prim: Usd.Prim, owner: str) -> list[Incomplete]:
    """What the scene's writer left out of a solid (``cadlink:omitted``,
    ``"what: why"`` each: the faces a STEP import could not map)."""
    attr = prim.GetAttribute("cadlink:omitted")
    if not (attr and attr.HasAuthoredValue()):
        return []
    _typed(file, attr)
    out = []
    for text in attr.Get() or ():
        what, _, why = str(text).partition(": ")
        out.append(Incomplete(owner, what, why or "left out by the tool that wrote the scene"))
    return out


def _under_role(prim: Usd.Prim) -> bool:
    """Whether an ancestor has a ``cadlink:role`` (its gprims are its own)."""
    p = prim.GetParent()
    while p and not p.IsPseudoRoot():
        attr = p.GetAttribute("cadlink:role")
        if attr and attr.HasAuthoredValue():
            return True
        p = p.GetParent()
    return False


def _placed_mesh(mesh: tuple | None, frame: Transform) -> tuple | None:
    return None if mesh is None else (frame.apply(mesh[0]), mesh[1])


def _scene_solid(file: str, stage: Usd.Stage, owner: str, items, cache,
                 gprims: list[str]) -> SceneSolid:
    """The solid of one owner: a rigid body (every collision shape below it,
    each one shell) or a shape alone; its pose is the rigid part of the
    owner's world transform, its shapes carry the rest (scale) exactly."""
    prim = stage.GetPrimAtPath(owner)
    pose, K = _polar(file, _matrix(cache.GetLocalToWorldTransform(prim)), prim, None)
    parts, meshes, records = [], [], []
    for kind, shape in items:
        sp = str(shape.GetPath())
        if shape == prim:  # a shape alone: its solid frame is its rigid frame
            L = np.eye(4)
            L[:3, :3] = K
        else:
            L = pose.inverse().as_matrix() @ _matrix(cache.GetLocalToWorldTransform(shape))
        if kind == "mesh" or (kind == "solid" and _mesh_file_attr(shape) is not None):
            # triangles take any affine map exactly: L is baked into the vertices
            if kind == "mesh":
                (solid, record), own, mesh = _mesh_prim_shape(file, shape, owner, L), [sp], None
            else:
                solid, own, mesh, record = _mesh_file_shape(file, shape, owner, L, cache)
            records.append(record)
            parts.append((solid, Transform.identity()))
            meshes.append(mesh)
            gprims.extend(g for g in own if g not in gprims)
            continue
        if kind == "patch":     # an open surface solid: the affine L baked into its net
            parts.append((Solid(sp, [_patch_entity(file, shape, L)], closed=False),
                          Transform.identity()))
            meshes.append(None)
            gprims.extend(g for g in [sp] if g not in gprims)
            continue
        if kind == "solid":
            split = _scales(L[:3, :3])
            if split is None:
                raise SceneError("the cadlink solid is sheared in its solid (a non-uniform "
                                 "scale above a rotation)", file, sp, "xformOpOrder")
            Q = split[0]
            solid, own, mesh = _cadlink_shape(file, shape, cache, split[1])
        else:
            (solid, Q), own, mesh = _native_shape(file, shape, L[:3, :3]), [sp], None
        # a shape alone, unscaled: its frame is the solid's
        frame = Transform.identity() if Q is _EYE and shape == prim else Transform(Q, L[:3, 3])
        parts.append((solid, frame))
        meshes.append(_placed_mesh(mesh, frame))
        gprims.extend(g for g in own if g not in gprims)
    if (len(parts) == 1 and parts[0][0].name == owner
            and parts[0][1].isclose(Transform.identity(), 1e-12)):
        solid = parts[0][0].posed(pose)
    else:
        try:
            solid = Solid.union(owner, parts, pose)
        except GeometryError as exc:
            raise _geometry_error(file, exc.entity or owner, exc) from None
    mesh = None
    if all(m is not None for m in meshes):
        counts = np.cumsum([0] + [len(m[0]) for m in meshes])
        mesh = (np.vstack([m[0] for m in meshes]),
                np.vstack([m[1] + o for m, o in zip(meshes, counts[:-1], strict=True)]))
    return SceneSolid(owner, solid, gprims, mesh, K, records)


# ---------------------------------------------------------------------------
# filters
# ---------------------------------------------------------------------------
def _solid_of(path: str, solid_paths: list[str], below: bool) -> set[str]:
    """The innermost solid holding ``path``, else (``below``) every solid
    below it."""
    p = Sdf.Path(path)
    holders = [s for s in solid_paths if p.HasPrefix(Sdf.Path(s))]
    if holders:
        return {max(holders, key=len)}
    return {s for s in solid_paths if Sdf.Path(s).HasPrefix(p)} if below else set()


def _pairs(a: set[str], b: set[str]) -> set[frozenset[str]]:
    return {frozenset((x, y)) for x in a for y in b if x != y}


def _filters(stage: Usd.Stage, prims, solids: list[SceneSolid], bodies: set[str],
             shapes: dict[str, list[str]]) -> dict[frozenset[str], set[str]]:
    """Filtered pairs with their reasons: ``joint`` (a joint without
    ``physics:collisionEnabled = true`` between them), ``filteredPairs``
    (``UsdPhysicsFilteredPairsAPI``), ``group`` (``UsdPhysics.CollisionGroup``
    filtering, every shape pair of the two). A relationship target (or the
    prim holding ``physics:filteredPairs``) inside a solid stands for that
    solid, except a rigid body with no shapes (an empty link: its own
    body, no solid); on stages without rigid bodies one above solids for
    every solid below it."""
    paths = [s.path for s in solids]
    out: dict[frozenset[str], set[str]] = {}

    def body_of(target: str) -> set[str]:
        if target in bodies and target not in paths:
            return set()
        return _solid_of(target, paths, not bodies)

    def add(pairs, reason):
        for pair in pairs:
            out.setdefault(pair, set()).add(reason)

    for prim in prims:
        path = str(prim.GetPath())
        if prim.IsA(UsdPhysics.Joint):
            joint = UsdPhysics.Joint(prim)
            if not joint.GetCollisionEnabledAttr().Get():
                ends = [set().union(*(body_of(str(t)) for t in rel.GetTargets()))
                        for rel in (joint.GetBody0Rel(), joint.GetBody1Rel())]
                add(_pairs(*ends), "joint")
        rel = prim.GetRelationship("physics:filteredPairs")
        if rel:
            mine = _solid_of(path, paths, True)
            for t in rel.GetTargets():
                add(_pairs(mine, _solid_of(str(t), paths, True)), "filteredPairs")
    table = UsdPhysics.CollisionGroup.ComputeCollisionGroupTable(stage)
    groups = [str(g) for g in table.GetGroups()]
    if groups:
        queries = [UsdPhysics.CollisionGroup.Get(stage, g).GetCollidersCollectionAPI()
                   .ComputeMembershipQuery() for g in groups]
        member = {sp: [i for i, q in enumerate(queries) if q.IsPathIncluded(sp)]
                  for s in paths for sp in shapes[s]}

        def apart(x: str, y: str) -> bool:
            return any(not table.IsCollisionEnabled(i, j) for i in member[x] for j in member[y])

        add({frozenset((a, b)) for k, a in enumerate(paths) for b in paths[k + 1:]
             if all(apart(x, y) for x in shapes[a] for y in shapes[b])}, "group")
    return out


# ---------------------------------------------------------------------------
# load_scene
# ---------------------------------------------------------------------------
def load_scene(path: str | os.PathLike, allow_incomplete: bool = False) -> Scene:
    """Open a USD file and read its solids per the scene contract (a STEP
    file, ``.step``/``.stp``, is imported in memory first: :mod:`cadlink.step`).

    Solids are the UsdPhysics rigid bodies (``PhysicsRigidBodyAPI``), each
    the union of the collision shapes below it down to the next body, and
    outside bodies each collision shape on its own. Collision shapes are the
    ``cadlink:role = "solid"`` Xformables (entities: their descendant prims
    with ``cadlink:surface``, not entering nested solids; or the triangles
    of their ``cadlink:meshFile``; and their NurbsPatch prims), the native
    Cube, Sphere, Cylinder, Cone and Capsule gprims, the NurbsPatch prims
    (open surface solids of one exact ``nurbs`` entity) and the Mesh prims (mesh solids: polygons
    triangulated, transforms baked into the vertices) with no
    ``cadlink:role`` on them or above them that are collision geometry: on a stage using
    ``PhysicsCollisionAPI`` those with it (and ``physics:collisionEnabled``
    not false), elsewhere those whose purpose is not render or proxy.
    Scale on native gprims is exact where the shape keeps its kind (see
    ``docs/scene.md``). Poses are the rigid part of the world transforms,
    in stage units and axes, unconverted.

    Input that cannot be read completely (a STEP face with no cadlink
    surface, a collision Mesh with no faces) is bad input unless ``allow_incomplete``:
    then the scene lists it in :attr:`Scene.incomplete`
    (:mod:`cadlink.incomplete`).

    Raises
    ------
    SceneError
        For a missing or unreadable file, or bad cadlink data — naming the
        file, the prim path and the attribute; for incomplete input without
        ``allow_incomplete``.
    """
    file = os.fspath(path)
    if not os.path.isfile(file):
        raise SceneError("no such file", file)
    if file.lower().endswith(STEP_SUFFIXES):
        # the stage names each unmapped face on its solid (cadlink:omitted)
        scene = _read(step_stage(import_step(file)), file, allow_incomplete)
        scene.inline = True
        return scene
    try:
        layer = Sdf.Layer.Find(file)
        if layer is not None:  # already open: read the file as it is now
            layer.Reload()
        stage = Usd.Stage.Open(file, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        text = " ".join(str(exc).split())
        raise SceneError(f"not a readable USD file ({text})", file) from None
    if stage is None:
        raise SceneError("not a readable USD file", file)
    return _read(stage, file, allow_incomplete)


def _composition(stage: Usd.Stage) -> list[Incomplete]:
    """The composition errors of a stage as omissions: a sublayer,
    reference or payload that cannot be opened, a prim path it does not
    have, a cycle — each naming the prim that introduces it (``/`` for the
    layer stack) and, in USD's words, the layer and the arc."""
    out = []
    for err in stage.GetCompositionErrors():
        site = err.rootSite.path if err.rootSite is not None else None
        path = str(site) if site is not None and not site.isEmpty else "/"
        kind = str(err.errorType).rsplit(".", 1)[-1].removeprefix("ErrorType_")
        what = re.sub(r"(?<!^)(?=[A-Z])", " ", kind).lower()      # "invalid asset path"
        out.append(Incomplete(path, f"composition error: {what}", " ".join(str(err).split())))
    return out


def _metadata(file: str, stage: Usd.Stage) -> None:
    """The stage metadata cadlink reads, as UsdGeom and Usd define them:
    ``metersPerUnit`` and ``timeCodesPerSecond`` finite and > 0, ``upAxis``
    Y or Z; ``defaultPrim`` naming a prim of the stage (referencing the file
    without a prim path would bring nothing)."""
    for key, value in (("metersPerUnit", UsdGeom.GetStageMetersPerUnit(stage)),
                       ("timeCodesPerSecond", stage.GetTimeCodesPerSecond())):
        if not (np.isfinite(value) and value > 0):
            raise SceneError(f"must be a finite number > 0 (got {value})", file, None, key)
    axis = UsdGeom.GetStageUpAxis(stage)
    if axis not in (UsdGeom.Tokens.y, UsdGeom.Tokens.z):
        raise SceneError(f"must be \"Y\" or \"Z\" (got {axis!r})", file, None, "upAxis")
    name = stage.GetRootLayer().defaultPrim
    if name and not stage.GetDefaultPrim():
        raise SceneError(f"names {name!r}, which the stage does not have", file, None,
                         "defaultPrim")


def _read(stage: Usd.Stage, file: str, allow_incomplete: bool = False) -> Scene:
    _metadata(file, stage)
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    prims = list(Usd.PrimRange(stage.GetPseudoRoot(), _PREDICATE))[1:]
    collision_api = any(p.HasAPI(UsdPhysics.CollisionAPI) for p in prims)
    bodies = {str(p.GetPath()) for p in prims if p.HasAPI(UsdPhysics.RigidBodyAPI)}
    found = _shapes(file, stage, bodies, collision_api)
    found.incomplete[:0] = _composition(stage)
    if not allow_incomplete:
        refuse(file, found.incomplete)
    solids = [_scene_solid(file, stage, owner, items, cache,
                           list(found.body_gprims.get(owner, [])))
              for owner, items in found.owners.items()]
    solids.sort(key=lambda s: s.path)
    shapes = {o: [str(p.GetPath()) for _, p in items] for o, items in found.owners.items()}
    reasons = _filters(stage, prims, solids, bodies, shapes)
    scene = Scene(file, stage, solids, set(reasons),
                  float(UsdGeom.GetStageMetersPerUnit(stage)),
                  str(UsdGeom.GetStageUpAxis(stage)), incomplete=found.incomplete,
                  filter_reasons={p: sorted(r) for p, r in reasons.items()},
                  disabled=found.disabled)
    scene._caches[None] = cache
    scene._loaded_poses = {s.path: s.solid.pose for s in solids}
    if not solids:
        raise SceneError("has no solid to check: no cadlink:role = \"solid\" prim, no "
                         "collision Cube, Sphere, Cylinder, Cone or Capsule, no rigid body "
                         "with collision shapes" + (" (see the omissions: "
                         f"{found.incomplete[0]}{' ...' if len(found.incomplete) > 1 else ''})"
                         if found.incomplete else ""), file)
    return scene
