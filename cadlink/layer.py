"""The annotated layer of ``cadlink check --out`` (``docs/layer.md``).

:func:`write_layer` writes a NEW layer over the source scene: the source is
its only sublayer (by a path relative to the new layer's folder; a bundled
sample by the name of its copy beside the layer, :func:`sample_copy`) and
is never written to. The layer holds

- ``customLayerData["cadlink"]``: tool version, tolerance, frames checked,
  colliding pairs, first collision time;
- per solid an ``over`` with ``bool cadlink:colliding`` (time-sampled when
  more than one frame was checked, else a default value) and
  ``rel cadlink:collidesWith`` (the solids it collides with at any checked
  time); the gprims of a solid that collides get a constant
  ``primvars:displayColor``: red at its colliding times and, at its other
  checked times, the colour the source gives them (grey when it has none);
  with a safety margin, ``bool cadlink:near`` too, and orange at the times
  the solid is near another (free, closer than the margin) without colliding;
- ``/CadlinkResults``: per colliding pair a ``Scope`` holding a linear
  ``BasisCurves`` ``curves`` (the world intersection polylines) and a
  ``Points`` ``points`` (the world witness points), time-sampled (empty at
  the checked times where the pair is free), each with ``rel cadlink:solids``
  (the two solids) and ``token cadlink:kind`` (``surface`` or
  ``containment``).

It plays in a viewer at the source's rate: it authors the source's
``timeCodesPerSecond`` and ``framesPerSecond`` and a start/end time code
covering its samples; a plan's step times (seconds) become time codes at
that rate (:attr:`cadlink.checking.CheckRun.time_codes`). Colours step from
one checked time to the next (the previous value is authored again just
before each change), moving links are posed by ``xformOp:translate`` and
``xformOp:orient`` (rigid between samples). A solid with no gprim of its own
(entity solids) gets a display mesh, its tessellation, ``<solid>/cadlink_display``;
instances holding solids are made non-instanceable, so that the overs on
their solids compose.

A scene imported in memory from a file USD cannot read (STEP,
``Scene.inline``) is not sublayered: the layer carries its content.

The layer is written through :class:`cadlink.io.Outputs`: to a temporary
file in the destination folder, renamed over the destination together
with the run's other outputs, so OUT is written whole or not at all.
"""

from __future__ import annotations

import os
import shutil
import weakref
from dataclasses import replace
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from cadlink.entities import CadlinkError, GeometryError, SceneError, Solid, Transform

from . import __version__
from .bundled import bundled_sample
from .checking import CheckRun
from .io import Outputs, validate_outputs
from .meshfiles import solid_triangles
from .scene import Scene

__all__ = ["annotated_layer", "colour_gprims", "display_meshes", "finish_layer", "new_layer",
           "pair_name", "sample_copy", "set_sublayer", "stage_layer", "sublayer_path",
           "time_code", "write_layer"]

_RED = Vt.Vec3fArray([Gf.Vec3f(1.0, 0.0, 0.0)])
_GREY = Vt.Vec3fArray([Gf.Vec3f(0.5, 0.5, 0.5)])
_ORANGE = Vt.Vec3fArray([Gf.Vec3f(1.0, 0.55, 0.0)])


def time_code(t: float | None) -> Usd.TimeCode:
    """The USD time code of a checked time (None: the default time)."""
    return Usd.TimeCode.Default() if t is None else Usd.TimeCode(t)


def _source_color(scene: Scene, gprim: str, t: float | None):
    """The colour the source gives ``gprim`` at ``t``: its ``displayColor``,
    inherited from its ancestors; for a prim the source does not have (a
    display mesh), its nearest ancestor's; grey when there is none."""
    stage = scene.stage
    path = Sdf.Path(gprim)
    prim = stage.GetPrimAtPath(path)
    while not prim and path.pathElementCount > 1:
        path = path.GetParentPath()
        prim = stage.GetPrimAtPath(path)
    if not prim:
        return _GREY
    pv = UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance("displayColor")
    if pv and pv.HasAuthoredValue():
        v = pv.Get(time_code(t))
        if v is not None and len(v) > 0:
            return Vt.Vec3fArray([Gf.Vec3f(*map(float, c)) for c in v])
    return _GREY


def pair_name(a: str, b: str, used: set[str]) -> str:
    """A prim name for the pair (a, b), unique among ``used`` (added to it)."""
    leaf = Tf.MakeValidIdentifier(f"{a.rsplit('/', 1)[-1]}_{b.rsplit('/', 1)[-1]}")
    name, k = leaf, 1
    while name in used:
        name, k = f"{leaf}_{k}", k + 1
    used.add(name)
    return name


