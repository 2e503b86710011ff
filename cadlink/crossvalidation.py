"""Mesh-versus-exact cross-validation (``cadlink crossval``).

For every unfiltered pair of solids at every requested frame, two verdicts:

- the **exact** one, from the detector (:func:`detector.check_solids`), with
  the time it took;
- a **mesh** one per chordal tolerance, from manifold3d: the boolean
  intersection of the two solids' meshes — the scene's own
  ``cadlink:role = "mesh"`` mesh when the solid has one (the same at every
  tolerance; source ``scene``), a mesh solid's own triangles (it is its
  own mesh at every tolerance; source ``mesh``), else cadlink's
  tessellation at that tolerance (source ``tessellation``) — colliding
  when the intersection has volume (more than ``1e-12`` of the scene's
  size cubed: round-off of touching meshes is not a collision), with the
  volume and the time the boolean took.

Each mesh verdict is classed ``agree``, ``mesh_false_positive`` (the meshes
overlap, the exact solids do not: an outward or coarse mesh, a near miss)
or ``mesh_false_negative`` (the exact solids interpenetrate, the meshes do
not: a penetration shallower than the chordal sagitta). A disagreement is
explained: for an exact-free pair by the exact distance of the solids, its
certified lower bound and witness points (:mod:`detector.distance`); for an
exact-colliding
pair by its witness point and the gap that remains between the two meshes
(manifold3d's ``min_gap``), which is what the sagitta hid.

Containment (one closed solid wholly inside another) is seen by both: the
boolean's volume is the inner solid's. A surface-only mesh checker
(triangle-triangle tests, as fcl's) would call such a pair free; the pair
carries a note saying so.

Pairs are listed when the exact hulls' world boxes or the scene meshes'
boxes overlap; the others are free for both and counted as culled. A solid
whose mesh manifold3d rejects (not watertight, non-manifold, empty) is
reported with the reason and its pairs are ``skipped`` at that tolerance,
never guessed.
"""

from __future__ import annotations

import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from cadlink.detector import CollisionRequest, CollisionResult, Context, distance
from cadlink.detector.queries import broad_phase, unfiltered_pairs
from cadlink.detector.solids import decide
from cadlink.detector.trajectories import step_pose
from cadlink.entities import CadlinkError, Solid, Transform

from . import __version__
from .checking import progress_bar, seconds_to_time_codes
from .layer import (
    colour_gprims,
    finish_layer,
    new_layer,
    pair_name,
    set_sublayer,
    sublayer_path,
    time_code,
)
from .report import pair_dict, scene_fields, tolerance_fields, with_incomplete
from .scene import Scene

__all__ = ["CLASSES", "CrossFrame", "CrossPair", "CrossvalRun", "MeshVerdict",
           "baseline_changes", "crossval", "crossval_layer", "crossval_report",
           "exact_clearance", "plot", "trajectory_poses"]

CLASSES = ("agree", "mesh_false_positive", "mesh_false_negative")
_VOLUME_EPS = 1e-12          # of the scene size cubed


@dataclass
class MeshVerdict:
    """The mesh verdict of one pair at one chordal tolerance."""

    tolerance: float
    source: str        # "tessellation" or "scene" (a's/b's when they differ; "none": no mesh)
    colliding: bool | None            # None when skipped
    volume: float | None
    seconds: float
    cls: str                          # one of CLASSES, or "skipped"
    gap: float | None = None          # meshes' gap, for a mesh false negative
    error: str | None = None


@dataclass
class CrossPair:
    """One listed pair of a frame: the exact result and its mesh verdicts."""

    exact: CollisionResult
    exact_seconds: float
    mesh: list[MeshVerdict]
    explain: dict | None = None

    @property
    def a(self) -> str:
        return self.exact.a

    @property
    def b(self) -> str:
        return self.exact.b


@dataclass
class CrossFrame:
    time: float | None
    pairs: list[CrossPair]
    pairs_culled: int


