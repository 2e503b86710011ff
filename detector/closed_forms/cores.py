"""Clearance from a core: a trimmed sphere or cylinder proven free of any entity.

Every point of a sphere (any trim) is at distance R from its centre, and
every point of a cylinder over its rect's v-range (any u-trim) is at
distance r from its axis segment ``p0 + v ax, v in [v0, v1]``: the surface
lies on the boundary of the *core*'s offset, the set of points at distance
ρ from a point or a segment. So when every point of the other entity's rect
is farther than ``ρ + tol`` from the core, no point of it is within ``tol``
of the trimmed entity (the other's material lies in its rect, the entity's
in its untrimmed surface), and the pair is free — whatever the trims, holes
and kinds. That is the common case of near-contact fillets and corners:
a filleted solid is a core swept by a ball, so its cores lie inside it, at
more than ρ from anything outside. Two entities that both have cores are
free, without any subdivision, when the cores (points, segments) are
farther apart than the two radii plus ``tol``: every point of one surface
is then farther than ``tol`` from every point of the other. A plane's rect
is a world rectangle, whose distance to a core is closed-form too.

The distance is bounded below, exactly, on a subdivision of the other's
rect (batched per level): with ``q`` the core point nearest to a
sub-rect's centre image and ``d`` the unit vector from ``q`` to it, ``d``
is normal to a plane through ``q`` that has the whole (convex) core behind
it, so every ``x`` is at least ``d . (x - q)`` from the core — bounded
below over the sub-rect by :meth:`entities.Surface.paired_extent`, and
tight to second order in the sub-rect's size.
Sub-rects proven clear drop out, the rest split in 4 x 4. The test declines
(None, the general algorithm decides) as soon as the image of a centre is
itself within ``ρ + tol`` of the core (the untrimmed surfaces really come
that close), or after a bounded number of levels or rects.
"""

from __future__ import annotations

import numpy as np

from ..core import Context, EntityPairResult, PosedEntity
from ..subdivision import paired_extent, split
from .common import free

__all__ = ["core_bound", "core_clearance", "core_distance", "core_gap", "cores_apart",
           "plane_rect_distance"]

#: Subdivision levels and live sub-rects before the test gives up.
_LEVELS = 5
_MAX_RECTS = 512


def _core(pe: PosedEntity):
    """``(origin, unit axis, s0, s1, rho)``: the world point (``s0 = s1 = 0``)
    or segment ``origin + s axis, s in [s0, s1]`` whose points are all at
    distance ``rho`` from the entity's surface; None for other kinds."""
    kind = pe.entity.surface.kind
    w = pe.world
    if kind == "sphere":
        return np.array(w.translation), None, 0.0, 0.0, float(pe.entity.surface.radius)
    if kind == "cylinder":
        _, _, v0, v1 = (float(x) for x in pe.entity.rect)
        if not (np.isfinite(v0) and np.isfinite(v1)):
            return None
        return (np.array(w.translation), np.array(w.matrix3[:, 2]), v0, v1,
                float(pe.entity.surface.radius))
    return None


def _clear(core, other: PosedEntity, tol: float) -> bool:
    """Whether every point of ``other``'s rect is farther than ``rho + tol``
    from the core (proven by the exact bounds above)."""
    o, ax, s0, s1, rho = core
    limit = rho + tol
    surf, w = other.entity.surface, other.world
    M, t = w.matrix3, w.translation
    rects = np.asarray(other.entity.rect, float)[None]
    if not np.all(np.isfinite(rects)):
        return False
    for _ in range(_LEVELS):
        cu = 0.5 * (rects[:, 0] + rects[:, 1])
        cv = 0.5 * (rects[:, 2] + rects[:, 3])
        x = surf.points(cu, cv) @ M.T + t                        # centre images (world)
        q = np.broadcast_to(o, x.shape) if ax is None else \
            o + np.clip((x - o) @ ax, s0, s1)[:, None] * ax      # their nearest core points
        d = x - q
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        if np.any(dist <= limit) or not np.all(np.isfinite(dist)):
            return False                                         # the surfaces come close
        d = d / dist[:, None]
        lo, _ = paired_extent(surf, d @ M, rects)                # d . (M x + t) = (M^T d) . x
        bound = lo + np.einsum("ij,j->i", d, t) - np.einsum("ij,ij->i", d, q)
        rects = rects[~(bound > limit)]
        if not len(rects):
            return True
        if 16 * len(rects) > _MAX_RECTS:
            return False
        rects = split(rects, 4)
    return False


def _segment(core) -> tuple[np.ndarray, np.ndarray]:
    """The core as ``(start, end - start)`` (a point: a zero vector)."""
    o, ax, s0, s1, _ = core
    if ax is None:
        return o, np.zeros(3)
    return o + s0 * ax, (s1 - s0) * ax


def _clamp(x: float) -> float:
    return min(max(x, 0.0), 1.0)


