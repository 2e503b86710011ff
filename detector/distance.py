"""Exact minimum distance between two posed solids, with witness points.

The distance of two solids is the least distance between a point of one's
material and a point of the other's (positive entities outside their
holes); zero, with the collision flagged, when they collide. It is found
per entity pair and certified by bounds:

1. **Order.** Entity pairs are taken in increasing order of a lower bound
   from their hulls (the best separating plane among the hulls' directions,
   :mod:`entities.hull`); once that bound reaches the best distance found,
   the remaining pairs are farther and are not looked at.
2. **Value.** For a pair, dense samples of both materials — interior
   parameter grids and every boundary curve (region loops, range sides,
   holes) — give the nearest sample pairs; each is refined to a local
   minimum by full Newton on the closest-point conditions: surface to
   surface (:func:`detector.newton.closest_pair`), boundary curve to
   surface (golden section along the curve over point projections), and
   curve to curve. A refined pair is kept only when both points lie in the
   materials, so every value reported is the distance of two real material
   points (an upper bound), and a local minimum when refined.
3. **Certificate.** Branch and bound over sub-patch pairs proves the lower
   bound: a pair of sub-patches is dropped when its exact boxes (or the
   exact extents along the line between their centres) are farther apart
   than the best distance, or when a sub-patch lies wholly outside its
   material (its centre is not material and no boundary piece crosses it).
   The exact extents are measured only where they can drop a pair (the
   sub-patch centres' distance, an upper bound, leaves room), a spline
   side's after the other side's, and at the last level only until the
   least bound is settled.
   ``lower`` is the least bound of the surviving leaves; the result is
   ``certified`` when ``distance - lower`` is within the relative accuracy
   ``rel`` of the solids' size (the true distance always lies in
   ``[lower, distance]``).

Closed forms first (:func:`batch_distances`, batched over poses): two convex
primitives by their cores (:func:`convex_distances`: points, segments and
boxes in closed form, other pairs by GJK on the exact cores) and a ball
against a solid of closed-form entities (:func:`ball_distances`), exact to
rounding and certified, answer without any of the above unless the pair
comes within two tolerances. In the branch and bound, entity pairs whose
cores' bound already proves them far enough are skipped, and where the
subdivision falls short of the bound it aims at (sub-patch boxes overlapping
across a thin gap: a flange over a bore) the pair's bound is raised by
sampling one entity — a cylinder's axis, a sphere's centre, a torus's core
circle, a plane's rect — against the other's closed-form point distance
(:func:`detector.closed_forms.ball_distance.sampled_gap`, compiled: the
distance to a set is 1-Lipschitz, so the samples' least distance less their
cover bounds it); that sampled bound comes first, before the subdivision.
The entity pairs are ordered by their hulls' gaps, all of them from one
compiled kernel (:func:`detector.hull_gaps.entity_gaps`).

Two convex solids (native primitives) also get GJK's certified bounds on
their exact support mappings (:func:`detector.gjk.clearance`),
which tighten ``lower``. (GJK alone would be faster, but its witness points
are only as accurate as the square root of its bounds' gap on curved
surfaces; the Newton-refined ones are exact.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cadlink.entities import Solid, Transform
from cadlink.entities.convex import (
    BoxSupport,
    CapsuleSupport,
    ConeSupport,
    CylinderSupport,
    PlacedSupport,
    SphereSupport,
)
from cadlink.entities.surface import TWO_PI, trig_range

from .boundary_curves import boundary_curves
from .closed_forms.ball_distance import (
    plane_height,
    point_entity_distance,
    ray_parity,
    sampled_bound,
    sampled_gap,
)
from .closed_forms.convex_distance import core_distances
from .closed_forms.cores import core_bound
from .core import Context, DistanceRequest, DistanceResult, PosedEntity
from .curve_surface import EntityBoundary
from .gjk import BOX, CONE, CYLINDER, POINT, SEGMENT, clearance, gjk_batch
from .hull_gaps import entity_gaps
from .meshes import mesh_distance, mesh_shells, mesh_triangle_entity, tree_box, triangle_name
from .newton import closest_pair
from .rays import point_in_solid
from .subdivision import paired_extent, split

__all__ = ["BoundWork", "ConvexBatch", "ball_distances", "batch_distances", "convex_distances",
           "entity_distance", "free_distance", "primitive_of"]

_GRID = 12              # interior samples per direction and entity
_CURVE_SAMPLES = 24     # samples per boundary piece
_CANDIDATES = 2         # sample pairs refined per kind of pair and entity pair
_LEVELS = 7             # branch-and-bound depth (each level halves both rects)
_MAX_PAIRS = 20_000
_PIECES = 64            # boxes per boundary piece when testing sub-patches against it


# ---------------------------------------------------------------------------
# samples
# ---------------------------------------------------------------------------
@dataclass
class _Samples:
    """Material samples of a posed entity: interior parameters and points,
    and boundary points with their (curve, τ)."""

    pe: PosedEntity
    uv: np.ndarray
    xyz: np.ndarray
    curves: list[EntityBoundary]
    cid: np.ndarray
    tau: np.ndarray
    bxyz: np.ndarray

    @property
    def points(self) -> np.ndarray:
        return np.vstack([self.xyz, self.bxyz])


_LOCAL: dict = {}       # (entity, holes) -> samples in the solid frame (entities are immutable)


def _local(pe: PosedEntity, cache: bool = True):
    key = (pe.entity, pe.holes)
    if key in _LOCAL:
        return _LOCAL[key]
    e = pe.entity
    u0, u1, v0, v1 = e.rect
    g = (np.arange(_GRID) + 0.5) / _GRID
    uu, vv = np.meshgrid(u0 + g * (u1 - u0), v0 + g * (v1 - v0))
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    uv = uv[pe.material(uv).astype(bool)]
    xyz = e.points(uv[:, 0], uv[:, 1])
    curves, cid, tau, bxyz = [], [], [], []
    t = np.linspace(0.0, 1.0, _CURVE_SAMPLES + 1)
    for ent in (e, *pe.holes):
        for c in boundary_curves(ent):
            ok = pe.material(c.uv(t)).astype(bool)
            if ok.any():
                cid.append(np.full(int(ok.sum()), len(curves)))
                tau.append(t[ok])
                q = c.uv(t[ok])
                bxyz.append(e.points(q[:, 0], q[:, 1]))
                curves.append(c)
    out = (uv, xyz, curves,
           np.concatenate(cid) if cid else np.zeros(0, dtype=int),
           np.concatenate(tau) if tau else np.zeros(0),
           np.vstack(bxyz) if bxyz else np.zeros((0, 3)))
    if cache:
        _LOCAL[key] = out
    return out


def _samples(pe: PosedEntity, cache: bool = True) -> _Samples:
    """The entity's material samples (computed once per entity, in its
    solid's frame, unless ``cache`` is False: throw-away entities) at the pose."""
    uv, xyz, curves, cid, tau, bxyz = _local(pe, cache)
    owner = PosedEntity(pe.entity, pe.pose)
    return _Samples(pe, uv, pe.pose.apply(xyz) if len(xyz) else xyz,
                    [EntityBoundary(owner, c) for c in curves], cid, tau,
                    pe.pose.apply(bxyz) if len(bxyz) else bxyz)


