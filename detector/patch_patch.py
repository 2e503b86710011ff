"""Type I vs Type I: the general surface–surface algorithm (paper Sec. 3.2).

The paper seeds the Moore–Penrose Newton iteration of Eq. 21 and can miss an
interference its seeds do not reach (its Table 3). Here the seeds come from
an exhaustive search that proves the rest of the domain free:

1. *Boundary crossings*: every boundary piece of each entity (and of its
   holes) is intersected with the other surface exactly
   (:mod:`detector.curve_surface`); a crossing inside both materials is an
   interference where the intersection curve enters a region.
2. *Subdivision*: both parameter rectangles are subdivided together; a pair
   of sub-patches is discarded when its exact images are separated (by
   boxes, or along either centre normal). Survivors seed Newton (Eq. 21);
   a converged root resolves its pair. Pairs that reach the resolution
   without a root get a closest-point iteration: within the geometric
   tolerance they are a touching contact.
3. With no boundary crossing, an intersection curve cannot leave or enter a
   material, so one root per component decides it: interference iff some
   root lies in both materials (Π_a Π_b = 1, Eq. 11–14).
4. Optionally, each interfering component is traced (march along
   n_a x n_b with Newton correction) into polylines.

Guarantee: every intersection-curve component that crosses a boundary is
found; every closed component whose parameter extent exceeds
``ctx.resolution`` times the entity's rect is found; closer approaches
than ``ctx.tol.geometric`` below the resolution are reported as touching.
"""

from __future__ import annotations

import numpy as np

from .core import Context, EntityPairResult, PosedEntity
from .curve_surface import TANGENT_SIN, boundary_hits
from .newton import closest_points, intersect
from .subdivision import normal_separated, overlapping_pairs, split
from .trace import trace_curves

__all__ = ["patch_patch", "surface_roots"]

_START = 4          # initial grid per direction
_NEWTON_LEVEL = 0   # first level at which pairs seed Newton
_RESOLVE_LEVEL = 3  # from this level a converged root inside a pair resolves it
_MAX_PAIRS = 40_000


def _inside(y, ra, rb, slack):
    return (np.all(y[:, 0:2] >= ra[:, 0::2] - slack[0:2], axis=1)
            & np.all(y[:, 0:2] <= ra[:, 1::2] + slack[0:2], axis=1)
            & np.all(y[:, 2:4] >= rb[:, 0::2] - slack[2:4], axis=1)
            & np.all(y[:, 2:4] <= rb[:, 1::2] + slack[2:4], axis=1))


def _holds_root(roots: np.ndarray, ra: np.ndarray, rb: np.ndarray,
                slack: np.ndarray) -> np.ndarray:
    """Whether each pair of rects ``ra, rb (n, 4)`` holds one of ``roots (k, 4)``."""
    lo = np.hstack([ra[:, 0::2], rb[:, 0::2]]) - slack              # (n, 4)
    hi = np.hstack([ra[:, 1::2], rb[:, 1::2]]) + slack
    held = np.zeros(len(ra), dtype=bool)
    for c in range(0, len(roots), 256):                            # (n, 256, 4) at most
        r = roots[None, c:c + 256]
        held |= np.any(np.all((r >= lo[:, None]) & (r <= hi[:, None]), axis=2), axis=1)
    return held


