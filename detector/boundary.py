"""Boundary crossings: where one entity's boundary meets the other's material.

An intersection curve of two trimmed surfaces can only enter or leave a
material where it crosses a boundary; those crossings are points of one
entity's boundary curves (its loops, its range sides, its holes' boundaries)
on the other surface. Finding them exactly (:mod:`detector.curves`) is what
makes the surface search complete.
"""

from __future__ import annotations

import numpy as np

from .core import Context, PosedEntity

__all__ = ["boundary_hits"]

#: sin of the angle between a boundary curve and a surface below which a
#: crossing is a tangency (a touching contact, not a penetration).
TANGENT_SIN = 1e-7


def boundary_hits(p: PosedEntity, q: PosedEntity, ctx: Context) -> tuple[np.ndarray, bool]:
    """World points where a boundary of ``p`` (or of its holes) lies on ``q``'s
    material while being ``p``'s material, and whether any crossing is
    transversal (a penetration rather than a touch)."""
    from .curves import EntityBoundary, boundary_curves, curve_surface_intersections

    hits, transversal = [], False
    qlo, qhi = q.entity.bounds(q.pose)
    pad = ctx.tol.geometric
    for ent in (p.entity, *p.holes):
        owner = PosedEntity(ent, p.pose)
        curves = boundary_curves(ent)
        if not curves:
            continue
        # One batch of exact boxes for every boundary piece: pieces whose box
        # misses the other entity's box cannot meet it.
        rects = np.vstack([c.param_box(np.zeros(1), np.ones(1)) for c in curves])
        lo, hi = ent.bounds(p.pose, rects)
        near = np.all((lo <= qhi + pad) & (qlo <= hi + pad), axis=1)
        for curve in (c for c, ok in zip(curves, near, strict=True) if ok):
            space = EntityBoundary(owner, curve)
            tau, st, pts = curve_surface_intersections(space, q, ctx)
            if not len(tau):
                continue
            mine = p.material(curve.uv(tau)).astype(bool)
            theirs = q.material(st).astype(bool)
            keep = mine & theirs
            if not keep.any():
                continue
            hits.append(pts[keep])
            t = space.tangents(tau[keep])
            n = q.world.apply_vector(q.entity.surface.normals(st[keep, 0], st[keep, 1]))
            sin = np.abs(np.einsum("ij,ij->i", t, n)) / (np.linalg.norm(t, axis=1) + 1e-300)
            transversal |= bool(np.any(np.nan_to_num(sin, nan=1.0) > TANGENT_SIN))
    return (np.vstack(hits) if hits else np.zeros((0, 3))), transversal
