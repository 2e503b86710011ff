"""Type I vs Type II: a planar entity against any surface (paper Sec. 3.3).

The plane ``(x - o) . n = 0`` (Eq. 22) turns the intersection into the zero
set of the scalar ``f(u, v) = n . (x(u, v) - o)`` on the other entity's
parameter rectangle — a problem in two unknowns instead of four:

1. *Subdivision* of the surface's rectangle alone: a sub-patch is dropped
   when the exact extent of ``n . x`` over it excludes the plane, or its box
   misses the planar entity's box.
2. *Hunting phase* (Eq. 23–25): in each surviving sub-patch, along its
   middle parameter lines ``v = v_j`` and ``u = u_i``, the roots of ``f``:
   exactly, as the roots of a cubic, for bicubic patches (Eq. 24–25,
   ``U M (a Bx + b By + c Bz) Mᵀ Vᵀ + d = 0``), and by the Newton iteration
   of Eq. 26–29 (for a plane, Cramer's rule reduces to ``u <- u - f / f_u``)
   plus the minimum-norm step ``-f ∇f / |∇f|²`` from the centre, which
   reaches a curve parallel to both lines.
3. *Boundary test* (Eq. 30–31): each root is mapped into the plane's (u, v)
   and tested with the combined indicator of both entities; boundary
   crossings (:func:`detector.curve_surface.boundary_hits`) catch curves entering a region.
"""

from __future__ import annotations

import numpy as np

from cadlink.entities import Bicubic

from .core import Context, EntityPairResult, PosedEntity
from .curve_surface import TANGENT_SIN, boundary_hits
from .subdivision import split
from .trace import trace_curves

__all__ = ["plane_patch"]

_START = 8
_RESOLVE_LEVEL = 2


def _plane(p: PosedEntity) -> tuple[np.ndarray, np.ndarray]:
    w = p.world
    return w.translation, w.matrix3[:, 2]


def _hunt_cubic(s: Bicubic, lin: np.ndarray, d: float, rects: np.ndarray) -> np.ndarray:
    """Roots of Eq. 25 along each rect's middle parameter lines, ``v = v_j``
    (a cubic in u) and ``u = u_i`` (a cubic in v): (u, v) pairs."""
    K = s.coefficients @ lin                        # (4, 4): sum_ij u^i v^j K_ij
    out = []
    for axis in (0, 1):
        lo, hi = rects[:, 2 * axis], rects[:, 2 * axis + 1]
        fixed = 0.5 * (rects[:, 2 - 2 * axis] + rects[:, 3 - 2 * axis])
        P = np.stack([np.ones_like(fixed), fixed, fixed**2, fixed**3], axis=1)
        c = P @ (K.T if axis == 0 else K)           # (n, 4) cubic coefficients
        c[:, 0] += d
        for k in range(len(rects)):
            roots = np.roots(c[k, ::-1]) if np.any(c[k, 1:]) else np.array([])
            roots = roots[np.abs(roots.imag) < 1e-9].real
            roots = roots[(roots >= lo[k]) & (roots <= hi[k])]
            out.extend((r, fixed[k]) if axis == 0 else (fixed[k], r) for r in roots)
    return np.array(out, dtype=float).reshape(-1, 2)


def _signed(q: PosedEntity, o, n, u, v, order: int = 1):
    ev = q.entity.surface.evaluate(u, v, order)
    w = q.world
    f = (w.apply(ev.p) - o) @ n
    return f, w.apply_vector(ev.du) @ n, w.apply_vector(ev.dv) @ n


def _hunt_newton(q: PosedEntity, o, n, rects, tol) -> np.ndarray:
    """Roots of f in each rect: Newton along the middle v-line (Eq. 29 for a
    plane: u <- u - f / f_u), along the middle u-line, and the minimum-norm
    (Moore–Penrose) step for one equation in two unknowns from the centre,
    ``Δ = -f ∇f / |∇f|²``. Converged roots inside their rect.

    The three modes iterate side by side, one evaluation per step for the
    rows still moving (a converged row keeps its (u, v), so its f is known):
    the same iterates as running the modes one after the other."""
    k = len(rects)
    cu = np.tile(0.5 * (rects[:, 0] + rects[:, 1]), 3)
    cv = np.tile(0.5 * (rects[:, 2] + rects[:, 3]), 3)
    mode = np.repeat(np.arange(3), k)              # 0: along u, 1: along v, 2: both
    u, v = cu.copy(), cv.copy()
    ok = np.zeros(3 * k, dtype=bool)
    live = np.ones(3 * k, dtype=bool)              # rows whose mode has not converged
    for _ in range(25):
        act = np.flatnonzero(live & ~ok)
        if not len(act):
            break
        f, fu, fv = _signed(q, o, n, u[act], v[act])
        good = np.abs(f) < tol
        ok[act] = good
        # a mode stops once all its rows are converged
        done = np.bincount(mode[ok], minlength=3) == k
        live &= ~done[mode]
        m = ~good & live[act]
        i, f, fu, fv, md = act[m], f[m], fu[m], fv[m], mode[act[m]]
        with np.errstate(divide="ignore", invalid="ignore"):
            g2 = fu * fu + fv * fv
            du = np.where(md == 0, f / fu, np.where(md == 2, f * fu / g2, 0.0))
            dv = np.where(md == 1, f / fv, np.where(md == 2, f * fv / g2, 0.0))
            nu, nv = u[i] - du, v[i] - dv
        u[i] = np.where(np.isfinite(nu), nu, cu[i])
        v[i] = np.where(np.isfinite(nv), nv, cv[i])
    r = np.tile(rects, (3, 1))
    ok &= ((u >= r[:, 0] - 1e-12) & (u <= r[:, 1] + 1e-12)
           & (v >= r[:, 2] - 1e-12) & (v <= r[:, 3] + 1e-12))
    return np.column_stack([u[ok], v[ok]])


def plane_patch(p: PosedEntity, q: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Interference of a planar entity ``p`` with an entity ``q`` of any kind."""
    if p.entity.surface.kind != "plane":
        return None
    tol = ctx.tol.geometric
    o, n = _plane(p)
    pts, penetrating = [], False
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
        found = _hunt_newton(q, o, n, rects, tol)
        if cubic:
            found = np.vstack([_hunt_cubic(s, lin, off, rects), found])
        if len(found):
            roots.append(found)
        width = (rects[0, 1] - rects[0, 0]) / (rect[1] - rect[0])
        if width <= ctx.resolution:
            # Below the resolution the exact extent still straddles the plane,
            # so f has a zero in each rect (intermediate values): a tangency
            # the iterations cannot resolve. Its centre stands for it.
            c = np.column_stack([0.5 * (rects[:, 0] + rects[:, 1]),
                                 0.5 * (rects[:, 2] + rects[:, 3])])
            roots.append(c)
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
                    y = np.column_stack([puv[mat], good])
                    polylines = trace_curves(p, q, y, ctx)
                elif penetrating:
                    # a verdict is all that is wanted: a crossing root settles it
                    return EntityPairResult(True, False, xyz[mat], method="plane-patch")
    # Boundary crossings (after the roots: in verdict mode they are often not
    # needed at all).
    for x, y in ((p, q), (q, p)):
        hits, transversal = boundary_hits(x, y, ctx)
        if len(hits):
            pts.append(hits)
            penetrating |= transversal
            if not ctx.curves:
                return EntityPairResult(True, not penetrating, np.vstack(pts),
                                        method="plane-patch")
    if not pts:
        return EntityPairResult.free("plane-patch")
    return EntityPairResult(True, not penetrating, np.vstack(pts), polylines, "plane-patch")