def _world_scale(scene: Scene, path: str) -> np.ndarray | None:
    """The constant scale in the source's world transform of ``path`` at the
    default time (the lengths of its axes), None when it is 1 (a rigid pose)."""
    prim = scene.stage.GetPrimAtPath(path)
    if not prim:
        return None
    M = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(prim), dtype=float)[:3, :3]
    scale = np.linalg.norm(M, axis=1)        # rows: USD's row-vector convention
    return None if np.allclose(scale, 1.0, rtol=0, atol=1e-12) else scale


def _write_transforms(stage: Usd.Stage, scene: Scene, codes, transforms) -> None:
    """Time-sampled world poses of moving links: an ``over`` per link with
    ``xformOpOrder = ["!resetXformStack!", "xformOp:translate",
    "xformOp:orient"]`` (and ``"xformOp:scale"``, constant, when the source
    scales the prim), so the pose is the prim's world transform as is
    (ancestors ignored). Translations interpolate linearly and quaternions
    by slerp (each on the side of the previous one), so the pose stays rigid
    between samples; a matrix would be interpolated entry by entry."""
    codes = [t for t in codes if t is not None]
    for path, mats in sorted(transforms.items()):
        mats = np.asarray(mats, dtype=float).reshape(-1, 4, 4)
        if len(mats) != len(codes):
            raise CadlinkError(f"{path}: {len(mats)} transforms for {len(codes)} times")
        xf = UsdGeom.Xformable(stage.OverridePrim(path))
        xf.SetResetXformStack(True)
        move = xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
        turn = xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)
        scale = _world_scale(scene, path)
        if scale is not None:
            xf.AddScaleOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*scale.tolist()))
        last = None
        for t, M in zip(codes, mats, strict=True):
            q = Gf.Matrix4d(M.T.tolist()).ExtractRotationQuat()
            if last is not None and Gf.Dot(q, last) < 0:
                q = -q                      # the short way round from the last sample
            move.Set(Gf.Vec3d(*M[:3, 3].tolist()), Usd.TimeCode(t))
            turn.Set(q, Usd.TimeCode(t))
            last = q


def new_layer(scene: Scene, scale: float) -> tuple[Sdf.Layer, Usd.Stage, dict[str, list[str]]]:
    """An anonymous layer and a stage on it with the source's units, up
    axis, default prim, time codes per second, frames per second and (when
    it has one) time range; its instances holding solids made
    non-instanceable and a display mesh for each solid with no gprim
    (:func:`display_meshes`, chordal tolerance ``scale`` x 3e-3). Returns
    the layer, the stage and, per solid, the gprims to colour."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    if scene.inline:                  # the source is not USD: carry its content
        layer.TransferContent(scene.stage.GetRootLayer())
    stage = Usd.Stage.Open(layer)
    src = scene.stage
    if src is not None:
        UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(src))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(src))
        if src.HasDefaultPrim():
            layer.defaultPrim = src.GetDefaultPrim().GetName()
        stage.SetTimeCodesPerSecond(src.GetTimeCodesPerSecond())
        stage.SetFramesPerSecond(src.GetFramesPerSecond())
        if src.HasAuthoredTimeCodeRange():
            stage.SetStartTimeCode(src.GetStartTimeCode())
            stage.SetEndTimeCode(src.GetEndTimeCode())
    _uninstance(stage, scene)
    return layer, stage, display_meshes(stage, scene, 3e-3 * float(scale))


def _uninstance(stage: Usd.Stage, scene: Scene) -> None:
    """``instanceable = false`` on every instance that holds a solid or is
    one (all the instances above it, when they nest): opinions below an
    instance are ignored by USD, so the solid's annotations would not show."""
    for s in scene.solids:
        prim = scene.stage.GetPrimAtPath(s.path)
        while prim and (prim.IsInstance() or prim.IsInstanceProxy()):
            if prim.IsInstance():
                stage.OverridePrim(prim.GetPath()).SetInstanceable(False)
            prim = prim.GetParent()