# ---------------------------------------------------------------------------
# local refinement
# ---------------------------------------------------------------------------
def _project_closed(pe: PosedEntity, p: np.ndarray) -> tuple | None:
    """:func:`_project` in closed form where the surface has one: a plane's
    foot clipped to the rect, a cylinder's angle (the nearer end of its
    range outside it) and clipped height — the rect's nearest points, not
    only a local one. None for other kinds."""
    e = pe.entity
    kind = e.surface.kind
    if kind not in ("plane", "cylinder"):
        return None
    u0, u1, v0, v1 = (float(c) for c in e.rect)
    local = pe.world.inverse().apply(p)
    if kind == "plane":
        y = np.column_stack([np.clip(local[:, 0], u0, u1), np.clip(local[:, 1], v0, v1)])
    else:
        a = u0 + np.mod(np.arctan2(local[:, 1], local[:, 0]) - u0, TWO_PI)
        past = a > u1                     # outside a partial range: the nearer end
        a = np.where(past & (a - u1 > u0 + TWO_PI - a), u0, np.minimum(a, u1))
        y = np.column_stack([a, np.clip(local[:, 2], v0, v1)])
    x = pe.world.apply(e.surface.points(y[:, 0], y[:, 1]))
    return y, x, np.linalg.norm(x - p, axis=1)


def _project(pe: PosedEntity, p: np.ndarray, st: np.ndarray, iterations: int = 30):
    """Closest points of the (untrimmed) surface to points ``p (n, 3)`` near
    parameters ``st (n, 2)``: in closed form for planes and cylinders
    (:func:`_project_closed`), else batched full Newton on ``|x(s, t) -
    p|² / 2`` inside the rect. Returns ``(st, x, d)`` of the best iterates."""
    p = np.asarray(p, float).reshape(-1, 3)
    closed = _project_closed(pe, p)
    if closed is not None:
        return closed
    s = pe.entity.surface
    w = pe.world
    lo, hi = pe.entity.rect[0::2], pe.entity.rect[1::2]
    y = np.clip(np.asarray(st, float).reshape(-1, 2), lo, hi)
    n = len(y)
    mu = np.full(n, 1e-9)
    best_f = np.full(n, np.inf)
    best_y, best_x = y.copy(), np.zeros((n, 3))
    eye = np.eye(2)
    act = np.arange(n)          # rows still moving: a row stops once its step
    for _ in range(iterations):  # (clipped to the rect) is below rounding
        ya, pa, ma = y[act], p[act], mu[act]
        ev = s.evaluate(ya[:, 0], ya[:, 1], 2)
        x = w.apply(ev.p)
        g = x - pa
        f = np.einsum("ij,ij->i", g, g)
        better = f < best_f[act]
        i = act[better]
        best_f[i], best_y[i], best_x[i] = f[better], ya[better], x[better]
        du, dv = w.apply_vector(ev.du), w.apply_vector(ev.dv)
        J = np.stack([du, dv], axis=2)                                    # (n, 3, 2)
        H = J.transpose(0, 2, 1) @ J
        H[:, 0, 0] += np.einsum("ij,ij->i", g, w.apply_vector(ev.duu))
        H[:, 1, 1] += np.einsum("ij,ij->i", g, w.apply_vector(ev.dvv))
        h01 = np.einsum("ij,ij->i", g, w.apply_vector(ev.duv))
        H[:, 0, 1] += h01
        H[:, 1, 0] += h01
        grad = (J.transpose(0, 2, 1) @ g[..., None])[..., 0]
        # the curvature terms only where they keep H positive definite (near a
        # pole of the parametrization they do not); Marquardt's diagonal
        # damping, so that a degenerate direction does not stall the other
        JtJ = J.transpose(0, 2, 1) @ J
        det = H[:, 0, 0] * H[:, 1, 1] - H[:, 0, 1] ** 2
        H = np.where(((det > 0) & (H[:, 0, 0] > 0))[:, None, None], H, JtJ)
        diag = np.maximum(np.abs(np.diagonal(H, axis1=1, axis2=2)),
                          1e-12 * np.abs(H).trace(axis1=1, axis2=2)[:, None] + 1e-300)
        damp = ma[:, None, None] * (diag[:, :, None] * eye)
        step = -np.linalg.solve(H + damp, grad[..., None])[..., 0]
        step = np.where(np.isfinite(step), step, 0.0)
        y_new = np.clip(ya + step, lo, hi)
        x_new = w.apply(s.points(y_new[:, 0], y_new[:, 1]))
        ok = np.einsum("ij,ij->i", x_new - pa, x_new - pa) <= f
        y[act] = np.where(ok[:, None], y_new, ya)
        mu[act] = np.where(ok, np.maximum(ma * 0.1, 1e-12), ma * 10.0)
        still = np.any(np.abs(y_new - ya) > 1e-13 * (1 + np.abs(y[act])), axis=1)
        act = act[still]
        if not len(act):
            break
    ev = w.apply(s.points(y[:, 0], y[:, 1]))
    f = np.einsum("ij,ij->i", ev - p, ev - p)
    better = f < best_f
    best_f[better], best_y[better], best_x[better] = f[better], y[better], ev[better]
    return best_y, best_x, np.sqrt(best_f)


def _candidates(A: _Samples, B: _Samples) -> list[tuple[float, np.ndarray, np.ndarray, tuple]]:
    """Refined candidate pairs ``(d, xa, xb, what)``, all of material points:
    the nearest sample pairs of each kind (interior or boundary on either
    side), so that a coarse sampling of one kind cannot hide the other's
    minimum."""
    from scipy.spatial import cKDTree

    na, nb = len(A.uv), len(B.uv)
    pa, pb = A.points, B.points
    out = []
    for ia in (np.arange(na), np.arange(na, len(pa))):
        for ib in (np.arange(nb), np.arange(nb, len(pb))):
            if not len(ia) or not len(ib):
                continue
            d, j = cKDTree(pb[ib]).query(pa[ia])
            top = [(int(k), int(ia[k]), int(ib[j[k]])) for k in np.argsort(d)[:_CANDIDATES]]
            # a boundary curve against the other's interior: the candidates'
            # zooms run together (one projection call per round)
            curve_a, curve_b = ia[0] >= na, ib[0] >= nb
            if curve_a != curve_b:
                refined = _curve_surface_many(A, B, [(i, jj) for _, i, jj in top], curve_a)
            elif not curve_a:
                refined = _surface_surface_many(A, B, [(i, jj) for _, i, jj in top])
            else:
                h = 1.0 / _CURVE_SAMPLES
                refined = [_curve_curve(A.curves[wa[1]], wa[2], B.curves[wb[1]], wb[2], h)
                           for _, i, jj in top for wa, wb in [(_where(A, i), _where(B, jj))]]
            for (k, i, jj), r in zip(top, refined, strict=True):
                out.append((float(d[k]), pa[i], pb[jj], ("sample",)))
                if r is not None:
                    out.append(r)
    return out


def _curve_surface_many(A: _Samples, B: _Samples, pairs: list[tuple[int, int]], on_a: bool):
    """Refined sample pairs ``(i, j)`` that are all a boundary sample of A
    against an interior one of B (``on_a``) or the reverse: the boundary
    point zoomed along its curve to the nearest projection onto the other
    surface, the zooms vectorized over the pairs (:func:`_zoom_many`)."""
    if not pairs:
        return []
    h = 1.0 / _CURVE_SAMPLES
    if on_a:
        jobs = [(A.curves[w[1]], w[2], B.uv[j]) for i, j in pairs for w in [_where(A, i)]]
        pe = B.pe
    else:
        jobs = [(B.curves[w[1]], w[2], A.uv[i]) for i, j in pairs for w in [_where(B, j)]]
        pe = A.pe
    st = np.array([job[2] for job in jobs], float)

    def f(ts):                                   # ts (m, k) -> distances (m, k)
        m, k = ts.shape
        P = np.vstack([c.points(t) for (c, _, _), t in zip(jobs, ts, strict=True)])
        _, _, d = _project(pe, P, np.repeat(st, k, axis=0))
        return d.reshape(m, k)

    t = _zoom_many(f, np.array([job[1] for job in jobs], float), h)
    out = []
    for (curve, _, st0), tk in zip(jobs, t, strict=True):
        c = curve.points(np.array([tk]))
        y, x, d = _project(pe, c, np.asarray(st0, float)[None])
        if not pe.material(y)[0]:
            out.append(None)
            continue
        c, x = c[0], x[0]
        out.append((float(d[0]), c, x, ("curve", "surface")) if on_a else
                   (float(d[0]), x, c, ("surface", "curve")))
    return out