@dataclass
class CrossvalRun:
    """Every frame's cross-validated pairs, and the solids that were skipped."""

    scene: Scene
    tolerances: list[float]
    tolerance: float                  # the exact detector's relative tolerance
    geometric: float
    scale: float
    filtered: list[tuple[str, str]]
    frames: list[CrossFrame] = field(default_factory=list)
    skipped: list[dict] = field(default_factory=list)   # {"solid", "tolerance", "reason"}
    mesh_seconds: dict[float, float] = field(default_factory=dict)   # tessellation + build
    in_seconds: bool = False          # the frames are a program's steps (seconds)
    tolerance_abs: float | None = None   # the absolute tolerance of every pair, if asked

    @property
    def time_codes(self) -> list[float | None]:
        """The frame times as time codes of the scene's stage (the layer's
        times): a program's seconds x ``timeCodesPerSecond``, else as they are."""
        times = [f.time for f in self.frames]
        return seconds_to_time_codes(self.scene, times) if self.in_seconds else times

    def counts(self) -> dict[float, dict[str, int]]:
        """Per tolerance, the number of listed pairs (over all frames) per class."""
        out = {t: dict.fromkeys((*CLASSES, "skipped"), 0) for t in self.tolerances}
        for f in self.frames:
            for p in f.pairs:
                for m in p.mesh:
                    out[m.tolerance][m.cls] += 1
        return out

    @property
    def agrees(self) -> bool:
        """Everything agrees at the finest tolerance and nothing was skipped."""
        finest = min(self.tolerances)
        return not self.skipped and all(
            m.cls == "agree" for f in self.frames for p in f.pairs for m in p.mesh
            if m.tolerance == finest)

    @property
    def colliding(self) -> bool:
        """Whether the exact detector found a collision at any frame."""
        return any(p.exact.colliding for f in self.frames for p in f.pairs)


# ---------------------------------------------------------------------------
# meshes
# ---------------------------------------------------------------------------
def _rejections(manifold3d) -> tuple[type[Exception], ...]:
    """The exceptions by which manifold3d refuses a mesh or an operation:
    ``ManifoldError`` (a plain ``Exception`` carrying the status as ``code``)
    from manifold3d 4 on; none in 3.x, which reports through ``status()``."""
    error = getattr(manifold3d, "ManifoldError", None)
    return () if error is None else (error,)


def _status_name(status) -> str:
    """``NotManifold`` for ``Error.NotManifold`` (3.x prints ``Error.NotManifold``,
    4.x ``Not manifold``)."""
    return getattr(status, "name", str(status).rsplit(".", 1)[-1])


def _manifold(vertices, faces, what: str):
    """A manifold3d solid from a triangle mesh, or a CadlinkError saying why not."""
    import manifold3d

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.uint64)
    if len(v) == 0 or len(f) == 0:
        raise CadlinkError(f"{what}: the mesh is empty")
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 \
            or int(f.max()) >= len(v):
        raise CadlinkError(f"{what}: not a triangle mesh (vertices (n, 3), faces (m, 3) "
                           "indexing them)")
    try:
        m = manifold3d.Manifold(manifold3d.Mesh64(v, f))
        status = m.status()
    except _rejections(manifold3d) as exc:
        # manifold3d 4 raises where 3.x returns an empty solid with a status.
        status = exc.code
    except (RuntimeError, ValueError, TypeError) as exc:
        raise CadlinkError(f"{what}: manifold3d cannot read the mesh ({exc})") from None
    if status != manifold3d.Error.NoError:
        raise CadlinkError(f"{what}: manifold3d rejects the mesh "
                           f"({_status_name(status)}: not a closed, "
                           "oriented 2-manifold)")
    if m.is_empty():
        raise CadlinkError(f"{what}: manifold3d makes an empty solid of the mesh")
    return m


def _tessellated(solid: Solid, tolerance: float):
    """The manifold of a solid's tessellation in its own frame; a rigid
    body of several shapes (:meth:`entities.Solid.union`, shells that may
    overlap) is the boolean union of its shells' manifolds."""
    import manifold3d

    what = f"{solid.name} (tessellated at {tolerance:g})"
    mesh = solid.tessellate(tolerance, Transform())
    if len(solid.shells) == 1:
        return _manifold(mesh.vertices, mesh.faces, what)
    parts = [_manifold(c.vertices, c.faces, what) for c in mesh.split(only_watertight=False)]
    return manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)


def _own_mesh(solid: Solid):
    """The manifold of a mesh solid's own triangles (solid frame; the
    shells of a rigid body unioned): the same at every chordal tolerance."""
    import manifold3d

    what = f"{solid.name} (its own triangles)"
    parts = [_manifold(m.vertices, m.triangles, what) for m in solid.meshes]
    if len(parts) == 1:
        return parts[0]
    return manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)


