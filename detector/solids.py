"""Solid versus solid: culling, entity pairs, containment, batches.

``check_solids`` decides whether two posed solids collide: solid boxes
first, then entity boxes, then the exact pair algorithms
(:func:`detector.pairs.entity_pair`) on the surviving entity pairs; when no
surface interferes and both solids are closed, the containment test decides
whether one lies wholly inside the other. ``check_scene`` does it for many
solids with a broad phase (sweep and prune on the world boxes) and a set of
filtered pairs; ``check_poses`` for many poses of the same two solids.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from entities import TOL, Entity, Solid, Tolerance, Transform

from .core import Context, PosedEntity
from .gjk import gjk_verdict
from .pairs import entity_pair

__all__ = ["SolidPairResult", "check_poses", "check_scene", "check_solids",
           "context_for", "point_in_solid"]

# Ray directions for the parity test: irrational-looking, far from any axis
# or diagonal a CAD model is likely to align with.
_RAYS = np.array([[0.5773502, 0.6123724, 0.5400617], [-0.3125, 0.8237, -0.4731],
                  [0.7071, -0.2113, -0.6748]])
_RAYS /= np.linalg.norm(_RAYS, axis=1, keepdims=True)


@dataclass
class SolidPairResult:
    """The verdict for one pair of solids.

    Attributes
    ----------
    a, b : str
        The solids' names.
    colliding : bool
    kind : str or None
        ``"surface"`` (entities interfere), ``"containment"`` (one solid lies
        wholly inside the other) or None when free.
    touching : bool
        Colliding only by contact within tolerance (no penetration).
    entities : list of (str, str)
        Interfering entity pairs (names of a's and b's entity).
    points : (k, 3) ndarray
        World witness points.
    polylines : list of (m, 3) ndarrays
        World intersection polylines.
    culled : bool
        Separated by the solids' boxes (no exact work done).
    inside : str or None
        For containment, the name of the inner solid.
    """

    a: str
    b: str
    colliding: bool
    kind: str | None = None
    touching: bool = False
    entities: list[tuple[str, str]] = field(default_factory=list)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polylines: list[np.ndarray] = field(default_factory=list)
    culled: bool = False
    inside: str | None = None


def context_for(solids: Iterable[Solid], poses: Iterable[Transform] | None = None,
                tol: Tolerance = TOL, curves: bool = True) -> Context:
    """A context whose tolerances scale with the size of the solids' boxes."""
    solids = list(solids)
    poses = [s.pose for s in solids] if poses is None else list(poses)
    size = 0.0
    for s, p in zip(solids, poses, strict=True):
        lo, hi = s.bounds(p)
        size = max(size, float(np.max(hi - lo)))
    return Context.for_scale(size, tol, curves=curves)


def _posed(solid: Solid, pose: Transform) -> list[tuple[Entity, PosedEntity, np.ndarray,
                                                          np.ndarray]]:
    out = []
    for e in solid.positives:
        lo, hi = e.bounds(pose)
        out.append((e, PosedEntity(e, pose, solid.holes(e)), lo, hi))
    return out


def _material_point(solid: Solid, pose: Transform) -> np.ndarray:
    """A world point of the solid's skin (inside its material)."""
    for e in solid.positives:
        u0, u1, v0, v1 = e.rect
        g = np.linspace(0.1, 0.9, 9)
        uu, vv = np.meshgrid(u0 + g * (u1 - u0), v0 + g * (v1 - v0))
        uv = np.column_stack([uu.ravel(), vv.ravel()])
        ok = e.material(uv, solid.holes(e)).astype(bool)
        if ok.any():
            return e.points(uv[ok][0, 0], uv[ok][0, 1], pose)
    raise ValueError(f"solid {solid.name!r} has no material")


def point_in_solid(point, solid: Solid, ctx: Context, pose: Transform | None = None) -> bool:
    """Whether a world point lies inside a closed solid, by ray parity.

    Rays leave the point along fixed skew directions; each crossing of the
    solid's material is found exactly (:func:`detector.curves.ray_crossings`).
    The parity of the first ray whose crossings are all clean (not grazing an
    edge) decides; the majority of three rays otherwise.
    """
    from .curves import ray_crossings

    pose = solid.pose if pose is None else pose
    lo, hi = solid.bounds(pose)
    p = np.asarray(point, dtype=float)
    if np.any(p < lo - ctx.tol.geometric) or np.any(p > hi + ctx.tol.geometric):
        return False
    length = 2.0 * float(np.linalg.norm(hi - lo)) + float(np.linalg.norm(p - 0.5 * (lo + hi)))
    votes = []
    for d in _RAYS:
        taus = []
        for e in solid.positives:
            t, _ = ray_crossings(p, d, length, PosedEntity(e, pose, solid.holes(e)), ctx)
            taus.append(np.asarray(t) * length)
        t = np.sort(np.concatenate(taus)) if taus else np.zeros(0)
        # crossings closer than the tolerance are one crossing seen by two
        # entities (a ray through a shared edge)
        distinct = t[np.concatenate([[True], np.diff(t) > 10 * ctx.tol.geometric])] \
            if len(t) else t
        votes.append(len(distinct) % 2 == 1)
        if len(distinct) == len(t):
            return votes[-1]
    return sum(votes) >= 2


