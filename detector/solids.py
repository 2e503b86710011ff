"""Solid versus solid: culling, entity pairs, containment.

:func:`decide` is the verdict for two posed solids under a resolved
:class:`~detector.core.Context`: solid hulls first (k-DOPs of exact extents,
:mod:`entities.hull`), then GJK for two convex solids, then entity hulls,
then the exact pair algorithms (:func:`detector.pairs.entity_pair`) on the
surviving entity pairs; when no surface interferes and both solids are
closed, the containment test decides whether one lies wholly inside the
other. With a margin, a free pair's distance query
(:func:`detector.distance.free_distance`) is answered with the verdict.
The public queries over requests are in :mod:`detector.queries`.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable

import numpy as np

from cadlink.entities import Entity, Solid, Transform
from cadlink.entities.hull import PosedHull

from .contact import shares_volume
from .core import (
    CollisionRequest,
    CollisionResult,
    Context,
    DistanceRequest,
    DistanceResult,
    PosedEntity,
)
from .distance import free_distance
from .gjk import gjk_verdict
from .mesh_entities import triangles_entity
from .meshes import mesh_shells, mesh_verdict, tree_box, triangle_name
from .pairs import entity_pair
from .rays import point_in_solid

__all__ = ["containment", "context_for", "decide"]


def context_for(solids: Iterable[Solid], request: CollisionRequest | None = None) -> Context:
    """The request resolved for these solids: each pair's tolerance is the
    relative tolerance times the larger of the pair's own sizes
    (:meth:`Context.pair`; pose-independent, so one context serves every
    pose and a verdict does not change when the scene is moved rigidly or
    scaled, nor when an unrelated solid is added), or the request's
    absolute one; the context's own ``tol`` is the largest of them."""
    size = max((s.size for s in solids), default=0.0)
    return (request or CollisionRequest()).context(size)


def _candidates(solid: Solid, hull: PosedHull,
                pad: float) -> list[tuple[Entity, PosedEntity, PosedHull]]:
    """The solid's positive entities whose hulls are not separated from
    ``hull`` (the other solid's), posed, with their world hulls — those of
    its analytic shells only (a mesh shell's faces are not built)."""
    if any(m is not None for m in solid.meshes):
        hulls = [(e, e.hull.posed(solid.pose)) for e in solid.analytic_positives]
    else:
        hulls = list(zip(solid.positives, solid.entity_hulls(), strict=True))
    apart = _boxes_apart([h for _, h in hulls], [hull], pad)[:, 0]
    return [(e, PosedEntity(e, solid.pose, solid.holes(e)), h)
            for (e, h), out in zip(hulls, apart, strict=True)
            if not out and not h.separated(hull, pad)]


def _boxes_apart(ha: list[PosedHull], hb: list[PosedHull], pad: float) -> np.ndarray:
    """``(len(ha), len(hb))`` bools: :meth:`PosedHull.box_separated` of every
    pair at once (the same comparisons), so that the per-pair hull test only
    runs where the boxes meet."""
    if not ha or not hb:
        return np.zeros((len(ha), len(hb)), dtype=bool)
    la, ua = np.array([h.lo for h in ha]), np.array([h.hi for h in ha])
    lb, ub = np.array([h.lo for h in hb]), np.array([h.hi for h in hb])
    return (np.any(ua[:, None] < lb[None] - pad, axis=2)
            | np.any(ub[None] < la[:, None] - pad, axis=2))


#: Per entity: ``{hole ids: (weak refs of the holes, (u, v) or None)}``, the
#: first grid point of :func:`_material_point` in the entity's material with
#: those holes (parameters only: pose-free, so found once per entity and
#: shared by every posed copy of its solid).
_MATERIAL_UV: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _material_uv(e: Entity, holes: tuple[Entity, ...]) -> tuple[float, float] | None:
    """The first point of a 9 x 9 grid of the entity's rect in its material
    (with ``holes``), or None; cached (:data:`_MATERIAL_UV`)."""
    per = _MATERIAL_UV.get(e)
    if per is None:
        per = _MATERIAL_UV[e] = {}
    key = tuple(id(h) for h in holes)
    got = per.get(key)
    if got is not None and all(r() is h for r, h in zip(got[0], holes, strict=True)):
        return got[1]
    u0, u1, v0, v1 = e.rect
    g = np.linspace(0.1, 0.9, 9)
    uu, vv = np.meshgrid(u0 + g * (u1 - u0), v0 + g * (v1 - v0))
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    ok = e.material(uv, holes).astype(bool)
    found = (uv[ok][0, 0], uv[ok][0, 1]) if ok.any() else None
    per[key] = (tuple(weakref.ref(h) for h in holes), found)
    return found