def _meshes(scene: Scene, tolerances: Sequence[float], progress: bool):
    """``{(path, tolerance): (manifold, source) or error text}`` and build
    seconds per tolerance."""
    out: dict = {}
    seconds = dict.fromkeys(tolerances, 0.0)
    jobs = [(s, t) for s in scene.solids for t in tolerances]
    it = progress_bar(jobs, len(jobs), "cadlink crossval: meshes", "mesh", progress)
    scene_mesh: dict[str, object] = {}
    for s, t in it:
        t0 = _time.perf_counter()
        try:
            if s.solid.mesh_only:      # a mesh solid is its own mesh
                if s.path not in scene_mesh:
                    try:
                        scene_mesh[s.path] = _own_mesh(s.solid)
                    except CadlinkError as exc:
                        scene_mesh[s.path] = str(exc)
                m = scene_mesh[s.path]
                out[(s.path, t)] = (m, "mesh") if not isinstance(m, str) else m
            elif s.mesh is not None:
                if s.path not in scene_mesh:
                    try:
                        scene_mesh[s.path] = _manifold(*s.mesh, f"{s.path} (its "
                                                       "cadlink:role = \"mesh\" mesh)")
                    except CadlinkError as exc:
                        scene_mesh[s.path] = str(exc)
                m = scene_mesh[s.path]
                out[(s.path, t)] = (m, "scene") if not isinstance(m, str) else m
            else:
                out[(s.path, t)] = (_tessellated(s.solid, t), "tessellation")
        except CadlinkError as exc:
            out[(s.path, t)] = str(exc)
        seconds[t] += _time.perf_counter() - t0
    return out, seconds


def _placed(m, pose: Transform):
    return m.transform(np.hstack([pose.matrix3, pose.translation[:, None]]))


# ---------------------------------------------------------------------------
# explanations
# ---------------------------------------------------------------------------
def exact_clearance(a: Solid, b: Solid) -> dict:
    """The clearance of two free posed solids (:func:`detector.distance`):
    the exact distance, its certified lower bound, whether the two are within
    1e-6 of the size (``certified``, also ``refined``), the witness points and
    their entities."""
    r = distance(a, b)
    return {"clearance": r.distance, "lower": r.lower, "upper": r.upper,
            "certified": r.certified, "refined": r.certified,
            "witness": r.points.tolist(), "entities": list(r.entities) if r.entities else None}


def _explain(a: Solid, b: Solid, exact: CollisionResult) -> dict:
    if exact.colliding:
        out = {"witness": np.asarray(exact.points[0], float).tolist() if len(exact.points)
               else None, "kind": exact.kind}
        if exact.kind == "containment":
            out["note"] = ("containment: the boolean sees the inner solid's volume; a "
                           "surface-only mesh checker would report this pair free")
        return out
    return exact_clearance(a, b)


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------
def crossval(scene: Scene, tolerances: Sequence[float], times: Sequence[float | None] = (None,),
             poses: Sequence[dict[str, Transform]] | None = None,
             filtered: Sequence[tuple[str, str]] = (), request: CollisionRequest | None = None,
             progress: bool = True) -> CrossvalRun:
    """Cross-validate every unfiltered pair of the scene at each frame.

    Parameters
    ----------
    scene : Scene
    tolerances : sequence of float
        Chordal tolerances of cadlink's tessellations, in stage units.
    times : sequence of float or None
        Frame times (None: the default time).
    poses : sequence of dict, optional
        World pose per solid path, one dict per frame (a robot program's
        steps, ``times`` then being its step times in seconds); default:
        the scene's poses at ``times`` (time codes). Solids missing from
        a dict keep their scene pose at the default time.
    filtered : sequence of (str, str)
        Pairs never checked, besides the scene's own filters.
    request : CollisionRequest, optional
        The exact detector's settings (relative tolerance, resolution);
        intersection curves are never traced here.
    progress : bool
        Progress bars on a terminal for long runs.
    """
    tolerances = sorted({float(t) for t in tolerances}, reverse=True)
    if not tolerances or any(not np.isfinite(t) or t <= 0 for t in tolerances):
        raise CadlinkError(f"tolerances must be numbers > 0 (got {tolerances})")
    request = replace(request or CollisionRequest(), curves=False)
    ctx = scene.context(request)
    rel = request.relative
    scale = scene.size
    paths = [s.path for s in scene.solids]
    run = CrossvalRun(scene, tolerances, rel, ctx.tol.geometric, scale,
                      filtered=scene.skipped_pairs(filtered), in_seconds=poses is not None,
                      tolerance_abs=request.tolerance_abs)
    skip = {frozenset(p) for p in run.filtered}
    meshes, run.mesh_seconds = _meshes(scene, tolerances, progress)
    for (path, t), m in meshes.items():
        if isinstance(m, str):
            run.skipped.append({"solid": path, "tolerance": t, "reason": m})
    by_path = {s.path: s for s in scene.solids}
    pairs = unfiltered_pairs(paths, skip)
    frames = list(times)
    if poses is None:
        poses = [scene.poses(t) for t in frames]
    vol_eps = _VOLUME_EPS * scale ** 3
    pad = ctx.tol.geometric
    it = progress_bar(range(len(frames)), len(frames), "cadlink crossval", "frame", progress)
    for k in it:
        posed = [by_path[p].solid.posed(poses[k].get(p, by_path[p].solid.pose)) for p in paths]
        boxes = [_world_box(s, by_path[p].mesh) for s, p in zip(posed, paths, strict=True)]
        lo, hi = np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes])
        listed = [_pair(posed[i], posed[j], meshes, tolerances, ctx, vol_eps)
                  for i, j in broad_phase(lo, hi, pad, pairs)]
        run.frames.append(CrossFrame(frames[k], listed, len(pairs) - len(listed)))
    return run


