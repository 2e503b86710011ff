"""Type I vs Type II: a planar entity against any surface (paper Sec. 3.3).

The plane ``(x - o) . n = 0`` (Eq. 22) turns the intersection into the zero
set of the scalar ``f(u, v) = n . (x(u, v) - o)`` on the other entity's
parameter rectangle — a problem in two unknowns instead of four:

1. *Subdivision* of the surface's rectangle alone: a sub-patch is dropped
   when the exact extent of ``n . x`` over it excludes the plane, or its box
   misses the planar entity's box.
2. *Hunting phase* (Eq. 23–25): in each surviving sub-patch, along its
   parameter line ``v = v_j``, the roots of ``f(·, v_j)``: exactly, as the
   roots of a cubic, for bicubic patches (Eq. 24–25, ``U M (a Bx + b By +
   c Bz) Mᵀ Vᵀ + d = 0``); by the Newton iteration of Eq. 26–29 otherwise
   (for a plane, Cramer's rule reduces to ``u <- u - f / f_u``).
3. *Boundary test* (Eq. 30–31): each root is mapped into the plane's (u, v)
   and tested with the combined indicator of both entities; boundary
   crossings (:mod:`detector.boundary`) catch curves entering a region.
"""

from __future__ import annotations

import numpy as np

from entities import Bicubic

from .boundary import TANGENT_SIN, boundary_hits
from .core import Context, EntityPairResult, PosedEntity
from .subdivision import split

__all__ = ["plane_patch"]

_START = 8
_RESOLVE_LEVEL = 2


def _plane(p: PosedEntity) -> tuple[np.ndarray, np.ndarray]:
    w = p.world
    return w.translation, w.matrix3[:, 2]


def _hunt_cubic(s: Bicubic, lin: np.ndarray, d: float, rects: np.ndarray) -> np.ndarray:
    """Roots of Eq. 25 along each rect's middle parameter line: (u, v) pairs."""
    K = s.coefficients @ lin                        # (4, 4): sum_ij u^i v^j K_ij
    vj = 0.5 * (rects[:, 2] + rects[:, 3])
    V = np.stack([np.ones_like(vj), vj, vj**2, vj**3], axis=1)
    c = V @ K.T                                     # (n, 4) cubic coefficients in u
    c[:, 0] += d
    out = []
    for k in range(len(rects)):
        roots = np.roots(c[k, ::-1]) if np.any(c[k, 1:]) else np.array([])
        roots = roots[np.abs(roots.imag) < 1e-9].real
        roots = roots[(roots >= rects[k, 0]) & (roots <= rects[k, 1])]
        out.extend((r, vj[k]) for r in roots)
    return np.array(out, dtype=float).reshape(-1, 2)


def _hunt_newton(q: PosedEntity, o, n, rects, tol) -> np.ndarray:
    """Newton (Eq. 29 for a plane: u <- u - f/f_u) along each rect's middle
    v-line, from its centre; converged roots inside the rect."""
    s, w = q.entity.surface, q.world
    u = 0.5 * (rects[:, 0] + rects[:, 1])
    v = 0.5 * (rects[:, 2] + rects[:, 3])
    ok = np.zeros(len(u), dtype=bool)
    for _ in range(30):
        ev = s.evaluate(u, v, 1)
        f = (w.apply(ev.p) - o) @ n
        fu = w.apply_vector(ev.du) @ n
        ok = np.abs(f) < tol
        if ok.all():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(ok, u, u - f / fu)
        u = np.where(np.isfinite(u), u, rects[:, 0])
    ok &= (u >= rects[:, 0] - 1e-12) & (u <= rects[:, 1] + 1e-12)
    return np.column_stack([u[ok], v[ok]])


def plane_patch(p: PosedEntity, q: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Interference of a planar entity ``p`` with an entity ``q`` of any kind."""
    if p.entity.surface.kind != "plane":
        return None
    tol = ctx.tol.geometric
    o, n = _plane(p)
    pts, penetrating = [], False
    for x, y in ((p, q), (q, p)):
        hits, transversal = boundary_hits(x, y, ctx)
        if len(hits):
            pts.append(hits)
            penetrating |= transversal
            if not ctx.curves:
                return EntityPairResult(True, not penetrating, hits, method="plane-patch")
    s, w = q.entity.surface, q.world
    dirn = (n @ w.matrix3)[None]                    # n . (R x + t) = (R^T n) . x + n . t
    off = n @ w.translation - n @ o
    plo, phi = p.entity.bounds(p.pose)
    rect = q.entity.rect
    rects = split(rect[None], _START)
    cubic = isinstance(s, Bicubic)
    lin = w.matrix3.T @ n if cubic else None
    roots, level = [], 0
    while len(rects):
        lo, hi = s.extent(dirn, rects)
        keep = (lo[:, 0] + off <= tol) & (hi[:, 0] + off >= -tol)
        blo, bhi = s.box(rects, w)
        keep &= np.all((blo <= phi + tol) & (plo <= bhi + tol), axis=1)
        rects = rects[keep]
        if not len(rects):
            break
        found = (_hunt_cubic(s, lin, off, rects) if cubic
                 else _hunt_newton(q, o, n, rects, tol))
        if len(found):
            roots.append(found)
        width = (rects[0, 1] - rects[0, 0]) / (rect[1] - rect[0])
        if width <= ctx.resolution:
            # below the resolution: a near-tangency, decided by the residual
            c = np.column_stack([0.5 * (rects[:, 0] + rects[:, 1]),
                                 0.5 * (rects[:, 2] + rects[:, 3])])
            f = (w.apply(s.points(c[:, 0], c[:, 1])) - o) @ n
            roots.append(c[np.abs(f) <= tol])
            break
        if level >= _RESOLVE_LEVEL and len(found):
            # a sub-patch holding a root is resolved (no boundary crossing:
            # one root decides its curve piece)
            inside = np.zeros(len(rects), dtype=bool)
            for r in found:
                inside |= ((r[0] >= rects[:, 0]) & (r[0] <= rects[:, 1])
                           & (r[1] >= rects[:, 2]) & (r[1] <= rects[:, 3]))
            rects = rects[~inside]
        rects = split(rects)
        level += 1
    polylines = []
    if roots:
        uv = np.vstack(roots)
        if len(uv):
            xyz = w.apply(s.points(uv[:, 0], uv[:, 1]))
            puv = p.world.inverse().apply(xyz)[:, :2]
            mat = (q.material(uv) * p.material(puv)).astype(bool)
            if mat.any():
                good = uv[mat]
                pts.append(xyz[mat])
                nq = w.apply_vector(s.normals(good[:, 0], good[:, 1]))
                sin = np.linalg.norm(np.cross(nq, n), axis=1)
                penetrating |= bool(np.any(np.nan_to_num(sin, nan=1.0) > TANGENT_SIN))
                if ctx.curves:
                    from .trace import trace_curves

                    y = np.column_stack([puv[mat], good])
                    polylines = trace_curves(p, q, y, ctx)
    if not pts:
        return EntityPairResult.free("plane-patch")
    return EntityPairResult(True, not penetrating, np.vstack(pts), polylines, "plane-patch")