def _zoom_many(f, t0: np.ndarray, h: float, rounds: int = 5, n: int = 33) -> np.ndarray:
    """Minimizers on ``[0, 1]`` of ``m`` functions at once (``f(ts (m, k)) ->
    (m, k)``, starting points ``t0 (m,)``): per row, the best of ``2 n``
    samples over the whole piece and of ``t0``, then ``n`` samples around it
    over ``[t - h, t + h]``, the bracket cut by ``(n - 1) / 2`` each round."""
    m = len(t0)
    rows = np.arange(m)
    ts = np.column_stack([np.tile(np.linspace(0.0, 1.0, 2 * n + 1), (m, 1)), t0])
    t = ts[rows, np.argmin(f(ts), axis=1)]
    for _ in range(rounds):
        ts = np.clip(np.linspace(t - h, t + h, n, axis=1), 0.0, 1.0)
        t = ts[rows, np.argmin(f(ts), axis=1)]
        h *= 2.0 / (n - 1)
    return t


def _where(S: _Samples, k: int):
    """``("in", uv)`` or ``("on", curve index, τ)`` of sample ``k``."""
    n = len(S.uv)
    if k < n:
        return ("in", S.uv[k])
    return ("on", int(S.cid[k - n]), float(S.tau[k - n]))


def _surface_surface_many(A: _Samples, B: _Samples, pairs: list[tuple[int, int]]):
    """Refined interior sample pairs ``(i, j)``: Newton on the closest-point
    conditions of the two surfaces from all of them at once."""
    pa, pb = A.pe, B.pe
    ea, eb = pa.entity, pb.entity
    seeds = np.array([np.concatenate([A.uv[i], B.uv[j]]) for i, j in pairs], float)
    # any material pair Newton reaches is a valid candidate (an upper
    # bound); converged or crawling along a degenerate direction (a pole)
    y, _, _ = closest_pair(ea.surface, pa.world, ea.rect, eb.surface, pb.world, eb.rect,
                           seeds, iterations=80)
    ok = pa.material(y[:, :2]).astype(bool) & pb.material(y[:, 2:]).astype(bool)
    xa = pa.world.apply(ea.surface.points(y[:, 0], y[:, 1]))
    xb = pb.world.apply(eb.surface.points(y[:, 2], y[:, 3]))
    d = np.linalg.norm(xa - xb, axis=1)
    return [(float(d[k]), xa[k], xb[k], ("surface", "surface")) if ok[k] else None
            for k in range(len(pairs))]


def _curve_curve(ca: EntityBoundary, ta: float, cb: EntityBoundary, tb: float, h: float):
    n = 33
    for _ in range(4):
        sa = np.clip(np.linspace(ta - h, ta + h, n), 0.0, 1.0)
        sb = np.clip(np.linspace(tb - h, tb + h, n), 0.0, 1.0)
        pa, pb = ca.points(sa), cb.points(sb)
        d = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        ta, tb = float(sa[i]), float(sb[j])
        h *= 2.0 / (n - 1)
    pa, pb = ca.points(np.array([ta]))[0], cb.points(np.array([tb]))[0]
    return float(np.linalg.norm(pa - pb)), pa, pb, ("curve", "curve")


# ---------------------------------------------------------------------------
# bounds
# ---------------------------------------------------------------------------
_BOUNDARY_BOXES: dict = {}     # (entity, holes) -> (u, v) boxes of its boundary pieces
_OUTSIDE: dict = {}            # (entity, holes, cells per side, tol) -> (ids, rects, flags) seen


def _boundary_boxes(pe: PosedEntity) -> np.ndarray:
    """The (u, v) boxes ``(m, 4)`` of the entity's boundary pieces (region
    loops, range sides, holes; ``_PIECES`` per piece) with their periodic
    images: they depend on the entity and its holes only, not on the pose."""
    key = (pe.entity, pe.holes)
    hit = _BOUNDARY_BOXES.get(key)
    if hit is not None:
        return hit
    e = pe.entity
    t = np.linspace(0.0, 1.0, _PIECES + 1)
    boxes = [c.param_box(t[:-1], t[1:]) for ent in (e, *pe.holes) for c in boundary_curves(ent)]
    B = np.vstack(boxes) if boxes else np.zeros((0, 4))
    shifts = [np.zeros(4)]
    for axis, period in enumerate(e.surface.periods):
        if period is not None:
            s = np.zeros(4)
            s[2 * axis:2 * axis + 2] = period
            shifts += [s, -s]
    B = np.vstack([B + s for s in shifts])
    _BOUNDARY_BOXES[key] = B
    return B


def _outside_now(pe: PosedEntity, rects: np.ndarray, tol: float) -> np.ndarray:
    centre = np.column_stack([0.5 * (rects[:, 0] + rects[:, 1]),
                              0.5 * (rects[:, 2] + rects[:, 3])])
    out = ~pe.material(centre).astype(bool)
    B = _boundary_boxes(pe)
    if not len(B) or not out.any():
        return out
    R = rects[out]
    meet = ((R[:, None, 0] <= B[None, :, 1] + tol) & (B[None, :, 0] <= R[:, None, 1] + tol)
            & (R[:, None, 2] <= B[None, :, 3] + tol) & (B[None, :, 2] <= R[:, None, 3] + tol))
    out[out] = ~meet.any(axis=1)
    return out


def _outside(pe: PosedEntity, rects: np.ndarray, tol: float) -> np.ndarray:
    """Sub-patches wholly outside the material: the centre is not material
    and no boundary piece's (u, v) box meets the rect (periodic images
    included).

    The answer depends on the entity, its holes and the rect only, and the
    branch and bound cuts the same rects at every pose: answers are kept
    per grid cell (a rect is looked up by its cell and must match the kept
    rect bit for bit, so a hit is the answer the test would give)."""
    e = pe.entity
    u0, u1, v0, v1 = (float(x) for x in e.rect)
    if not len(rects) or not (u1 > u0 and v1 > v0):
        return _outside_now(pe, rects, tol)
    w = rects[:, 1] - rects[:, 0]
    cells = np.rint((u1 - u0) / np.where(w > 0, w, 1.0)).astype(np.int64)
    out = np.zeros(len(rects), dtype=bool)
    for n in np.unique(cells):
        rows = np.flatnonzero(cells == n)
        R = rects[rows]
        cu = 0.5 * (R[:, 0] + R[:, 1])
        cv = 0.5 * (R[:, 2] + R[:, 3])
        iu = np.clip(np.floor((cu - u0) / (u1 - u0) * n), 0, n - 1).astype(np.int64)
        iv = np.clip(np.floor((cv - v0) / (v1 - v0) * n), 0, n - 1).astype(np.int64)
        ids = iu * n + iv
        key = (e, pe.holes, int(n), tol)
        kept = _OUTSIDE.get(key)
        found = np.zeros(len(rows), dtype=bool)
        if kept is not None:
            kid, krect, kflag = kept
            at = np.clip(np.searchsorted(kid, ids), 0, len(kid) - 1)
            found = (kid[at] == ids) & np.all(krect[at] == R, axis=1)
            out[rows[found]] = kflag[at[found]]
        miss = np.flatnonzero(~found)
        if len(miss):
            flags = _outside_now(pe, R[miss], tol)
            out[rows[miss]] = flags
            if n <= 1024:
                mid, mrect = ids[miss], R[miss]
                mid, first = np.unique(mid, return_index=True)
                mrect, flags = mrect[first], flags[first]
                if kept is not None:
                    fresh = ~np.isin(mid, kept[0])
                    mid = np.concatenate([kept[0], mid[fresh]])
                    mrect = np.vstack([kept[1], mrect[fresh]])
                    flags = np.concatenate([kept[2], flags[fresh]])
                order = np.argsort(mid, kind="stable")
                _OUTSIDE[key] = (mid[order], mrect[order], flags[order])
    return out