def _world_box(solid: Solid, mesh) -> tuple[np.ndarray, np.ndarray]:
    """The box of the solid's hull and, if it has one, of its scene mesh."""
    h = solid.world_hull()
    if mesh is None:
        return h.lo, h.hi
    v = solid.pose.apply(np.asarray(mesh[0], float))
    return np.minimum(h.lo, v.min(axis=0)), np.maximum(h.hi, v.max(axis=0))


def _pair(a: Solid, b: Solid, meshes, tolerances, ctx: Context, vol_eps: float) -> CrossPair:
    import manifold3d

    t0 = _time.perf_counter()
    exact = decide(a, b, ctx)
    seconds = _time.perf_counter() - t0
    verdicts = []
    for t in tolerances:
        ma, mb = meshes[(a.name, t)], meshes[(b.name, t)]
        sa, sb = ("none" if isinstance(m, str) else m[1] for m in (ma, mb))
        source = sa if sa == sb else f"{sa}/{sb}"
        if isinstance(ma, str) or isinstance(mb, str):
            err = ma if isinstance(ma, str) else mb
            verdicts.append(MeshVerdict(t, source, None, None, 0.0, "skipped", error=err))
            continue
        A, B = ma[0], mb[0]
        t0 = _time.perf_counter()
        PA, PB = _placed(A, a.pose), _placed(B, b.pose)
        try:
            inter = PA ^ PB
            status = inter.status()
            volume = float(inter.volume()) if not inter.is_empty() else 0.0
        except _rejections(manifold3d) as exc:
            status, volume = exc.code, float("nan")
        dt = _time.perf_counter() - t0
        if status != manifold3d.Error.NoError or not np.isfinite(volume):
            verdicts.append(MeshVerdict(
                t, source, None, None, dt, "skipped",
                error=f"manifold3d failed on the intersection of {a.name} and {b.name} "
                      f"({_status_name(status)})"))
            continue
        hit = volume > vol_eps
        cls = ("agree" if hit == exact.colliding
               else "mesh_false_positive" if hit else "mesh_false_negative")
        gap = None
        if cls == "mesh_false_negative":
            # search as far as the pair's extent: the gap is the meshes', not the tolerance's
            ha, hb = a.world_hull(), b.world_hull()
            reach = float(np.linalg.norm(np.maximum(ha.hi, hb.hi) - np.minimum(ha.lo, hb.lo)))
            gap = float(PA.min_gap(PB, reach))
        verdicts.append(MeshVerdict(t, source, hit, volume, dt, cls, gap))
    res = CrossPair(exact, seconds, verdicts)
    if any(m.cls in CLASSES[1:] for m in verdicts) or exact.kind == "containment":
        res.explain = _explain(a, b, exact)
    return res


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------
def _key(t: float) -> str:
    return f"{t:g}"