def core_distance(ca, cb) -> float:
    """The distance between two cores (points or segments), by the clamped
    closest-point parameters of two segments (Ericson, Real-Time Collision
    Detection, 5.1.9)."""
    (p1, d1), (p2, d2) = _segment(ca), _segment(cb)
    r = p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a == 0.0 and e == 0.0:
        s = t = 0.0
    elif a == 0.0:
        s, t = 0.0, _clamp(f / e)
    else:
        c = float(d1 @ r)
        if e == 0.0:
            s, t = _clamp(-c / a), 0.0
        else:
            b = float(d1 @ d2)
            den = a * e - b * b
            s = _clamp((b * f - c * e) / den) if den > 0.0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = _clamp(-c / a), 0.0
            elif t > 1.0:
                s, t = _clamp((b - c) / a), 1.0
    return float(np.linalg.norm(p1 + s * d1 - p2 - t * d2))


def plane_rect_distance(core, plane: PosedEntity) -> float:
    """The distance between a core and the plane entity's rect (a world
    rectangle): zero where the segment passes through it, else the least of
    its end points' distances to the rectangle and its distances to the
    rectangle's four sides (an interior closest pair of a segment parallel
    to the plane is matched at a side or an end)."""
    w = plane.world
    start, step = _segment(core)
    p0 = (start - w.translation) @ w.matrix3
    p1 = p0 + step @ w.matrix3
    u0, u1, v0, v1 = (float(x) for x in plane.entity.rect)

    def to_rect(p):
        return float(np.linalg.norm([max(u0 - p[0], 0.0, p[0] - u1),
                                     max(v0 - p[1], 0.0, p[1] - v1), p[2]]))

    if p0[2] * p1[2] <= 0.0 and p0[2] != p1[2]:
        x = p0 + (p0[2] / (p0[2] - p1[2])) * (p1 - p0)
        if u0 <= x[0] <= u1 and v0 <= x[1] <= v1:
            return 0.0
    seg = (p0, None, 0.0, 0.0, 0.0) if not step.any() else \
        (p0, (p1 - p0) / np.linalg.norm(p1 - p0), 0.0, float(np.linalg.norm(p1 - p0)), 0.0)
    corners = [np.array(c) for c in ((u0, v0, 0.0), (u1, v0, 0.0), (u1, v1, 0.0), (u0, v1, 0.0))]
    sides = []
    for c, d in zip(corners, corners[1:] + corners[:1], strict=True):
        length = float(np.linalg.norm(d - c))
        sides.append(core_distance(seg, (c, (d - c) / length, 0.0, length, 0.0)) if length > 0
                     else core_distance(seg, (c, None, 0.0, 0.0, 0.0)))
    return min(to_rect(p0), to_rect(p1), *sides)


def core_gap(a: PosedEntity, b: PosedEntity) -> tuple[float, float] | None:
    """A lower bound on the distance of two entities from their cores, with
    the coordinates' scale (for rounding): both spheres or v-ranged
    cylinders (any trim), the cores' distance less the two radii; one of
    them and a plane, the distance of its core to the plane's rect less the
    radius; None otherwise."""
    ca, cb = _core(a), _core(b)
    if ca is None and cb is None:
        return None
    if ca is None or cb is None:
        core, pl = (ca, b) if cb is None else (cb, a)
        if pl.entity.surface.kind != "plane" or not np.all(np.isfinite(pl.entity.rect)):
            return None
        scale = max(float(np.abs(core[0]).max()), abs(core[2]), abs(core[3]),
                    float(np.abs(pl.world.translation).max()),
                    float(np.abs(pl.entity.rect).max()), 1.0)
        return plane_rect_distance(core, pl) - core[4], scale
    scale = max(float(np.abs(np.concatenate([ca[0], cb[0]])).max()), abs(ca[2]),
                abs(ca[3]), abs(cb[2]), abs(cb[3]), 1.0)
    return core_distance(ca, cb) - ca[4] - cb[4], scale


def core_bound(a: PosedEntity, b: PosedEntity) -> float | None:
    """:func:`core_gap` less its rounding: a certified lower bound on the
    entities' distance, or None."""
    g = core_gap(a, b)
    return None if g is None else g[0] - 1e-12 * g[1]


def cores_apart(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Free when both entities are spheres or v-ranged cylinders (any trim)
    whose cores are farther apart than the two radii plus ``tol``, or one is
    and the other a plane whose rect is farther than its radius plus ``tol``
    from its core; None otherwise (the closed-form half of
    :func:`core_clearance`)."""
    g = core_gap(a, b)
    if g is not None and g[0] > ctx.tol.geometric + 1e-12 * g[1]:
        return free("core_clearance")
    return None


def core_clearance(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Free when one entity is a sphere or v-ranged cylinder (any trim) and
    the other's whole rect is farther than ``radius + tol`` from its core,
    or both are and their cores are farther apart than the two radii plus
    ``tol`` (see the module docs); None otherwise (never a colliding
    verdict)."""
    tol = ctx.tol.geometric
    res = cores_apart(a, b, ctx)
    if res is not None:
        return res
    for pe, other in ((a, b), (b, a)):
        core = _core(pe)
        if core is not None and _clear(core, other, tol):
            return free("core_clearance")
    return None
