"""The detector's public queries, and the pair pipeline they share.

Collision and distance queries take a request and answer with a result
(:mod:`detector.core`), for one pose or batched over arrays of poses:

- :func:`check_solids` / :func:`check_poses`: two solids, one pose pair or
  many (a trajectory, a sampling planner's batch);
- :func:`check_scene`: every unfiltered pair of many solids;
- :func:`distance` / :func:`distances`: the certified distance interval of
  two solids, exact or deciding a threshold.

Every multi-pair query runs the same pipeline, written once here
(:func:`decide_pairs`): the unfiltered pairs (:func:`unfiltered_pairs`), a
broad phase on world boxes holding the solids' hulls (sweep and prune over
all pairs, or a box test over a given pair list; vectorized over the
solids, :func:`entities.hull.world_boxes`), then per surviving pair the
hull culling and exact verdict of :func:`detector.solids.decide`
(annotated with its distance query when the request has a margin), sorted
by ``(a, b)`` with ``a < b``. ``cadlink check``, the planning loop
(:mod:`detector.trajectories`) and the continuous check all call it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from cadlink.entities import GeometryError, Solid, Transform
from cadlink.entities.hull import world_boxes

from .core import CollisionRequest, CollisionResult, Context, DistanceRequest, DistanceResult
from .distance import BoundWork, batch_distances, free_distance
from .solids import containment, context_for, decide

__all__ = ["broad_phase", "check_poses", "check_scene", "check_solids", "decide_pairs",
           "distance", "distances", "pair_distance", "unfiltered_pairs"]


def _posed(s: Solid, pose: Transform | None) -> Solid:
    return s if pose is None or pose is s.pose else s.posed(pose)


def check_solids(a: Solid, b: Solid, request: CollisionRequest | None = None,
                 pose_a: Transform | None = None,
                 pose_b: Transform | None = None) -> CollisionResult:
    """Exact verdict for two solids, at their own poses or the given ones."""
    a, b = _posed(a, pose_a), _posed(b, pose_b)
    request = request or CollisionRequest()
    return decide(a, b, context_for([a, b], request), request.first_only, request.margin)


def check_poses(a: Solid, b: Solid, poses_a: Sequence[Transform],
                poses_b: Sequence[Transform],
                request: CollisionRequest | None = None) -> list[CollisionResult]:
    """One verdict per pose pair of the same two solids (entities, regions,
    hulls and cached edge data are shared by every pose)."""
    request = request or CollisionRequest(first_only=True)
    ctx = context_for([a, b], request)
    return [decide(a.posed(pa), b.posed(pb), ctx, request.first_only, request.margin)
            for pa, pb in zip(poses_a, poses_b, strict=True)]


def pair_distance(a: Solid, b: Solid, ctx: Context, request: DistanceRequest) -> DistanceResult:
    """The distance query of two posed solids under a resolved context: 0
    when they collide, else :func:`detector.distance.free_distance`. Two
    convex primitives are answered by closed forms or GJK
    (:func:`detector.distance.convex_distances`) unless they come within
    the tolerance. A lower bound only (``witness=False``) that the hulls
    already prove costs one hull test."""
    fast = batch_distances(a, b, a.pose.matrix3[None], a.pose.translation[None],
                           b.pose.matrix3[None], b.pose.translation[None], ctx, request)
    if fast is not None and fast[0] is not None:
        return fast[0]
    return _general_distance(a, b, ctx, request)


def _general_distance(a: Solid, b: Solid, ctx: Context,
                      request: DistanceRequest) -> DistanceResult:
    tol = ctx.pair(a, b).tol.geometric
    gap = a.world_hull().gap(b.world_hull())
    if not request.witness and gap >= request.threshold and gap > tol:
        # the hulls apart beyond the tolerance: free, their gap a bound
        return free_distance(a, b, ctx, request)
    work = BoundWork()
    if not request.witness and not any(m is not None for m in (*a.meshes, *b.meshes)):
        # the cheap bounds first (they hold whether or not the solids
        # collide): surfaces proven farther apart than twice the tolerance
        # leave only containment to decide, not the exact verdict
        res = free_distance(a, b, ctx, request, subdivide=False, work=work)
        if res.lower > 2.0 * tol:
            hit = containment(a, b, ctx)
            if hit.colliding:
                return DistanceResult.contact(hit, request.threshold)
            return res if res.lower >= request.threshold else \
                free_distance(a, b, ctx, request, work=work)
    hit = decide(a, b, ctx, first_only=True)
    if hit.colliding:
        return DistanceResult.contact(hit, request.threshold)
    return free_distance(a, b, ctx, request, work=work)


def _pose_arrays(poses) -> tuple[np.ndarray, np.ndarray]:
    """Rotations ``(n, 3, 3)`` and translations ``(n, 3)`` of a sequence of
    transforms or of an array of 4 x 4 matrices."""
    if isinstance(poses, np.ndarray):
        M = np.asarray(poses, float).reshape(-1, 4, 4)
        return M[:, :3, :3], M[:, :3, 3]
    poses = list(poses)
    if not poses:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    return (np.stack([p.matrix3 for p in poses]), np.stack([p.translation for p in poses]))


def _distance_context(a: Solid, b: Solid, request: DistanceRequest) -> Context:
    return context_for([a, b], CollisionRequest(tolerance=request.tolerance,
                                                tolerance_abs=request.tolerance_abs,
                                                curves=False))


def distance(a: Solid, b: Solid, request: DistanceRequest | None = None,
             pose_a: Transform | None = None, pose_b: Transform | None = None) -> DistanceResult:
    """The distance of two solids' materials as a certified interval
    ``[lower, upper]`` with witness points (see :mod:`detector.distance`),
    exact (``request.threshold`` None) or deciding a threshold."""
    a, b = _posed(a, pose_a), _posed(b, pose_b)
    request = request or DistanceRequest()
    return pair_distance(a, b, _distance_context(a, b, request), request)


def distances(a: Solid, b: Solid, poses_a: Sequence[Transform] | np.ndarray,
              poses_b: Sequence[Transform] | np.ndarray,
              request: DistanceRequest | None = None) -> list[DistanceResult]:
    """:func:`distance` for many pose pairs of the same two solids (poses as
    transforms, or arrays of 4 x 4 matrices); ``[r.distance for r in ...]``
    is the array of distances. Two convex primitives are answered for all
    poses at once (closed forms, batched GJK: microseconds a pose); the
    poses where they come within the tolerance, and other solids, pose by
    pose."""
    request = request or DistanceRequest()
    ctx = _distance_context(a, b, request)
    Ra, ta = _pose_arrays(poses_a)
    Rb, tb = _pose_arrays(poses_b)
    if len(Ra) != len(Rb):
        raise GeometryError("poses_a and poses_b differ in length", "poses")
    fast = batch_distances(a, b, Ra, ta, Rb, tb, ctx, request)
    if fast is not None and all(r is not None for r in fast):
        return fast
    fast = fast or [None] * len(Ra)
    return [r if r is not None else
            _general_distance(a.posed(Transform(Ra[k], ta[k])), b.posed(Transform(Rb[k], tb[k])),
                              ctx, request)
            for k, r in enumerate(fast)]


def unfiltered_pairs(names: Sequence[str], filtered: Iterable[Iterable[str]] = (),
                     among: set[str] | None = None) -> np.ndarray:
    """Index pairs ``(m, 2)`` into ``names`` of every pair not filtered,
    each ordered so that ``names[i] < names[j]``; with ``among``, only the
    pairs with at least one solid in it (the moving links)."""
    skip = {frozenset(p) for p in filtered}
    order = sorted(range(len(names)), key=lambda k: names[k])
    out = [(i, j) for k, i in enumerate(order) for j in order[k + 1:]
           if frozenset((names[i], names[j])) not in skip
           and (among is None or names[i] in among or names[j] in among)]
    return np.array(out, dtype=int).reshape(-1, 2)


def broad_phase(lo: np.ndarray, hi: np.ndarray, pad: float,
                pairs: np.ndarray | None = None, block: int = 1 << 20) -> np.ndarray:
    """Index pairs ``(m, 2)`` of boxes ``lo, hi (n, 3)`` that overlap within
    ``pad``: among ``pairs`` when given (one vectorized box test), else over
    all pairs by sweep and prune along x (the pairs overlapping along x
    made and tested about ``block`` at a time, which bounds the memory)."""
    if pairs is not None:
        return _overlapping(lo, hi, pad, np.asarray(pairs, dtype=int).reshape(-1, 2))
    order = np.argsort(lo[:, 0], kind="stable")
    start = lo[order, 0]
    end = np.searchsorted(start, hi[order, 0] + pad, side="right")
    count = np.maximum(end - np.arange(len(order)) - 1, 0)
    total = np.cumsum(count)
    cuts = np.unique(np.searchsorted(total, np.arange(block, int(total[-1:].sum()), block)))
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(order)], strict=True):
        n = count[a:b]
        first = np.repeat(np.arange(a, b), n)
        offset = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        out.append(_overlapping(lo, hi, pad,
                                np.column_stack([order[first], order[first + 1 + offset]])))
    return np.vstack(out)


def _overlapping(lo: np.ndarray, hi: np.ndarray, pad: float, pairs: np.ndarray) -> np.ndarray:
    i, j = pairs[:, 0], pairs[:, 1]
    near = np.all((lo[i] <= hi[j] + pad) & (lo[j] <= hi[i] + pad), axis=1)
    return pairs[near]


def decide_pairs(solids: Sequence[Solid], ctx: Context, request: CollisionRequest,
                 pairs: np.ndarray | None = None,
                 filtered: Iterable[Iterable[str]] = ()) -> list[CollisionResult]:
    """The pair pipeline (see the module docs) on posed solids: the pairs
    ``pairs`` (index pairs, e.g. from :func:`unfiltered_pairs`) or every
    pair not in ``filtered``; returns the pairs the bounds could not
    separate, colliding or not, ``a < b``, sorted by ``(a, b)``."""
    solids = list(solids)
    if not solids:
        return []
    lo, hi = world_boxes([s.hull for s in solids], [s.pose for s in solids])
    pad = ctx.tol.geometric + (request.margin or 0.0)
    near = broad_phase(lo, hi, pad, pairs)
    if pairs is None:
        skip = {frozenset(p) for p in filtered}
        near = [(i, j) for i, j in near
                if frozenset((solids[i].name, solids[j].name)) not in skip]
    out = []
    for i, j in near:
        a, b = (solids[i], solids[j]) if solids[i].name < solids[j].name else \
            (solids[j], solids[i])
        r = decide(a, b, ctx, request.first_only, request.margin)
        if not r.culled:
            out.append(r)
    return sorted(out, key=lambda r: (r.a, r.b))


def check_scene(solids: Sequence[Solid], filtered: Iterable[Iterable[str]] = (),
                request: CollisionRequest | None = None,
                ctx: Context | None = None) -> list[CollisionResult]:
    """Every unfiltered pair of solids at their poses, through the pipeline:
    the pairs the bounds could not separate, colliding or not, sorted. The
    context defaults to the request resolved for these solids."""
    request = request or CollisionRequest()
    solids = list(solids)
    return decide_pairs(solids, ctx or context_for(solids, request), request,
                        filtered=filtered)