def crossval_report(run: CrossvalRun) -> dict:
    """The JSON report: the contract's ``frames``/``pairs`` shape, each pair
    with ``exact`` and ``mesh`` (one entry per tolerance), and a ``summary``
    counting each class per tolerance."""
    counts = run.counts()
    frames = []
    for f in run.frames:
        pairs = []
        for p in f.pairs:
            d = pair_dict(p.exact)
            d["exact"] = bool(p.exact.colliding)
            d["exact_seconds"] = p.exact_seconds
            d["mesh"] = [{"tolerance": m.tolerance, "source": m.source,
                          "colliding": m.colliding, "volume": m.volume,
                          "seconds": m.seconds, "class": m.cls,
                          **({"gap": m.gap} if m.gap is not None else {}),
                          **({"error": m.error} if m.error else {})} for m in p.mesh]
            if p.explain is not None:
                d["explain"] = p.explain
            pairs.append(d)
        frames.append({"time": f.time, "pairs": pairs})
    if run.in_seconds:
        for f, code in zip(frames, run.time_codes, strict=True):
            f["timeCode"] = code
    first = next((f.time for f in run.frames if any(p.exact.colliding for p in f.pairs)),
                 None)
    colliding = {(p.a, p.b) for f in run.frames for p in f.pairs if p.exact.colliding}
    return with_incomplete({
        "command": "crossval",
        "scene": run.scene.file,
        "tool": {"name": "cadlink", "version": __version__},
        "tolerance": run.tolerance,
        "tolerances": run.tolerances,
        "frames": frames,
        "filtered": [[a, b] for a, b in run.filtered],
        **scene_fields(run.scene, run.filtered),
        "skipped": run.skipped,
        "summary": {
            "frames": len(run.frames),
            "pairs_checked": sum(len(f.pairs) + f.pairs_culled for f in run.frames),
            "pairs_culled": sum(f.pairs_culled for f in run.frames),
            "colliding_pairs": len(colliding),
            "first_collision_time": first,
            "classes": {_key(t): counts[t] for t in run.tolerances},
            "mesh_build_seconds": {_key(t): run.mesh_seconds.get(t, 0.0)
                                   for t in run.tolerances},
            "agree_at_finest": run.agrees,
        },
        **tolerance_fields(run),
    }, run.scene)


def baseline_changes(report: dict, baseline: dict) -> list[dict]:
    """Verdicts that changed since ``baseline`` (an earlier crossval report):
    per frame time, pair and tolerance, the exact verdict or the class, over
    the tolerances both reports checked. A pair missing from one report was
    culled there (free for both, agree)."""
    def index(rep):
        out = {}
        for f in rep.get("frames", []):
            for p in f.get("pairs", []):
                for m in p.get("mesh", []):
                    out[(f.get("time"), p["a"], p["b"], _key(float(m["tolerance"])))] = (
                        bool(p.get("exact", p.get("colliding"))), m.get("class"))
        return out

    def tolerances(rep, idx):
        if "tolerances" in rep:
            return {_key(float(t)) for t in rep["tolerances"]}
        return {k[3] for k in idx}

    now, was = index(report), index(baseline)
    common = tolerances(report, now) & tolerances(baseline, was)
    free = (False, "agree")
    changes = []
    keys = {k for k in set(now) | set(was) if k[3] in common}
    for key in sorted(keys, key=lambda k: (k[0] is not None, k[0] or 0.0, k[1], k[2],
                                           float(k[3]))):
        a, b = was.get(key, free), now.get(key, free)
        if a != b:
            t, pa, pb, tol = key
            changes.append({"time": t, "a": pa, "b": pb, "tolerance": float(tol),
                            "was": {"exact": a[0], "class": a[1]},
                            "now": {"exact": b[0], "class": b[1]}})
    return changes


def trajectory_poses(scene: Scene, kin, Q: np.ndarray) -> list[dict[str, Transform]]:
    """World poses of the scene's solids at each row of joint values ``Q``
    (links by forward kinematics, the rest at their scene pose)."""
    world = kin.fk(np.asarray(Q, float))
    base = {s.path: s.solid.pose for s in scene.solids}
    return [base | {p: step_pose(W[k]) for p, W in world.items() if p in base}
            for k in range(len(Q))]