def _material_point(solid: Solid, pose: Transform, shell: int = 0) -> np.ndarray:
    """A world point of the skin of one of the solid's shells (inside its
    material)."""
    for e in solid.shells[shell]:
        found = _material_uv(e, solid.holes(e))
        if found is not None:
            return e.points(found[0], found[1], pose)
    raise ValueError(f"solid {solid.name!r} has no material")


def decide(a: Solid, b: Solid, ctx: Context, first_only: bool = False,
           margin: float | None = None) -> CollisionResult:
    """Exact verdict for two posed solids (see the module docs).

    Parameters
    ----------
    first_only : bool
        Stop at the first interfering entity pair (verdict only).
    margin : float, optional
        A pair is ``culled`` only when its hulls are farther apart than the
        margin (the verdict does not depend on it); a pair not culled gets
        its distance query deciding the margin (``clearance``).
    """
    ctx = ctx.pair(a, b)
    res = _verdict(a, b, ctx, first_only, margin or 0.0)
    if margin is not None and not res.culled:
        res.clearance = (DistanceResult.contact(res, margin) if res.colliding else
                         free_distance(a, b, ctx, DistanceRequest(threshold=margin)))
    return res


def _verdict(a: Solid, b: Solid, ctx: Context, first_only: bool,
             margin: float) -> CollisionResult:
    pad = ctx.tol.geometric
    hull_a, hull_b = a.world_hull(), b.world_hull()
    if hull_a.separated(hull_b, pad + margin):
        return CollisionResult(a.name, b.name, False, culled=True)
    both_meshes = a.mesh_only and b.mesh_only
    if a.convex is not None and b.convex is not None and not both_meshes:
        # Solid-level closed form: GJK on the exact convex solids (two meshes:
        # their hierarchies are faster than GJK on thousands of vertices).
        (la, ha), (lb, hb) = a.bounds(), b.bounds()
        size = float(max(np.max(ha - la), np.max(hb - lb)))
        v = gjk_verdict(a, a.pose, b, b.pose, pad, size)
        if v is not None and not v[0]:
            return CollisionResult(a.name, b.name, False)
        if v is not None and first_only and not _nested((la, ha), (lb, hb), pad):
            # they meet and neither box holds the other: the surfaces cross
            return CollisionResult(a.name, b.name, True, "surface", v[1], points=v[2][None])
    res = CollisionResult(a.name, b.name, False, touching=True)
    if any(m is not None for m in (*a.meshes, *b.meshes)):
        if _mesh_surfaces(a, b, ctx, first_only, res):
            return res
    ents_a, ents_b = _candidates(a, hull_b, pad), _candidates(b, hull_a, pad)
    apart = _boxes_apart([h for *_, h in ents_a], [h for *_, h in ents_b], pad)
    for i, (ea, pa, h1) in enumerate(ents_a):
        for j, (eb, pb, h2) in enumerate(ents_b):
            if apart[i, j] or h1.separated(h2, pad):
                continue
            r = entity_pair(pa, pb, ctx)
            if r.colliding:
                res.touching &= r.touching
                _record(res, [(ea.name, eb.name)], r.points, r.polylines)
                if first_only:
                    return res
    if res.colliding:
        res.touching = res.touching and not shares_volume(a, b, res.points, ctx)
        return res
    res.touching = False
    return _containment(a, b, ctx, res)


def _record(res: CollisionResult, names: list[tuple[str, str]], points: np.ndarray,
            polylines: list[np.ndarray] = ()) -> None:
    """Add interfering pairs of entities (or triangles) to a surface verdict."""
    res.colliding, res.kind = True, "surface"
    res.entities.extend(names)
    res.points = np.vstack([res.points, np.asarray(points, float).reshape(-1, 3)])
    res.polylines.extend(polylines)


def containment(a: Solid, b: Solid, ctx: Context) -> CollisionResult:
    """The verdict of two posed solids whose surfaces are proven apart
    (a certified distance bound above twice the tolerance): colliding only
    when a shell of one lies inside the other."""
    return _containment(a, b, ctx.pair(a, b), CollisionResult(a.name, b.name, False))