_DISPLAY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _display_mesh(solid: Solid, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """The solid's display triangles ``(vertices, faces)`` in its own frame:
    a mesh solid's own triangles (no re-tessellation), else its
    tessellation at ``tolerance``; made once per solid and tolerance (every
    layer of one scene, e.g. a batch's jobs, shows the same meshes)."""
    meshes = _DISPLAY.setdefault(solid, {})
    if tolerance not in meshes:
        if solid.mesh_only:
            meshes[tolerance] = solid_triangles(solid)
        else:
            mesh = solid.tessellate(tolerance, Transform())
            meshes[tolerance] = (np.asarray(mesh.vertices), np.asarray(mesh.faces))
    return meshes[tolerance]


def display_meshes(stage: Usd.Stage, scene: Scene, tolerance: float) -> dict[str, list[str]]:
    """A drawable ``Mesh`` ``<solid>/cadlink_display`` (the solid's
    tessellation at chordal ``tolerance`` or, for a mesh solid, its own
    triangles, in the solid's frame, so it moves
    with the solid; ``bool cadlink:display = true``; the solid's source
    colour) for each solid with no gprim of its own, such as an entity
    solid. A solid whose tessellation fails gets ``string cadlink:displayError``
    (why) instead: the check does not depend on its picture. Returns per
    solid the gprims that show it: its own, that mesh, or none."""
    out = {}
    for s in scene.solids:
        if s.gprims:
            out[s.path] = list(s.gprims)
            continue
        try:
            vertices, faces = _display_mesh(s.solid, tolerance)
        except GeometryError as exc:
            stage.OverridePrim(s.path).CreateAttribute(
                "cadlink:displayError", Sdf.ValueTypeNames.String, custom=True).Set(str(exc))
            out[s.path] = []
            continue
        path = f"{s.path}/cadlink_display"
        spec = Sdf.CreatePrimInLayer(stage.GetRootLayer(), path)    # overs above it
        spec.specifier, spec.typeName = Sdf.SpecifierDef, "Mesh"
        m = UsdGeom.Mesh(stage.GetPrimAtPath(path))
        m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(vertices, np.float32)))
        m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
        m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
            np.ascontiguousarray(np.asarray(faces).reshape(-1), dtype=np.int32)))
        m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        m.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(m.GetPointsAttr().Get()))
        m.GetPrim().CreateAttribute("cadlink:display", Sdf.ValueTypeNames.Bool,
                                    custom=True).Set(True)
        m.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            _source_color(scene, path, None))
        out[s.path] = [path]
    return out