# ---------------------------------------------------------------------------
# the plot and the layer
# ---------------------------------------------------------------------------
def plot(run: CrossvalRun, path) -> None:
    """A PNG of the run: disagreements per tolerance (false positives and
    negatives, stacked) and the time per pair against tolerance, mesh
    booleans versus the exact verdict (median and range over the pairs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tols = run.tolerances
    counts = run.counts()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    x = np.arange(len(tols))
    fp = [counts[t]["mesh_false_positive"] for t in tols]
    fn = [counts[t]["mesh_false_negative"] for t in tols]
    ax1.bar(x, fp, color="tab:orange", label="mesh false positive")
    ax1.bar(x, fn, bottom=fp, color="tab:purple", label="mesh false negative")
    ax1.set_xticks(x, [f"{t:g}" for t in tols])
    ax1.set_xlabel("chordal tolerance (stage units)")
    ax1.set_ylabel("disagreeing pair verdicts (all frames)")
    total = sum(len(f.pairs) for f in run.frames)
    ax1.set_title(f"mesh vs exact: {total} pair verdicts per tolerance")
    ax1.legend()
    pairs = [p for f in run.frames for p in f.pairs]
    exact = np.array([p.exact_seconds for p in pairs]) * 1e3
    mesh = [np.array([m.seconds for p in pairs for m in p.mesh
                      if m.tolerance == t and m.cls != "skipped"]) * 1e3 for t in tols]
    if len(exact):
        med = [np.median(m) if len(m) else np.nan for m in mesh]
        lo = [np.min(m) if len(m) else np.nan for m in mesh]
        hi = [np.max(m) if len(m) else np.nan for m in mesh]
        ax2.plot(tols, med, "o-", color="tab:blue", label="manifold3d boolean (median)")
        ax2.fill_between(tols, lo, hi, color="tab:blue", alpha=0.15, label="range")
        ax2.axhline(np.median(exact), color="k", label="exact verdict (median)")
        ax2.axhspan(exact.min(), exact.max(), color="k", alpha=0.08)
        ax2.set_xscale("log")
        ax2.set_yscale("log")
        ax2.invert_xaxis()
        ax2.legend()
    ax2.set_xlabel("chordal tolerance (stage units)")
    ax2.set_ylabel("ms per pair")
    ax2.set_title("time per pair")
    name = Path(run.scene.file).name if run.scene.file else "scene"
    fig.suptitle(f"cadlink crossval: {name}, {len(run.frames)} frame(s)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def crossval_layer(scene: Scene, run: CrossvalRun, out_path, transforms=None) -> Sdf.Layer:
    """An annotated layer over the scene marking the disagreeing pairs, made
    for the destination ``out_path`` (written by :class:`cadlink.io.Outputs`).

    Per pair that disagrees at some frame, a ``Points`` prim
    ``/CadlinkResults/Crossval/<a_b>`` at the exact witness points (the
    closest points for a clearance) at the frames where it disagrees (empty
    at the others), time-sampled over all frames, with ``rel cadlink:solids``,
    ``bool cadlink:exactVerdict``, ``bool cadlink:meshVerdict`` (at the finest
    tolerance), ``bool[] cadlink:meshVerdicts`` and ``token[] cadlink:classes``
    (one per tolerance, ``double[] cadlink:tolerances``). Each solid gets
    ``bool cadlink:meshDisagrees`` and, at the frames where it is in a
    disagreeing pair, a magenta ``displayColor`` on its gprims (red is the
    collision colour of ``check`` and ``plan``). The layer's times are
    ``run.time_codes``; ``transforms`` as for
    :func:`cadlink.layer.annotated_layer`.
    """
    rel = sublayer_path(scene, Path(out_path))
    magenta = Vt.Vec3fArray([Gf.Vec3f(1.0, 0.0, 1.0)])
    seconds = [f.time for f in run.frames] if run.in_seconds else None
    run = replace(run, frames=[replace(f, time=code) for f, code
                               in zip(run.frames, run.time_codes, strict=True)],
                  in_seconds=False)
    layer, stage, shown = new_layer(scene, run.scale)
    times = [f.time for f in run.frames]
    sampled = len(times) > 1
    counts = run.counts()
    layer.customLayerData = {"cadlink": {
        "version": __version__, "command": "crossval",
        "tolerances": Vt.DoubleArray(run.tolerances),
        "frames": len(times), "agreeAtFinest": bool(run.agrees),
        "disagreements": Vt.IntArray([counts[t]["mesh_false_positive"]
                                      + counts[t]["mesh_false_negative"]
                                      for t in run.tolerances]),
        "timeCodesPerSecond": float(stage.GetTimeCodesPerSecond()),
        **({"seconds": Vt.DoubleArray(seconds)} if seconds is not None else {}),
    }}
    def disagrees(p: CrossPair) -> bool:
        return any(m.cls in CLASSES[1:] for m in p.mesh)

    hit: dict[str, set] = {s.path: set() for s in scene.solids}
    for f in run.frames:
        for p in f.pairs:
            if disagrees(p):
                hit[p.a].add(f.time)
                hit[p.b].add(f.time)
    # every listed frame of each pair that disagrees somewhere
    bad: dict[tuple[str, str], dict] = {}
    keys = {(p.a, p.b) for f in run.frames for p in f.pairs if disagrees(p)}
    for f in run.frames:
        for p in f.pairs:
            if (p.a, p.b) in keys:
                bad.setdefault((p.a, p.b), {})[f.time] = p
    for s in scene.solids:
        prim = stage.OverridePrim(s.path)
        attr = prim.CreateAttribute("cadlink:meshDisagrees", Sdf.ValueTypeNames.Bool,
                                    custom=True)
        if sampled:
            for t in times:
                attr.Set(t in hit[s.path], time_code(t))
        else:
            attr.Set(bool(hit[s.path]))
        if hit[s.path]:
            colour_gprims(stage, scene, shown[s.path], times, dict.fromkeys(hit[s.path], magenta))
    if bad:
        UsdGeom.Scope.Define(stage, "/CadlinkResults")
        UsdGeom.Scope.Define(stage, "/CadlinkResults/Crossval")
    used: set[str] = set()
    width = float(run.scale) * 4e-3
    finest = run.tolerances.index(min(run.tolerances))
    for (a, b), at in sorted(bad.items()):
        pts = UsdGeom.Points.Define(stage, f"/CadlinkResults/Crossval/{pair_name(a, b, used)}")
        pts.CreateWidthsAttr(Vt.FloatArray([width]))
        pts.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        prim = pts.GetPrim()
        prim.CreateRelationship("cadlink:solids", custom=True).SetTargets(
            [Sdf.Path(a), Sdf.Path(b)])
        prim.CreateAttribute("cadlink:tolerances", Sdf.ValueTypeNames.DoubleArray,
                             custom=True).Set(Vt.DoubleArray(run.tolerances))
        attrs = {name: prim.CreateAttribute(f"cadlink:{name}", kind, custom=True)
                 for name, kind in (("exactVerdict", Sdf.ValueTypeNames.Bool),
                                    ("meshVerdict", Sdf.ValueTypeNames.Bool),
                                    ("meshVerdicts", Sdf.ValueTypeNames.BoolArray),
                                    ("classes", Sdf.ValueTypeNames.TokenArray))}
        for t in (times if sampled else times[:1]):
            code = time_code(t) if sampled else Usd.TimeCode.Default()
            p = at.get(t)                 # not listed: culled, free for both
            witness = _witness_points(p) if p is not None and disagrees(p) else []
            pts.CreatePointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, w))
                                                      for w in witness]), code)
            attrs["exactVerdict"].Set(bool(p is not None and p.exact.colliding), code)
            attrs["meshVerdict"].Set(bool(p is not None and p.mesh[finest].colliding), code)
            attrs["meshVerdicts"].Set(Vt.BoolArray(
                [bool(m.colliding) for m in p.mesh] if p is not None
                else [False] * len(run.tolerances)), code)
            attrs["classes"].Set(Vt.TokenArray(
                [m.cls for m in p.mesh] if p is not None
                else ["agree"] * len(run.tolerances)), code)
    finish_layer(stage, scene, times, transforms)
    del stage
    return set_sublayer(layer, rel)


def _witness_points(p: CrossPair) -> np.ndarray:
    if p.exact.colliding:
        return np.asarray(p.exact.points, float).reshape(-1, 3)
    w = (p.explain or {}).get("witness")
    return np.asarray(w, float).reshape(-1, 3) if w else np.zeros((0, 3))