#: Surfaces whose exact extents cost a piecewise search (splines, NURBS):
#: measured after the other side's, only where the cheap bound fails.
_COSTLY = frozenset({"revolution", "ruled", "nurbs"})


def _box_support(lo: np.ndarray, hi: np.ndarray, d: np.ndarray, top: bool) -> np.ndarray:
    """Certified extreme of ``d . x`` over boxes ``[lo, hi] (n, 3)`` for unit
    rows ``d (n, 3)``: the max (``top``) or the min, widened by rounding."""
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    mid = np.einsum("ij,ij->i", d, c)
    rad = np.einsum("ij,ij->i", np.abs(d), h)
    slack = 8.0 * np.finfo(float).eps * (np.einsum("ij,ij->i", np.abs(d), np.abs(c)) + rad)
    return mid + rad + slack if top else mid - rad - slack


def _sector_support(surface, d: np.ndarray, rects: np.ndarray, top: bool) -> np.ndarray:
    """Certified extreme of ``d . x`` (local unit rows ``d (n, 3)``) over
    sub-patches ``rects (n, 4)`` of a surface of revolution
    ``x = (f(v) cos u, f(v) sin u, g(v))``: over the sector of revolution
    they lie in — u in the rect's range, ``f`` and ``g`` in their exact ranges
    over its v range (measured once per distinct rect, along x on the meridian
    u = 0 and along z) — ``c(u) f + d_z g`` with ``c = d_x cos u + d_y sin u``
    is extreme at the corners of the ranges of c, f and g. Looser than the
    exact extent, much cheaper (one profile search per rect, not per row)."""
    uniq, inv = np.unique(rects, axis=0, return_inverse=True)
    inv = inv.ravel()
    meridian = uniq.copy()
    meridian[:, 0] = meridian[:, 1] = 0.0
    lo, hi = surface.extent(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), meridian)
    f0, f1, g0, g1 = lo[inv, 0], hi[inv, 0], lo[inv, 1], hi[inv, 1]
    c0, c1 = trig_range(d[:, 0], d[:, 1], rects[:, 0], rects[:, 1])
    cf = np.stack([c0 * f0, c0 * f1, c1 * f0, c1 * f1])
    dz = d[:, 2]
    gz = np.stack([dz * g0, dz * g1])
    umag = np.maximum(np.abs(rects[:, 0]), np.abs(rects[:, 1]))
    fmag = np.maximum(np.abs(f0), np.abs(f1))
    gmag = np.maximum(np.abs(g0), np.abs(g1))
    slack = 64.0 * np.finfo(float).eps * (np.hypot(d[:, 0], d[:, 1]) * fmag * (umag + 8.0)
                                          + np.abs(dz) * gmag)
    if top:
        return cf.max(axis=0) + gz.max(axis=0) + slack
    return cf.min(axis=0) + gz.min(axis=0) - slack


def _centre_line_gap(sa, wa: Transform, ra: np.ndarray, la: np.ndarray, ha: np.ndarray,
                     sb, wb: Transform, rb: np.ndarray, lb: np.ndarray, hb: np.ndarray,
                     d: np.ndarray, need: float) -> np.ndarray:
    """Certified gaps ``(n,)`` of paired sub-patches along unit directions
    ``d (n, 3)`` (a's max to b's min of ``d . x``, from the exact extents of
    :func:`paired_extent`). Where exactly one side is a costly surface
    (:data:`_COSTLY`), the cheap side's exact extent is paired with the costly
    side's box support first, and the costly extent is measured only on the
    rows that bound leaves below ``need``: a gap proven at least ``need``
    either way drops the pair, so the caller keeps the same pairs."""
    costly_a, costly_b = sa.kind in _COSTLY, sb.kind in _COSTLY
    out = np.empty(len(d))
    if costly_a == costly_b or not len(d):
        _, hi_a = paired_extent(sa, d @ wa.matrix3, ra)
        lo_b, _ = paired_extent(sb, d @ wb.matrix3, rb)
        out[:] = (lo_b + d @ wb.translation) - (hi_a + d @ wa.translation)
        return out
    if costly_b:
        _, hi_a = paired_extent(sa, d @ wa.matrix3, ra)
        hi_a = hi_a + d @ wa.translation
        out[:] = _box_support(lb, hb, d, False) - hi_a
        k = np.flatnonzero(out < need)
        if len(k) and sb.kind == "revolution":
            out[k] = np.maximum(out[k], _sector_support(sb, d[k] @ wb.matrix3, rb[k], False)
                                + d[k] @ wb.translation - hi_a[k])
            k = k[out[k] < need]
        if len(k):
            lo_b, _ = paired_extent(sb, d[k] @ wb.matrix3, rb[k])
            out[k] = np.maximum(out[k], (lo_b + d[k] @ wb.translation) - hi_a[k])
        return out
    lo_b, _ = paired_extent(sb, d @ wb.matrix3, rb)
    lo_b = lo_b + d @ wb.translation
    out[:] = lo_b - _box_support(la, ha, d, True)
    k = np.flatnonzero(out < need)
    if len(k) and sa.kind == "revolution":
        out[k] = np.maximum(out[k], lo_b[k] - (_sector_support(sa, d[k] @ wa.matrix3, ra[k], True)
                                               + d[k] @ wa.translation))
        k = k[out[k] < need]
    if len(k):
        _, hi_a = paired_extent(sa, d[k] @ wa.matrix3, ra[k])
        out[k] = np.maximum(out[k], lo_b[k] - (hi_a + d[k] @ wa.translation))
    return out


def _centres(surface, world: Transform, rects: np.ndarray) -> np.ndarray:
    """World points ``(n, 3)`` of the surface at the rects' centres."""
    cu = 0.5 * (rects[:, 0] + rects[:, 1])
    cv = 0.5 * (rects[:, 2] + rects[:, 3])
    return world.apply(surface.points(cu, cv))


def _aim(sa, wa: Transform, ra: np.ndarray, la: np.ndarray, ha: np.ndarray,
         sb, wb: Transform, rb: np.ndarray, lb: np.ndarray, hb: np.ndarray,
         PI: np.ndarray, PJ: np.ndarray, L: np.ndarray, k: np.ndarray, need: float) -> None:
    """Raise the bounds ``L`` of sub-patch pairs ``k`` (rects ``PI``, ``PJ``)
    by the exact extents along the line between their boxes' centres, in place."""
    if not len(k):
        return
    d = 0.5 * (lb[PJ[k]] + hb[PJ[k]]) - 0.5 * (la[PI[k]] + ha[PI[k]])
    n = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(n > 0, d / np.where(n > 0, n, 1.0), [0.0, 0.0, 1.0])
    L[k] = np.maximum(L[k], _centre_line_gap(sa, wa, ra[PI[k]], la[PI[k]], ha[PI[k]],
                                             sb, wb, rb[PJ[k]], lb[PJ[k]], hb[PJ[k]], d, need))