def colour_gprims(stage: Usd.Stage, scene: Scene, gprims, times, colours: dict) -> None:
    """A constant ``displayColor`` on ``gprims``: ``colours[t]`` at the times
    it names, the source's colour at the others (one default value when only
    one time was checked). Colours step: before each change the previous
    colour is authored again at the time code just before it (a colour array
    would otherwise fade from one sample to the next)."""
    sampled = len(times) > 1
    for g in gprims:
        pv = UsdGeom.PrimvarsAPI(stage.OverridePrim(g)).CreatePrimvar(
            "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant)
        if not sampled:
            pv.Set(colours.get(times[0], _source_color(scene, g, times[0])))
            continue
        last = None
        for t in times:
            value = colours.get(t, _source_color(scene, g, t))
            if last is not None and value != last:
                pv.Set(last, Usd.TimeCode(float(np.nextafter(t, -np.inf))))
            pv.Set(value, time_code(t))
            last = value


def finish_layer(stage: Usd.Stage, scene: Scene, codes, transforms=None) -> None:
    """Links' transforms and the time range: the source's (when it has one)
    widened to the layer's time codes ``codes`` when there are several. The
    caller then drops its stage and sets the sublayer on the bare layer
    (:func:`set_sublayer`), so that no stage recomposes against a path
    relative to an anonymous layer."""
    if transforms:
        _write_transforms(stage, scene, codes, transforms)
    codes = [t for t in codes if t is not None]
    if len(codes) > 1:
        ranged = stage.HasAuthoredTimeCodeRange()
        stage.SetStartTimeCode(min([*codes, stage.GetStartTimeCode()] if ranged else codes))
        stage.SetEndTimeCode(max([*codes, stage.GetEndTimeCode()] if ranged else codes))


def set_sublayer(layer: Sdf.Layer, sublayer: str | None) -> Sdf.Layer:
    """The source as the layer's only sublayer (none for an inline scene)."""
    layer.subLayerPaths = [sublayer] if sublayer else []
    return layer


def sample_copy(source: str | os.PathLike | None, out: str | os.PathLike) -> Path | None:
    """Where the layer ``out`` gets its copy of the source, when the source is
    a bundled sample (:func:`cadlink.bundled.bundled_sample`) and ``out`` is
    in another folder: the sample's name beside ``out``. The layer then
    sublayers that copy by its bare name, so it resolves wherever the layer
    is moved together with it, or beside any copy of the sample (a path
    into the installed package would not). None for any other source.

    Raises
    ------
    SceneError
        When a different file of that name is beside ``out`` already.
    """
    sample = bundled_sample(source) if source else None
    if sample is None:
        return None
    dest = Path(out).parent.resolve() / sample.name
    if dest == sample:
        return None
    if dest.exists() and (not dest.is_file() or dest.read_bytes() != sample.read_bytes()):
        raise SceneError(f"the layer sublayers a copy of the bundled sample {sample.name} "
                         "beside it, and another file of that name is there; write the "
                         "layer in another folder", file=str(dest))
    return dest


def stage_layer(written: Outputs, out: str | os.PathLike, layer: Sdf.Layer, scene: Scene
                ) -> None:
    """Stage the annotated ``layer`` of ``scene`` at ``out`` and, when the
    source is a bundled sample, the copy of it that the layer sublayers
    (:func:`sample_copy`; not written again when it is there already)."""
    copy = sample_copy(scene.file if not scene.inline else None, out)
    if copy is not None and not copy.exists():
        sample = Path(scene.file)
        written.file(copy, lambda tmp: shutil.copyfile(sample, tmp), "copy of the sample")
    written.layer(out, layer)


def sublayer_path(scene: Scene, out: Path) -> str | None:
    """The source scene's path relative to the folder of the layer ``out``
    (None for an inline scene, whose content the layer carries); for a
    bundled sample, its copy's beside ``out`` (:func:`sample_copy`): its name."""
    if not scene.file:
        raise CadlinkError("the scene has no source file to sublayer")
    if scene.inline:
        return None
    source = sample_copy(scene.file, out) or Path(scene.file).resolve()
    folder = out.parent.resolve()
    return os.path.relpath(source, folder).replace(os.sep, "/")


def _build(run: CheckRun, sublayer: str, transforms=None,
           seconds: list[float] | None = None) -> Sdf.Layer:
    """The layer of ``run``, whose frame times are the layer's time codes
    (``seconds``: a plan's step times they stand for)."""
    scene = run.scene
    layer, stage, shown = new_layer(scene, run.scale)
    times = run.times
    sampled = len(times) > 1
    pairs = run.colliding_pairs()
    partners = run.collides_with()
    first = run.first_collision_time
    layer.customLayerData = {"cadlink": {
        "version": __version__,
        "tolerance": float(run.tolerance),
        "geometricTolerance": float(run.geometric),
        "frames": len(times),
        "times": Vt.DoubleArray([t for t in times if t is not None]),
        "collidingPairs": len(pairs),
        "pairs": Vt.StringArray([f"{a} {b}" for a, b in pairs]),
        "colliding": bool(pairs),
        # a time code; "none" without collision, "default" at the default time
        "firstCollisionTime": float(first) if first is not None
        else ("default" if pairs else "none"),
        "timeCodesPerSecond": float(stage.GetTimeCodesPerSecond()),
        **({"seconds": Vt.DoubleArray(seconds)} if seconds is not None else {}),
        **({"margin": float(run.margin), "nearPairs": len(run.near_pairs())}
           if run.margin is not None else {}),
    }}
    # colliding times per solid
    hit: dict[str, set] = {s.path: set() for s in scene.solids}
    for (a, b), hits in pairs.items():
        for t, _ in hits:
            hit.setdefault(a, set()).add(t)
            hit.setdefault(b, set()).add(t)
    near: dict[str, set] = {s.path: set() for s in scene.solids}
    for (a, b), hits in run.near_pairs().items():
        for t, _ in hits:
            near.setdefault(a, set()).add(t)
            near.setdefault(b, set()).add(t)
    for s in scene.solids:
        prim = stage.OverridePrim(s.path)
        flags = [("cadlink:colliding", hit[s.path])]
        if run.margin is not None:
            flags.append(("cadlink:near", near[s.path] - hit[s.path]))
        for name, at in flags:
            attr = prim.CreateAttribute(name, Sdf.ValueTypeNames.Bool, custom=True)
            if sampled:
                for t in times:
                    attr.Set(t in at, time_code(t))
            else:
                attr.Set(bool(at))
        prim.CreateRelationship("cadlink:collidesWith", custom=True).SetTargets(
            [Sdf.Path(p) for p in partners.get(s.path, [])])
        if hit[s.path] or near[s.path]:
            colours = dict.fromkeys(near[s.path], _ORANGE) | dict.fromkeys(hit[s.path], _RED)
            colour_gprims(stage, scene, shown[s.path], times, colours)
    width = float(run.scale) * 2e-3
    if pairs:
        UsdGeom.Scope.Define(stage, "/CadlinkResults")
    used: set[str] = set()
    for (a, b), hits in pairs.items():
        base = f"/CadlinkResults/{pair_name(a, b, used)}"
        UsdGeom.Scope.Define(stage, base)
        curves = UsdGeom.BasisCurves.Define(stage, f"{base}/curves")
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateWidthsAttr(Vt.FloatArray([width]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        points = UsdGeom.Points.Define(stage, f"{base}/points")
        points.CreateWidthsAttr(Vt.FloatArray([2 * width]))
        points.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        at = dict(hits)
        kinds = {r.kind for _, r in hits}
        for prim in (curves.GetPrim(), points.GetPrim()):
            prim.CreateRelationship("cadlink:solids", custom=True).SetTargets(
                [Sdf.Path(a), Sdf.Path(b)])
            kind = prim.CreateAttribute("cadlink:kind", Sdf.ValueTypeNames.Token, custom=True)
            kind.Set(hits[0][1].kind)
            if len(kinds) > 1:
                for t, r in hits:
                    kind.Set(r.kind, time_code(t))
        pts_attr, cnt_attr = curves.CreatePointsAttr(), curves.CreateCurveVertexCountsAttr()
        wit_attr = points.CreatePointsAttr()
        for t in (times if sampled else times[:1]):
            r = at.get(t)
            lines = [np.asarray(p, float).reshape(-1, 3) for p in r.polylines] if r else []
            lines = [p for p in lines if len(p) >= 2]
            verts = np.vstack(lines) if lines else np.zeros((0, 3))
            code = time_code(t)
            pts_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in verts]), code)
            cnt_attr.Set(Vt.IntArray([len(p) for p in lines]), code)
            wp = np.asarray(r.points, float).reshape(-1, 3) if r else np.zeros((0, 3))
            wit_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in wp]), code)
    finish_layer(stage, scene, times, transforms)
    del stage                     # the sublayer is set on the bare layer (not composed here)
    return set_sublayer(layer, sublayer)