def _containment(a: Solid, b: Solid, ctx: Context, res: CollisionResult) -> CollisionResult:
    """No surfaces meet: when both solids are closed, a shell of one lies
    wholly inside the other or outside it, as one of its points does (a
    mesh shell's point: one of its vertices). That point outside the other's
    hull settles "outside" before the exact boxes of both are computed."""
    if not (a.closed and b.closed):
        return res
    pad = ctx.tol.geometric
    for inner, outer in ((a, b), (b, a)):
        hull_o = outer.world_hull()
        box_o = None
        for k, mesh in enumerate(inner.meshes):
            if mesh is not None:
                # a few of its vertices outside the other's hull box: not inside
                # (cheaper than the exact boxes of large meshes)
                few = inner.pose.apply(mesh.vertices[::max(1, len(mesh.vertices) // 16)])
                if np.any(few < hull_o.lo - pad) or np.any(few > hull_o.hi + pad):
                    continue
            p = inner.pose.apply(mesh.vertices[:1])[0] if mesh is not None else \
                _material_point(inner, inner.pose, k)
            if np.any(hull_o.directions @ p > hull_o.offsets + pad):
                continue        # a point of the shell outside the other's hull: not inside
            box_o = outer.bounds() if box_o is None else box_o
            if _nested(inner.shell_bounds(k), box_o, pad, one_way=True):
                if point_in_solid(p, outer, ctx):
                    res.colliding, res.kind, res.inside = True, "containment", inner.name
                    res.points = p[None]
                    return res
    return res


def _triangles_entity(mesh, pose: Transform, offset: int, name: str, pe: PosedEntity,
                      ctx: Context) -> tuple[list[str], np.ndarray, bool]:
    """The mesh triangles (near the entity's box in its own frame: tight
    for a tilted cylinder, where its world box is not) that interfere with
    a posed entity, by the batched kernel
    (:func:`detector.mesh_entities.triangles_entity`): their names, world
    witness points, and whether every one only touches."""
    e = pe.entity
    lo, hi = e.surface.extent(np.eye(3), e.rect[None, :])
    place = pose.inverse() @ pe.world           # entity frame -> mesh frame
    tris = tree_box(mesh.bvh, lo[0], hi[0], place.matrix3, place.translation,
                    ctx.tol.geometric)
    if not len(tris):
        return [], np.zeros((0, 3)), True
    corners = pose.apply(mesh.corners[tris].reshape(-1, 3)).reshape(-1, 3, 3)
    hits = triangles_entity(corners, pe, ctx)
    k = np.flatnonzero(hits.colliding)
    return (triangle_name(name, offset, tris[k]), hits.points[k],
            bool(np.all(hits.touching[k])))


def _mesh_surfaces(a: Solid, b: Solid, ctx: Context, first_only: bool,
                   res: CollisionResult) -> bool:
    """The surface interference of two solids of which one at least has a
    mesh shell, recorded in ``res``: mesh shells against mesh shells on their
    hierarchies and triangles (:func:`detector.meshes.mesh_verdict`), mesh
    shells against the other's analytic entities on the triangles near each
    entity's box. True when ``first_only`` and a pair interferes (done)."""
    tol = ctx.tol.geometric
    for _, ma, oa in mesh_shells(a):
        for _, mb, ob in mesh_shells(b):
            h = mesh_verdict(ma, a.pose, mb, b.pose, tol, first_only)
            if len(h):
                res.touching &= not bool(h.crossing.any())
                _record(res, list(zip(triangle_name(a.name, oa, h.ia),
                                      triangle_name(b.name, ob, h.ib), strict=True)), h.points)
                if first_only:
                    return True
    for mesh_side, other, swap in ((a, b, False), (b, a, True)):
        hull = mesh_side.world_hull()
        for _, mesh, offset in mesh_shells(mesh_side):
            for e, pe, _ in _candidates(other, hull, tol):
                tnames, points, touch = _triangles_entity(mesh, mesh_side.pose, offset,
                                                          mesh_side.name, pe, ctx)
                if tnames:
                    res.touching &= touch
                    _record(res, [(e.name, n) if swap else (n, e.name) for n in tnames],
                            points)
                    if first_only:
                        return True
    return False


def _nested(box_i, box_o, pad: float, one_way: bool = False) -> bool:
    """Whether box ``i`` lies inside box ``o`` (or, unless ``one_way``, either
    inside the other), within ``pad``."""
    (lo_i, hi_i), (lo_o, hi_o) = box_i, box_o
    inside = bool(np.all(lo_i >= lo_o - pad) and np.all(hi_i <= hi_o + pad))
    return inside or (not one_way and _nested(box_o, box_i, pad, True))