def _lower(pa: PosedEntity, pb: PosedEntity, upper: float, eps: float) -> float:
    """A lower bound on the distance of two posed entities' materials, by
    branch and bound against ``upper``: when every pair of sub-patches is
    proven at least that far, the least of their bounds (``upper`` or more:
    a query's interval is as wide as proven, not cut at its aim)."""
    sa, sb = pa.entity.surface, pb.entity.surface
    wa, wb = pa.world, pb.world
    ptol = 1e-9
    ra, rb = split(pa.entity.rect[None], 4), split(pb.entity.rect[None], 4)
    ra, rb = ra[~_outside(pa, ra, ptol)], rb[~_outside(pb, rb, ptol)]
    if not len(ra) or not len(rb):
        return upper
    ii, jj = np.meshgrid(np.arange(len(ra)), np.arange(len(rb)), indexing="ij")
    PI, PJ = ii.ravel(), jj.ravel()
    dropped = np.inf                                  # the least bound of a pair dropped
    for level in range(_LEVELS):
        la, ha = sa.box(ra, wa)
        lb, hb = sb.box(rb, wb)
        L = np.linalg.norm(np.maximum(0.0, np.maximum(lb[PJ] - ha[PI], la[PI] - hb[PJ])),
                           axis=1)
        # the exact extents along the centre line, only where the boxes fail
        # and the centres' distance (an upper bound on the untrimmed
        # sub-patches' distance, so on any bound of it) leaves it a chance:
        # the others stay kept whatever the extents say, and get them only
        # where their bound is returned
        k = np.flatnonzero(L < upper - eps)
        xa, xb = _centres(sa, wa, ra), _centres(sb, wb, rb)
        gap = xb[PJ[k]] - xa[PI[k]]
        reach = np.linalg.norm(gap, axis=1) + 1e-12 * (
            1.0 + np.abs(xa[PI[k]]).sum(axis=1) + np.abs(xb[PJ[k]]).sum(axis=1))
        hopeless = reach < upper - eps
        _aim(sa, wa, ra, la, ha, sb, wb, rb, lb, hb, PI, PJ, L, k[~hopeless], upper - eps)
        keep = L < upper - eps
        if not keep.all():
            dropped = min(dropped, float(L[~keep].min()))
        if not keep.any():
            return max(upper, dropped)
        late = np.zeros(len(L), dtype=bool)
        late[k[hopeless]] = True
        PI, PJ, L, late = PI[keep], PJ[keep], L[keep], late[keep]
        if level == _LEVELS - 1 or 16 * len(PI) > _MAX_PAIRS:
            # only the least bound is returned: the late pairs' extents in
            # increasing order of their boxes' bound, until it passes the least
            # found (the rest cannot be lower: the same least bound)
            rest = np.flatnonzero(late)
            least = float(L[~late].min()) if (~late).any() else np.inf
            rest = rest[np.argsort(L[rest], kind="stable")]
            for s in range(0, len(rest), 256):
                part = rest[s:s + 256]
                part = part[L[part] < least]
                if not len(part):
                    break
                _aim(sa, wa, ra, la, ha, sb, wb, rb, lb, hb, PI, PJ, L, part, upper - eps)
                least = min(least, float(L[part].min()))
            return max(least, 0.0)
        ua, ia = np.unique(PI, return_inverse=True)
        ub, ib = np.unique(PJ, return_inverse=True)
        ra, rb = split(ra[ua]), split(rb[ub])
        oa, ob = _outside(pa, ra, ptol), _outside(pb, rb, ptol)
        ci = (ia.ravel()[:, None] * 4 + np.arange(4)).repeat(4, axis=1).ravel()
        cj = np.tile(ib.ravel()[:, None] * 4 + np.arange(4), (1, 4)).ravel()
        ok = ~oa[ci] & ~ob[cj]
        PI, PJ = ci[ok], cj[ok]
        if not len(PI):
            return max(upper, dropped)
    return upper                                      # not reached: the last level returns