def check_solids(a: Solid, b: Solid, ctx: Context | None = None,
                 pose_a: Transform | None = None, pose_b: Transform | None = None,
                 first_only: bool = False) -> SolidPairResult:
    """Exact verdict for two posed solids (their own poses by default).

    Parameters
    ----------
    first_only : bool
        Stop at the first interfering entity pair (verdict only).
    """
    pose_a = a.pose if pose_a is None else pose_a
    pose_b = b.pose if pose_b is None else pose_b
    if ctx is None:
        ctx = context_for([a, b], [pose_a, pose_b])
    pad = ctx.tol.geometric
    la, ha = a.bounds(pose_a)
    lb, hb = b.bounds(pose_b)
    if np.any(ha < lb - pad) or np.any(hb < la - pad):
        return SolidPairResult(a.name, b.name, False, culled=True)
    if a.convex is not None and b.convex is not None:
        # Solid-level closed form: GJK on the exact convex solids.
        size = float(max(np.max(ha - la), np.max(hb - lb)))
        v = gjk_verdict(a, pose_a, b, pose_b, pad, size)
        if v is not None and not v[0]:
            return SolidPairResult(a.name, b.name, False)
        nested = (np.all(la >= lb - pad) and np.all(ha <= hb + pad)) or \
            (np.all(lb >= la - pad) and np.all(hb <= ha + pad))
        if v is not None and first_only and not nested:
            # they meet and neither box holds the other: the surfaces cross
            return SolidPairResult(a.name, b.name, True, "surface", v[1], points=v[2][None])
    res = SolidPairResult(a.name, b.name, False)
    ents_a, ents_b = _posed(a, pose_a), _posed(b, pose_b)
    touching = True
    for ea, pa, lo1, hi1 in ents_a:
        if np.any(hi1 < lb - pad) or np.any(hb < lo1 - pad):
            continue
        for eb, pb, lo2, hi2 in ents_b:
            if np.any(hi1 < lo2 - pad) or np.any(hi2 < lo1 - pad):
                continue
            r = entity_pair(pa, pb, ctx)
            if r.colliding:
                res.colliding, res.kind = True, "surface"
                touching &= r.touching
                res.entities.append((ea.name, eb.name))
                res.points = np.vstack([res.points, r.points])
                res.polylines.extend(r.polylines)
                if first_only:
                    res.touching = touching
                    return res
    if res.colliding:
        res.touching = touching
        return res
    if a.closed and b.closed:
        for inner, ip, outer, op, lo_i, hi_i, lo_o, hi_o in (
                (a, pose_a, b, pose_b, la, ha, lb, hb), (b, pose_b, a, pose_a, lb, hb, la, ha)):
            if np.all(lo_i >= lo_o - pad) and np.all(hi_i <= hi_o + pad):
                p = _material_point(inner, ip)
                if point_in_solid(p, outer, ctx, op):
                    res.colliding, res.kind, res.inside = True, "containment", inner.name
                    res.points = p[None]
                    return res
    return res


def check_scene(solids: Sequence[Solid], filtered: Iterable[tuple[str, str]] = (),
                ctx: Context | None = None, first_only: bool = False) -> list[SolidPairResult]:
    """Every unfiltered pair of solids at their poses: a sweep-and-prune broad
    phase on the world boxes, then :func:`check_solids` on the survivors.

    Pairs separated by boxes come back with ``culled = True``.
    """
    solids = list(solids)
    if ctx is None:
        ctx = context_for(solids)
    skip = {frozenset(p) for p in filtered}
    boxes = [s.bounds() for s in solids]
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    order = np.argsort(lo[:, 0])
    out = []
    pad = ctx.tol.geometric
    for k, i in enumerate(order):
        for j in order[k + 1:]:
            if lo[j, 0] > hi[i, 0] + pad:
                break
            a, b = solids[i], solids[j]
            if frozenset((a.name, b.name)) in skip:
                continue
            if np.any(hi[i] < lo[j] - pad) or np.any(hi[j] < lo[i] - pad):
                continue
            x, y = (a, b) if a.name < b.name else (b, a)
            out.append(check_solids(x, y, ctx, first_only=first_only))
    return sorted(out, key=lambda r: (r.a, r.b))


def check_poses(a: Solid, b: Solid, poses_a: Sequence[Transform],
                poses_b: Sequence[Transform], ctx: Context | None = None,
                first_only: bool = True) -> list[SolidPairResult]:
    """One verdict per pose pair of the same two solids (a trajectory).

    The solids' entities, regions and their cached edge data are shared by
    every pose; only the poses change.
    """
    if ctx is None:
        ctx = context_for([a, b])
    return [check_solids(a, b, ctx, pa, pb, first_only)
            for pa, pb in zip(poses_a, poses_b, strict=True)]