def surface_roots(a: PosedEntity, b: PosedEntity, ctx: Context, stop_early: bool = False):
    """Points where the untrimmed patches meet, found by exhaustive subdivision.

    Returns
    -------
    roots : (k, 4) ndarray
        (u, v, s, t) of converged intersection points (at least one per
        component larger than the resolution).
    contacts : (m, 4) ndarray
        Closest-point pairs within tolerance where no root was found
        (tangential touching below the resolution).
    """
    sa, sb = a.entity.surface, b.entity.surface
    wa, wb = a.world, b.world
    rect_a, rect_b = a.entity.rect, b.entity.rect
    size = np.concatenate([rect_a[1::2] - rect_a[0::2], rect_b[1::2] - rect_b[0::2]])
    tol = ctx.tol.geometric
    ra = split(rect_a[None], _START)
    rb = split(rect_b[None], _START)
    la, ha = sa.box(ra, wa)
    lb, hb = sb.box(rb, wb)
    PI, PJ = overlapping_pairs(la, ha, lb, hb, tol)
    roots, contacts = [], []
    level = 0
    while len(PI):
        keep = ~normal_separated(sa, wa, ra[PI], sb, wb, rb[PJ], tol)
        PI, PJ = PI[keep], PJ[keep]
        if not len(PI):
            break
        pra, prb = ra[PI], rb[PJ]
        width = (pra[0, 1] - pra[0, 0]) / size[0]
        leaf = width <= ctx.resolution or len(PI) > _MAX_PAIRS
        if level >= _NEWTON_LEVEL or leaf:
            seeds = np.column_stack([0.5 * (pra[:, 0] + pra[:, 1]), 0.5 * (pra[:, 2] + pra[:, 3]),
                                     0.5 * (prb[:, 0] + prb[:, 1]), 0.5 * (prb[:, 2] + prb[:, 3])])
            y, ok = intersect(sa, wa, rect_a, sb, wb, rect_b, seeds, tol)
            if ok.any():
                roots.append(y[ok])
                if stop_early and _any_material(a, b, y[ok]):
                    break
            if level >= _RESOLVE_LEVEL:
                slack = 1e-9 * size
                resolved = ok & _inside(y, pra, prb, slack)
                if roots:
                    # a root found from another pair's seed resolves this one too
                    resolved |= _holds_root(np.vstack(roots), pra, prb, slack)
                PI, PJ = PI[~resolved], PJ[~resolved]
                if not len(PI):
                    break
                pra, prb = ra[PI], rb[PJ]
        if leaf:
            seeds = np.column_stack([0.5 * (pra[:, 0] + pra[:, 1]), 0.5 * (pra[:, 2] + pra[:, 3]),
                                     0.5 * (prb[:, 0] + prb[:, 1]), 0.5 * (prb[:, 2] + prb[:, 3])])
            y, dist = closest_points(sa, wa, rect_a, sb, wb, rect_b, seeds)
            if (dist <= tol).any():
                contacts.append(y[dist <= tol])
            break
        # children: each surviving pair becomes 4 x 4 pairs of its halves
        ua, ia = np.unique(PI, return_inverse=True)
        ub, ib = np.unique(PJ, return_inverse=True)
        ra, rb = split(ra[ua]), split(rb[ub])
        ci = (ia.ravel()[:, None] * 4 + np.arange(4)).repeat(4, axis=1).ravel()
        cj = np.tile(ib.ravel()[:, None] * 4 + np.arange(4), (1, 4)).ravel()
        la, ha = sa.box(ra, wa)
        lb, hb = sb.box(rb, wb)
        ok = np.all((la[ci] <= hb[cj] + tol) & (lb[cj] <= ha[ci] + tol), axis=1)
        PI, PJ = ci[ok], cj[ok]
        level += 1
    def cat(xs):
        return np.vstack(xs) if xs else np.zeros((0, 4))

    return cat(roots), cat(contacts)


def _any_material(a: PosedEntity, b: PosedEntity, y: np.ndarray) -> bool:
    return bool(np.any(a.material(y[:, :2]) * b.material(y[:, 2:])))


def _dedupe(y: np.ndarray, size: np.ndarray) -> np.ndarray:
    if len(y) < 2:
        return y
    key = np.round(y / (1e-7 * size), 0)
    _, first = np.unique(key, axis=0, return_index=True)
    return y[np.sort(first)]


def _normals_sin(a: PosedEntity, b: PosedEntity, y: np.ndarray) -> np.ndarray:
    na = a.world.apply_vector(a.entity.surface.normals(y[:, 0], y[:, 1]))
    nb = b.world.apply_vector(b.entity.surface.normals(y[:, 2], y[:, 3]))
    s = np.linalg.norm(np.cross(na, nb), axis=1)
    return np.where(np.isfinite(s), s, 1.0)


def patch_patch(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult:
    """Interference of two posed entities of any surface kinds (Type I or II)."""
    pts, penetrating = [], False
    verdict_only = not ctx.curves
    if verdict_only:
        # One search that stops at the first root in both materials (and is
        # exhaustive when there is none), then the boundaries if needed.
        roots, contacts = surface_roots(a, b, ctx, stop_early=True)
        good = roots[(a.material(roots[:, :2]) * b.material(roots[:, 2:])).astype(bool)]
        if len(good):
            xyz = a.world.apply(a.entity.surface.points(good[:, 0], good[:, 1]))
            touching = not np.any(_normals_sin(a, b, good) > TANGENT_SIN)
            return EntityPairResult(True, touching, xyz, method="patch-patch")
    for p, q in ((a, b), (b, a)):
        hits, transversal = boundary_hits(p, q, ctx)
        if len(hits):
            pts.append(hits)
            penetrating |= transversal
            if verdict_only:
                return EntityPairResult(True, not penetrating, hits, method="patch-patch")
    if not verdict_only:
        roots, contacts = surface_roots(a, b, ctx)
    size = np.concatenate([a.entity.rect[1::2] - a.entity.rect[0::2],
                           b.entity.rect[1::2] - b.entity.rect[0::2]])
    roots = _dedupe(roots, size)
    polylines = []
    if len(roots):
        mat = (a.material(roots[:, :2]) * b.material(roots[:, 2:])).astype(bool)
        good = roots[mat]
        if len(good):
            penetrating |= bool(np.any(_normals_sin(a, b, good) > TANGENT_SIN))
            pts.append(a.world.apply(a.entity.surface.points(good[:, 0], good[:, 1])))
            if ctx.curves:
                polylines = trace_curves(a, b, good, ctx)
    if len(contacts):
        mat = (a.material(contacts[:, :2]) * b.material(contacts[:, 2:])).astype(bool)
        if mat.any():
            c = contacts[mat]
            pts.append(a.world.apply(a.entity.surface.points(c[:, 0], c[:, 1])))
    if not pts:
        return EntityPairResult.free("patch-patch")
    points = np.vstack(pts)
    return EntityPairResult(True, not penetrating, points, polylines, "patch-patch")