# ---------------------------------------------------------------------------
# solids
# ---------------------------------------------------------------------------
def _entity_pairs(a: Solid, b: Solid) -> list[tuple[float, PosedEntity, PosedEntity]]:
    """Every pair of the posed solids' positive entities with the gap of
    their hulls (a certified lower bound, :func:`detector.hull_gaps.entity_gaps`),
    nearest first."""
    ents_a = [PosedEntity(e, a.pose, a.holes(e)) for e in a.positives]
    ents_b = [PosedEntity(e, b.pose, b.holes(e)) for e in b.positives]
    gaps = entity_gaps(a, b)
    order = np.argsort(gaps, axis=None, kind="stable")
    nb = len(ents_b)
    return [(float(gaps.flat[k]), ents_a[k // nb], ents_b[k % nb]) for k in order]


@dataclass
class BoundWork:
    """What the passes of one threshold query at one pose share
    (:func:`free_distance`): the entity pairs, nearest first, and the cheap
    bound of each pair tried, by ``(pair index, target)``."""

    pairs: list | None = None
    cheap: dict = field(default_factory=dict)


def _bound(pairs, target: float, eps: float, subdivide: bool = True,
           cheap: dict | None = None) -> float:
    """A certified lower bound on the solids' distance, aimed at ``target``:
    the least bound over the entity pairs — their hulls' gap, their cores'
    bound (:func:`core_bound`), else branch and bound — stopping at the first
    pair whose hulls' gap reaches ``target`` (the pairs come nearest
    first). It is ``target`` or more when every pair is proven that far.
    Without ``subdivide`` only the cheap bounds (cores, sampled) are taken
    (still certified, and often as good); ``cheap`` keeps them, by pair
    index and target, for a second call on the same pairs."""
    lower = np.inf
    cheap = {} if cheap is None else cheap
    for k, (gap, pa, pb) in enumerate(pairs):
        if gap >= min(lower, target):
            lower = min(lower, gap)
            break
        key = (k, target)
        if key not in cheap:
            # the cores' bound (spheres, cylinders, and planes against them)
            # first; else a sampled core, sphere centre or plane rect against
            # the other's closed-form point distance (cheap, and it holds
            # where the subdivision falls short: a cylinder in a bore, a
            # flange over a hole, boxes of sub-patches overlapping across a
            # thin gap)
            core = core_bound(pa, pb)
            cheap[key] = (core, True) if core is not None and core >= target else \
                sampled_bound(pa, pb, target)
        bound, settled = cheap[key]
        # then the subdivision where it falls short (unless it settled at
        # the pair's own ceiling: two planes' boundaries, a core's nearest
        # places)
        if bound < target and not settled and subdivide:
            bound = max(bound, _lower(pa, pb, target, eps))
        lower = min(lower, bound)
    return lower if np.isfinite(lower) else target


def _beyond(pa: PosedEntity, pb: PosedEntity, d: float) -> bool:
    """Whether two entities are proven at least ``d`` apart by a cheap
    bound (their cores', or a sampled one that gives up as soon as it
    cannot reach ``d``): a value search need not look at them."""
    core = core_bound(pa, pb)
    if core is not None and core >= d:
        return True
    return sampled_gap(pa, pb, d, short=False) >= d


def _value(pairs) -> tuple[float, np.ndarray, np.ndarray, tuple[str, str] | None]:
    """The least distance of material sample pairs refined by Newton (an
    upper bound attained by two material points), with its witnesses and
    entity pair; entity pairs whose hulls, or cheap bounds (:func:`_beyond`),
    are farther than the least found so far are not looked at."""
    samples: dict = {}

    def sampled(pe: PosedEntity) -> _Samples:
        if id(pe) not in samples:
            samples[id(pe)] = _samples(pe)
        return samples[id(pe)]

    best = (np.inf, np.full(3, np.nan), np.full(3, np.nan), None)
    for gap, pa, pb in pairs:
        if gap >= best[0]:
            break
        if np.isfinite(best[0]) and _beyond(pa, pb, best[0]):
            continue
        for d, xa, xb, _ in _candidates(sampled(pa), sampled(pb)):
            if d < best[0]:
                best = (d, xa, xb, (pa.entity.name, pb.entity.name))
    return best


def entity_distance(pa: PosedEntity, pb: PosedEntity, target: float | None = None,
                    eps: float = 0.0) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Certified bounds ``(lower, upper, xa, xb)`` on the distance of two posed
    entities' materials (free of each other), with the witnesses of
    ``upper``: the refined sample pairs of a solid pair's query, then branch
    and bound aimed at ``target`` (None: at the value, to ``eps``). Samples of
    ``pa`` are not cached (a throw-away entity, e.g. one mesh triangle)."""
    best = (np.inf, np.full(3, np.nan), np.full(3, np.nan))
    for d, xa, xb, _ in _candidates(_samples(pa, cache=False), _samples(pb)):
        if d < best[0]:
            best = (d, xa, xb)
    upper = best[0]
    aim = upper if target is None else min(target, upper)
    lower = _lower(pa, pb, aim, eps) if np.isfinite(aim) else 0.0
    return float(min(lower, upper)), float(upper), best[1], best[2]


def free_distance(a: Solid, b: Solid, ctx: Context, request: DistanceRequest,
                  subdivide: bool = True, work: BoundWork | None = None) -> DistanceResult:
    """The distance query of two posed solids that do not collide (the
    caller decided it; :func:`detector.queries.distance` is the public
    query), answered as the request asks (see the module docs):

    - ``threshold`` None: the exact value and its witnesses, certified by
      branch and bound to ``rel`` of the size;
    - a threshold with witnesses: the value, then a lower bound aimed at
      the threshold only when the value does not already fall below it;
    - a threshold without witnesses: the cheapest certified lower bound
      reaching the threshold — the hulls' gap, GJK for two convex solids,
      then branch and bound aimed at it (without ``subdivide``: the cheap
      bounds alone, kept in ``work`` with the entity pairs for a second
      call at the same poses, :class:`BoundWork`).

    Two convex primitives, and a ball against a solid of closed-form
    entities, are answered by closed forms (or GJK on exact cores) first
    (:func:`batch_distances`), in the same terms; the general search runs
    only where those decline or the pair comes within two tolerances.
    """
    fast = batch_distances(a, b, a.pose.matrix3[None], a.pose.translation[None],
                           b.pose.matrix3[None], b.pose.translation[None], ctx, request)
    if fast is not None and fast[0] is not None:
        return fast[0]
    ctx = ctx.pair(a, b)
    wa, wb = a.world_hull(), b.world_hull()
    size = float(max(np.max(wa.hi - wa.lo), np.max(wb.hi - wb.lo)))
    eps = request.rel * size
    t = request.threshold
    res = DistanceResult(a.name, b.name, wa.gap(wb), np.inf, t)
    if not request.witness and res.lower >= t:
        res.certified = True
        return res
    if any(m is not None for m in (*a.meshes, *b.meshes)):
        return _with_meshes(a, b, ctx, request, res, eps)
    convex = clearance(a, b, rel=request.rel)
    if convex is not None:
        res.lower, res.upper = max(res.lower, convex[0]), convex[1]
    if not request.witness:
        if res.lower < t:
            work = BoundWork() if work is None else work
            if work.pairs is None:
                work.pairs = _entity_pairs(a, b)
            res.lower = max(res.lower, _bound(work.pairs, t, 0.0, subdivide, work.cheap))
        res.certified = res.decided
        return res
    pairs = _entity_pairs(a, b)
    dist, xa, xb, names = _value(pairs)
    lower = min(res.lower, dist)
    res.upper, res.points, res.entities = float(dist), np.vstack([xa, xb]), names
    if t is None:
        res.lower = max(lower, _bound(pairs, dist, eps), 0.0)
        res.certified = bool(dist - res.lower <= eps + ctx.tol.geometric)
    else:
        res.lower = lower if res.below or lower >= t else \
            min(max(lower, _bound(pairs, t, 0.0)), dist)
        res.certified = res.decided
    return res


# ---------------------------------------------------------------------------
# solids with mesh shells
# ---------------------------------------------------------------------------
def _analytic_pairs(a: Solid, b: Solid) -> list[tuple[float, PosedEntity, PosedEntity]]:
    """:func:`_entity_pairs` of the solids' analytic shells only."""
    ents_a = [(PosedEntity(e, a.pose, a.holes(e)), e.hull.posed(a.pose))
              for e in a.analytic_positives]
    ents_b = [(PosedEntity(e, b.pose, b.holes(e)), e.hull.posed(b.pose))
              for e in b.analytic_positives]
    pairs = [(h1.gap(h2), p1, p2) for p1, h1 in ents_a for p2, h2 in ents_b]
    return sorted(pairs, key=lambda x: x[0])


def _near_triangles(solid: Solid, mesh, offset: int, pe: PosedEntity, pad: float
                    ) -> list[tuple[float, PosedEntity, PosedEntity]]:
    """The mesh's triangles within ``pad`` of a posed entity's world box, as
    planar entities paired with it, nearest hulls first."""
    hull = pe.entity.hull.posed(pe.pose)
    inv = solid.pose.inverse()
    tris = tree_box(mesh.bvh, hull.lo, hull.hi, inv.matrix3, inv.translation, pad)
    pairs = []
    for i in tris:
        tri = mesh_triangle_entity(mesh, int(i), triangle_name(solid.name, offset, [i])[0])
        pairs.append((tri.hull.posed(solid.pose).gap(hull), PosedEntity(tri, solid.pose), pe))
    return sorted(pairs, key=lambda x: x[0])


def _mesh_entity(solid: Solid, mesh, offset: int, pe: PosedEntity, cap: float,
                 witness: bool, eps: float):
    """Bounds ``(lower, upper, xa, xb, names)`` on the distance of a mesh
    shell (``solid``'s) and a posed entity: the triangles near the entity's
    box (within ``cap``, or within a distance found first) measured as
    planar entities by the generic machinery (``_value`` and ``_bound``)."""
    none = (np.inf, np.full(3, np.nan), np.full(3, np.nan), None)
    if np.isfinite(cap):
        pairs = _near_triangles(solid, mesh, offset, pe, cap)
        if not pairs:
            return (cap, *none)
    else:
        # some triangles first (the pad grown until there are), then every
        # triangle that can be closer than the distance they give
        hull = pe.entity.hull.posed(pe.pose)
        pad = max(solid.world_hull().gap(hull), 1e-12 * max(solid.size, 1e-300)) * 2.0
        while not (pairs := _near_triangles(solid, mesh, offset, pe, pad)):
            pad *= 4.0
        pairs = _near_triangles(solid, mesh, offset, pe, _value(pairs)[0])
    best = _value(pairs) if witness else none
    target = cap if np.isfinite(cap) else best[0]
    if witness and best[0] < target:
        return (best[0], *best)
    return (min(_bound(pairs, target, eps), best[0]), *best)


def _with_meshes(a: Solid, b: Solid, ctx: Context, request: DistanceRequest,
                 res: DistanceResult, eps: float) -> DistanceResult:
    """:func:`free_distance` of solids of which one at least has a mesh
    shell: mesh shells against mesh shells by the hierarchies' branch and
    bound (:func:`detector.meshes.mesh_distance`), mesh shells against the
    other's analytic entities on the triangles near each, analytic entities
    as for any solids; the least bounds over all of them."""
    t = request.threshold
    cap = np.inf if t is None else t
    exact = t is None
    lower, best = np.inf, (np.inf, np.full(3, np.nan), np.full(3, np.nan), None)
    for _, ma, oa in mesh_shells(a):
        for _, mb, ob in mesh_shells(b):
            md = mesh_distance(ma, a.pose, mb, b.pose, eps if exact else 0.0, t)
            lower = min(lower, md.lower)
            if md.upper < best[0]:
                best = (md.upper, md.points[0], md.points[1],
                        (triangle_name(a.name, oa, [md.ia])[0],
                         triangle_name(b.name, ob, [md.ib])[0]))
    for mesh_side, other, swap in ((a, b, False), (b, a, True)):
        for _, mesh, offset in mesh_shells(mesh_side):
            for e in other.analytic_positives:
                pe = PosedEntity(e, other.pose, other.holes(e))
                lo, up, xm, xe, names = _mesh_entity(mesh_side, mesh, offset, pe,
                                                     min(cap, best[0]), request.witness,
                                                     eps if exact else 0.0)
                lower = min(lower, lo)
                if up < best[0]:
                    best = (up, xe, xm, names[::-1]) if swap else (up, xm, xe, names)
    pairs = _analytic_pairs(a, b)
    if pairs:
        if request.witness:
            v = _value(pairs)
            if v[0] < best[0]:
                best = v
        target = min(cap, best[0])
        if np.isfinite(target):
            lower = min(lower, _bound(pairs, target, eps if exact else 0.0))
    res.lower = max(res.lower, min(lower, best[0]), 0.0)
    if np.isfinite(best[0]):             # attained by two material points
        res.upper, res.points, res.entities = float(best[0]), np.vstack(best[1:3]), best[3]
    res.certified = bool(res.upper - res.lower <= eps + ctx.tol.geometric) if exact else \
        res.decided
    return res


# ---------------------------------------------------------------------------
# convex primitives, batched over poses
# ---------------------------------------------------------------------------
_KINDS = {SphereSupport: "sphere", CapsuleSupport: "capsule", CylinderSupport: "cylinder",
          BoxSupport: "box", ConeSupport: "cone"}
_CORE_KIND = {"sphere": POINT, "capsule": SEGMENT, "cylinder": CYLINDER, "box": BOX,
              "cone": CONE}
_PRIMITIVES: dict = {}          # id(convex support) -> (support, primitive)


def primitive_of(solid: Solid):
    """``(kind, params, R0, t0)`` of a solid that is one convex primitive
    (sphere, capsule, cylinder, box, cone; possibly placed by ``(R0, t0)`` in
    its frame) with no mesh shell, else None. ``params``: ``radius``,
    ``half`` (half-height, or the box's half-extents), ``axis``."""
    cvx = solid.convex
    if cvx is None:
        return None
    hit = _PRIMITIVES.get(id(cvx))
    if hit is not None and hit[0] is cvx:
        return hit[1]
    R0, t0 = np.eye(3), np.zeros(3)
    inner = cvx
    while isinstance(inner, PlacedSupport):
        R0, t0 = R0 @ inner.R, R0 @ inner.t + t0
        inner = inner.inner
    kind = _KINDS.get(type(inner))
    out = None
    if kind is not None and all(m is None for m in solid.meshes):
        if kind == "box":
            params = {"radius": 0.0, "half": np.array(inner.half, float), "axis": np.zeros(3)}
        elif kind == "sphere":
            params = {"radius": inner.radius, "half": 0.0, "axis": np.array([0.0, 0.0, 1.0])}
        else:
            params = {"radius": inner.radius, "half": inner.half,
                      "axis": np.array(inner.axis, float)}
        out = (kind, params, R0, t0)
    _PRIMITIVES[id(cvx)] = (cvx, out)
    return out


def _kernel_params(kind: str, p: dict) -> tuple[int, np.ndarray, float]:
    """GJK core kind, kernel parameters and rounding radius of a primitive."""
    v = np.zeros(8)
    if kind == "box":
        v[:3] = p["half"]
        return BOX, v, 0.0
    v[3], v[4], v[5:] = p["radius"], p["half"], p["axis"]
    rho = float(p["radius"]) if kind in ("sphere", "capsule") else 0.0
    return _CORE_KIND[kind], v, rho


@dataclass
class ConvexBatch:
    """Distances of ``n`` pose pairs of two convex primitives: certified
    bounds ``lower <= d <= upper`` (``upper = |xa - xb|``), witness points
    ``xa``, ``xb (n, 3)`` on the solids (world), and ``method`` per row
    (0 closed form, 1 GJK, 2 ball against a solid's entities); ``entity_b``:
    the index of b's positive entity holding ``xb`` when known."""

    lower: np.ndarray
    upper: np.ndarray
    xa: np.ndarray
    xb: np.ndarray
    method: np.ndarray
    entity_b: np.ndarray | None = None


def convex_distances(a: Solid, b: Solid, Ra: np.ndarray, ta: np.ndarray, Rb: np.ndarray,
                     tb: np.ndarray, rel: float = 1e-6,
                     threshold: float | None = None) -> ConvexBatch | None:
    """Distances of two convex primitive solids (:func:`primitive_of`) at
    ``n`` pose pairs (solid poses ``Ra, Rb (n, 3, 3)``, ``ta, tb (n, 3)``),
    or None when either is not one.

    Spheres, capsules and boxes (not two boxes), and cylinders wherever the
    closest points fall on their sides, by the closed forms of
    :mod:`detector.closed_forms.convex_distance` (exact to rounding); the
    other rows (cones, two boxes, cylinder rims and caps) by GJK on the exact
    cores (:func:`detector.gjk.gjk_batch`), narrowed to ``rel`` of the size at
    least, or only until it decides ``threshold`` when given. Rows where the
    solids come within rounding of each other have ``lower = 0`` (the caller
    decides contact)."""
    pa, pb = primitive_of(a), primitive_of(b)
    if pa is None or pb is None:
        return None
    n = len(ta)
    ka, par_a, R0a, t0a = pa
    kb, par_b, R0b, t0b = pb
    Ra, Rb = np.asarray(Ra, float).reshape(n, 3, 3), np.asarray(Rb, float).reshape(n, 3, 3)
    ta, tb = np.asarray(ta, float).reshape(n, 3), np.asarray(tb, float).reshape(n, 3)
    Wa, Wb = Ra @ R0a, Rb @ R0b
    ca, cb = Ra @ t0a + ta, Rb @ t0b + tb
    size = max(a.size, b.size)
    slack = 4e-16 * (4.0 * size + np.max(np.abs(ca - cb), axis=1, initial=0.0))
    lower, upper = np.zeros(n), np.zeros(n)
    xa, xb = np.zeros((n, 3)), np.zeros((n, 3))
    method = np.ones(n, dtype=np.int8)
    todo = np.ones(n, dtype=bool)
    if "cone" not in (ka, kb) and (ka, kb) != ("box", "box"):
        d, wa, wb, ok = core_distances(ka, Wa, ca, par_a, kb, Wb, cb, par_b)
        upper[ok], xa[ok], xb[ok], method[ok] = d[ok], wa[ok], wb[ok], 0
        lower[ok] = np.maximum(d[ok] - slack[ok], 0.0)
        todo = ~ok
    if todo.any():
        i = np.flatnonzero(todo)
        kka, va, rho_a = _kernel_params(ka, par_a)
        kkb, vb, rho_b = _kernel_params(kb, par_b)
        rho = rho_a + rho_b
        stop = np.full(len(i), np.nan if threshold is None else threshold + rho)
        lo, up, wa, wb = gjk_batch(kka, va, Wa[i], ca[i], kkb, vb, Wb[i], cb[i], stop,
                                   rel=min(1e-13, rel), size=size)
        g = wb - wa
        u = g / np.where(up > 0, up, 1.0)[:, None]
        lower[i] = np.maximum(lo - rho - slack[i], 0.0)
        upper[i] = np.maximum(up - rho, 0.0)
        xa[i], xb[i] = wa + rho_a * u, wb - rho_b * u
    upper = np.maximum(upper, lower)
    return ConvexBatch(lower, upper, xa, xb, method)


#: The parity ray of :func:`ball_distances` (skew to every axis and diagonal).
_RAY = np.array([0.5773502, 0.6123724, 0.5400617]) / np.linalg.norm([0.5773502, 0.6123724,
                                                                      0.5400617])


def ball_distances(ball: Solid, other: Solid, Ra: np.ndarray, ta: np.ndarray, Rb: np.ndarray,
                   tb: np.ndarray, ctx: Context) -> ConvexBatch | None:
    """Distances of a sphere primitive ``ball`` and any solid ``other`` with a
    single shell of closed-form entities (planes trimmed by lines and arcs,
    full spheres and tori, whole-turn cylinders: see
    :mod:`detector.closed_forms.ball_distance`) at ``n`` pose pairs, or None.

    The centre's distance ``D`` to the nearest entity, less the radius, is
    the distance whenever the centre is outside ``other`` (its hull, else the
    parity of a ray's closed-form crossings, else :func:`point_in_solid`)
    and ``D`` exceeds the radius by two tolerances; the other rows get
    ``lower = 0`` (the caller decides contact). ``ctx``: the pair's."""
    pa = primitive_of(ball)
    if pa is None or pa[0] != "sphere" or other.convex is not None \
            or any(m is not None for m in other.meshes) or len(other.shells) != 1:
        return None
    n = len(ta)
    r = float(pa[1]["radius"])
    Ra, Rb = np.asarray(Ra, float).reshape(n, 3, 3), np.asarray(Rb, float).reshape(n, 3, 3)
    ta, tb = np.asarray(ta, float).reshape(n, 3), np.asarray(tb, float).reshape(n, 3)
    c = Ra @ pa[3] + ta                                       # world centres
    local = np.einsum("nji,nj->ni", Rb, c - tb)               # in other's frame
    ident = Transform()
    pes = [PosedEntity(e, ident, other.holes(e)) for e in other.positives]
    tol = ctx.tol.geometric
    best, foot = np.full(n, np.inf), np.zeros((n, 3))
    which = np.zeros(n, dtype=int)
    exact = np.ones(n, dtype=bool)
    # closed forms of curved entities first, then planes by their heights:
    # a plane whose height already exceeds the best found is not measured
    heights = [plane_height(pe, local) for pe in pes]
    order = sorted(range(len(pes)), key=lambda j: -1.0 if heights[j] is None else
                   float(heights[j].min()))
    for j in order:
        pe = pes[j]
        if heights[j] is not None and np.all(heights[j] >= best):
            continue
        out = point_entity_distance(pe, local, band=tol)
        if out is None:
            return None
        d, x, ok = out
        closer = d < best
        best[closer], foot[closer], which[closer], exact[closer] = d[closer], x[closer], j, \
            ok[closer]
    size = max(ball.size, other.size)
    slack = 4e-16 * (8.0 * size + np.max(np.abs(local), axis=1, initial=0.0))
    clear = (best - r > 2.0 * tol + slack) & exact
    # inside the other solid? outside its hull is outside; else ray parity
    hull = other.hull
    outside = np.any(local @ hull.directions.T > hull.offsets, axis=1)
    ask = np.flatnonzero(clear & ~outside)
    if len(ask):
        par = ray_parity(pes, local[ask], _RAY, tol, size)
        inside, ok = (np.zeros(len(ask), bool), np.zeros(len(ask), bool)) if par is None else par
        outside[ask] = ~inside & ok
        for k in ask[~ok]:
            outside[k] = not point_in_solid(local[k], other, ctx, ident)
    free = clear & outside
    lower = np.where(free, np.maximum(best - r - slack, 0.0), 0.0)
    upper = np.where(free, best - r, 0.0)
    xb = np.einsum("nij,nj->ni", Rb, foot) + tb
    g = xb - c
    u = g / np.maximum(np.linalg.norm(g, axis=1), 1e-300)[:, None]
    return ConvexBatch(lower, upper, c + r * u, xb, np.full(n, 2, dtype=np.int8), which)


# ---------------------------------------------------------------------------
# results of the batched forms
# ---------------------------------------------------------------------------
_NAMES: dict = {}               # (id(hull), name) -> (hull, names, lo, hi) of a solid


def _entity_boxes(s: Solid):
    key = (id(s.hull), s.name)
    hit = _NAMES.get(key)
    if hit is None or hit[0] is not s.hull:
        ents = s.positives
        boxes = [e.bounds(Transform()) for e in ents]
        hit = (s.hull, [e.name for e in ents], np.array([b[0] for b in boxes]),
               np.array([b[1] for b in boxes]))
        _NAMES[key] = hit
    return hit[1:]


def _entity_names(s: Solid, R: np.ndarray, t: np.ndarray, x: np.ndarray, pad: float,
                  index: np.ndarray | None = None) -> list:
    """The name of an entity of ``s`` whose box (solid frame) holds each
    world witness point ``x (n, 3)`` (at solid poses ``R, t``), or of the
    positive entities ``index`` when known."""
    names, lo, hi = _entity_boxes(s)
    if index is not None:
        return [names[j] for j in index]
    local = np.einsum("nji,nj->ni", R, x - t)
    inside = np.all((local[:, None] >= lo - pad) & (local[:, None] <= hi + pad), axis=2)
    k = np.argmax(inside, axis=1)
    return [names[j] if ok else None for j, ok in zip(k, inside.any(axis=1), strict=True)]


def batch_distances(a: Solid, b: Solid, Ra: np.ndarray, ta: np.ndarray, Rb: np.ndarray,
                    tb: np.ndarray, ctx: Context,
                    request: DistanceRequest) -> list[DistanceResult | None] | None:
    """The distance query (as :func:`free_distance` answers it) of two convex
    primitives (:func:`convex_distances`) or of a ball and a solid of
    closed-form entities (:func:`ball_distances`) at ``n`` pose pairs
    (rotations ``(n, 3, 3)``, translations ``(n, 3)``), all at once: one
    :class:`DistanceResult` per pose pair, None where the pair comes within
    two tolerances (contact is for the general query to decide); None when
    neither form applies."""
    batch: ConvexBatch | None = convex_distances(
        a, b, Ra, ta, Rb, tb, request.rel,
        None if request.witness else request.threshold)
    pair = ctx.pair(a, b)
    if batch is None:
        batch = ball_distances(a, b, Ra, ta, Rb, tb, pair)
    index_a = None
    if batch is None:
        swapped = ball_distances(b, a, Rb, tb, Ra, ta, pair)
        if swapped is not None:
            batch = ConvexBatch(swapped.lower, swapped.upper, swapped.xb, swapped.xa,
                                swapped.method)
            index_a = swapped.entity_b
    if batch is None:
        return None
    tol = pair.tol.geometric
    free = batch.lower > 2.0 * tol
    t = request.threshold
    eps = request.rel * max(a.size, b.size) + tol
    if request.witness:
        na = _entity_names(a, Ra, ta, batch.xa, 1e-9 * a.size + tol, index_a)
        nb = _entity_names(b, Rb, tb, batch.xb, 1e-9 * b.size + tol, batch.entity_b)
    n = len(Ra)
    points = np.stack([batch.xa, batch.xb], axis=1) if request.witness else \
        np.full((n, 2, 3), np.nan)
    if not request.witness:
        na = nb = [None] * n
    lower, upper = batch.lower.tolist(), batch.upper.tolist()
    if t is None:
        certified = (batch.upper - batch.lower <= eps).tolist()
    else:
        certified = ((batch.upper < t) | (batch.lower >= t)).tolist()
    return [DistanceResult(a.name, b.name, lower[k], upper[k], t, points[k], False, False,
                           (na[k], nb[k]) if na[k] is not None and nb[k] is not None else None,
                           certified[k]) if free[k] else None
            for k in range(n)]