def annotated_layer(scene: Scene, run: CheckRun, out_path: str | os.PathLike,
                    transforms=None) -> Sdf.Layer:
    """The annotated layer of ``run`` (see the module docs), made for the
    destination ``out_path``: the source is sublayered by a path relative
    to its folder (:func:`sublayer_path`). Written by :func:`stage_layer`.

    The layer's times are ``run.time_codes``: a plan's step times (seconds)
    x the source's ``timeCodesPerSecond``, listed in
    ``customLayerData["cadlink"]["seconds"]``.

    ``transforms`` (``cadlink plan``): optional ``{prim path: (n, 4, 4)}``
    world matrices (column-vector convention), one per checked time of
    ``run``; each prim gets an ``over`` with a time-sampled
    ``xformOp:translate`` and ``xformOp:orient`` after
    ``!resetXformStack!``, so the motion plays under the annotations.

    Raises
    ------
    CadlinkError
        When the scene has no source file.
    """
    rel = sublayer_path(scene, Path(out_path))
    # the layer annotates the scene given, at the time codes of its stage
    frames = [replace(f, time=code) for f, code in zip(run.frames, run.time_codes, strict=True)]
    seconds = run.times if run.in_seconds else None
    return _build(CheckRun(scene, run.tolerance, run.geometric, run.scale, frames,
                           run.filtered, run.margin), rel, transforms, seconds)


def write_layer(scene: Scene, run: CheckRun, out_path: str | os.PathLike,
                force: bool = False, transforms=None) -> Path:
    """Validate ``out_path`` and write the :func:`annotated_layer` of ``run``
    there, whole or not at all (a transaction of one output, two with the
    copy of a bundled sample: :func:`stage_layer`).

    Raises
    ------
    CadlinkError
        When OUT exists and ``force`` is not set, or OUT cannot be written
        (nothing is written then); when the scene has no source file; when
        another file has the name of a bundled sample's copy beside OUT.
    """
    out = validate_outputs([scene.file], layers=[out_path], force=force)[0]
    layer = annotated_layer(scene, run, out, transforms)
    with Outputs() as written:
        stage_layer(written, out, layer, scene)
    return out
