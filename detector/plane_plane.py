"""The paper's Type II vs Type II algorithm: two planar entities, exactly.

Paper Sec. 3.1. Two planes that are parallel and distinct cannot meet. Two
planes that cross do so along a line ``L``; in each plane's own (u, v)
coordinates ``L`` is a 2D line, and an entity's material on ``L`` can only
begin or end where ``L`` crosses one of its boundary pieces — an outer loop
edge, a side of its range rectangle, or a boundary of one of its holes.
Every such crossing is found exactly (segment–line, and circle–line
restricted to the arc's angular span: :func:`detector.planar.line_crossings`),
the points are sorted along ``L``, and each segment between consecutive
points is represented by its midpoint ``s``, where the combined indicators
``Π_a(s) Π_b(s)`` (Eq. 11–14) decide. Interference is a segment (or an
isolated crossing point) with ``Π = 1``.

A piece of ``L`` inside both materials is a *penetration* when, there, each
entity has material on both sides of ``L``; when one of them has material
on one side only (``L`` runs along its boundary: a face whose edge rests on
the other face), or the piece is no longer than the tolerance (a corner or
an arc touching the other face), it is a touching contact.

Coplanar planes (the same plane within tolerance) are in contact when their
materials overlap in area: every crossing of a boundary piece of one with a
boundary piece of the other is probed just off the crossing in the four
bisector directions of the two curves (on both sides of them where they are
parallel), and every boundary piece just off its midpoint on both sides
(which finds a material component lying wholly inside the other's); a probe
in the interior of both materials — beyond every boundary band, so that
faces sharing only an edge or a corner do not count — is a witness. Coplanar contact
is reported as touching.
"""

from __future__ import annotations

import numpy as np

from cadlink.entities import TOL, Edges, Plane, Transform

from .boundary_curves import boundary_table
from .core import Context, EntityPairResult, PosedEntity
from .planar import curve_crossings_2d, line_crossings

__all__ = ["plane_plane"]

METHOD = "plane-plane"
#: Probe offsets (material on each side of L, coplanar overlap) are this many
#: tolerances: beyond every boundary band, far below any feature.
PROBE_FACTOR = 8.0
#: A probe along a shallow bisector goes at most this many probe offsets far
#: (so that it clears the boundary bands of both curves).
MAX_REACH = 1000.0
#: Coplanar contact reports at most this many witness points.
MAX_WITNESSES = 16


def _curves(p: PosedEntity) -> Edges:
    """Every boundary piece of a posed entity: its own and its holes'."""
    return Edges.concat([boundary_table(p.entity), *(boundary_table(h) for h in p.holes)])


def _corners(p: PosedEntity) -> np.ndarray:
    """World corners ``(4, 3)`` of the entity's rect (it contains the region)."""
    u0, u1, v0, v1 = p.entity.rect
    uv = np.array([[u0, v0, 0.0], [u1, v0, 0.0], [u1, v1, 0.0], [u0, v1, 0.0]])
    return p.world.apply(uv)


def plane_plane(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Interference of two planar entities (paper Sec. 3.1), exactly.

    Parameters
    ----------
    a, b : PosedEntity
        Entities whose surfaces are :class:`entities.Plane`, with loops and/or
        ranges, each with its holes.
    ctx : Context
        ``ctx.tol.geometric`` decides parallel/coplanar planes, coincident
        crossings and point contacts; ``ctx.curves`` whether polylines are
        returned.

    Returns
    -------
    EntityPairResult or None
        ``method="plane-plane"``. Crossing planes: ``points`` are the
        midpoints of the interfering pieces of the common line (the point
        itself for an isolated contact), ``polylines`` the pieces as
        ``(2, 3)`` segments. Coplanar contact: ``touching=True`` and probe
        points inside both materials. None when a surface is not a plane, or
        when a boundary is a NURBS curve edge (the planar kernels know lines and
        arcs only: the general algorithm decides).
    """
    if not (isinstance(a.entity.surface, Plane) and isinstance(b.entity.surface, Plane)):
        return None
    if _curves(a).has_curves or _curves(b).has_curves:
        return None
    tol = float(ctx.tol.geometric)
    Wa, Wb = a.world, b.world
    na, nb = Wa.matrix3[:, 2], Wb.matrix3[:, 2]
    # signed distances of each rect's corners to the other plane
    da = (_corners(a) - Wb.translation) @ nb
    db = (_corners(b) - Wa.translation) @ na
    # one region wholly on one side of the other plane (parallel planes too)
    if da.min() > tol or da.max() < -tol or db.min() > tol or db.max() < -tol:
        return EntityPairResult.free(METHOD)
    if np.abs(da).max() <= tol or np.abs(db).max() <= tol:
        return _coplanar(a, b, ctx)
    return _crossing(a, b, ctx)


# ---------------------------------------------------------------------------
# crossing planes
# ---------------------------------------------------------------------------
def _crossing(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult:
    """Planes that cross along a line: sort the boundary crossings along it."""
    tol = float(ctx.tol.geometric)
    Wa, Wb = a.world, b.world
    na, nb = Wa.matrix3[:, 2], Wb.matrix3[:, 2]
    w = np.cross(na, nb)
    w /= np.linalg.norm(w)
    # the point of L nearest the middle of the two rects
    mid = 0.5 * (_corners(a).mean(axis=0) + _corners(b).mean(axis=0))
    p0 = np.linalg.solve(np.stack([na, nb, w]),
                         [na @ Wa.translation, nb @ Wb.translation, w @ mid])
    lines = []
    lam_all = []
    for p in (a, b):
        inv = p.world.inverse()
        q = inv.apply(p0)[:2]
        d = inv.apply_vector(w)[:2]
        d = d / np.hypot(d[0], d[1])
        lines.append((q, d))
        _, _, lam = line_crossings(_curves(p), q, d, tol)
        lam_all.append(lam)
    lam = np.sort(np.concatenate(lam_all))
    if not len(lam):
        return EntityPairResult.free(METHOD)
    # crossings closer than the tolerance are one point
    start = np.concatenate([[True], np.diff(lam) > tol])
    grp = np.cumsum(start) - 1
    pts = np.bincount(grp, weights=lam) / np.bincount(grp)
    mids = 0.5 * (pts[:-1] + pts[1:])

    # every material query of an entity in one call: the crossing points,
    # the midpoints, and the midpoints moved off L to either side
    delta = PROBE_FACTOR * max(tol, TOL.param)
    k, m = len(pts), len(mids)
    on = []
    for kk, p in enumerate((a, b)):
        q, d = lines[kk]
        side = np.array([-d[1], d[0]]) * delta
        base = q + mids[:, None] * d
        uv = np.concatenate([q + pts[:, None] * d, base, base + side, base - side])
        on.append(_material(p, uv))
    on_pt = on[0][:k] & on[1][:k]
    on_seg = on[0][k:k + m] & on[1][k:k + m]
    if not (on_pt.any() or on_seg.any()):
        return EntityPairResult.free(METHOD)
    # penetration: both materials on both sides of L somewhere in the piece
    two_sided = np.ones(m, dtype=bool)
    for o in on:
        two_sided &= o[k + m:k + 2 * m] & o[k + 2 * m:]
    # runs of interfering segments, and isolated interfering points
    pieces: list[tuple[int, int]] = []            # point index range [i, j]
    i = 0
    while i < k - 1:
        if on_seg[i]:
            j = i
            while j + 1 < k - 1 and on_seg[j + 1]:
                j += 1
            pieces.append((i, j + 1))
            i = j + 1
        else:
            i += 1
    covered = np.zeros(k, dtype=bool)
    for i0, j0 in pieces:
        covered[i0:j0 + 1] = True
    for i0 in np.flatnonzero(on_pt & ~covered):
        pieces.append((int(i0), int(i0)))
    pieces.sort()
    touching = True
    points, polylines = [], []
    for i0, j0 in pieces:
        s0, s1 = pts[i0], pts[j0]
        length = s1 - s0
        if length > tol and two_sided[i0:j0].any():
            touching = False
        points.append(p0 + 0.5 * (s0 + s1) * w)
        if j0 > i0 and ctx.curves:
            polylines.append(np.stack([p0 + s0 * w, p0 + s1 * w]))
    return EntityPairResult(True, touching, np.array(points), polylines, METHOD)


# ---------------------------------------------------------------------------
# coplanar planes
# ---------------------------------------------------------------------------
def _material(p: PosedEntity, uv: np.ndarray, interior: bool = False) -> np.ndarray:
    """Π of ``p`` at ``uv (n, 2)`` as bools — :meth:`PosedEntity.material`
    (in the region, boundary included; in no hole, its rim excluded), each
    hole tested only on the points inside its rect. With ``interior`` the
    material's interior instead: in the region and outside every hole by
    more than the boundary band."""
    region, hole = ("open", "closed") if interior else (None, None)
    out = p.entity.contains(uv, boundary=region)
    pad = 2.0 * TOL.param
    for h in p.holes:
        u0, u1, v0, v1 = h.rect
        near = np.flatnonzero(out & (uv[:, 0] >= u0 - pad) & (uv[:, 0] <= u1 + pad)
                              & (uv[:, 1] >= v0 - pad) & (uv[:, 1] <= v1 + pad))
        if len(near):
            out[near] &= ~h.contains(uv[near], boundary=hole)
    return out


def _coplanar(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult:
    """Same plane: contact when the materials overlap in area (2D, in a's frame)."""
    tol = float(ctx.tol.geometric)
    delta = PROBE_FACTOR * max(tol, TOL.param)
    b_in_a: Transform = a.world.inverse() @ b.world
    a_in_b: Transform = b_in_a.inverse()
    M = b_in_a.matrix3[:2, :2]
    # the in-plane block of a rotation between coplanar frames is orthogonal
    # (a reflection when the normals are opposite); re-orthogonalize it
    U, _, Vt = np.linalg.svd(M)
    M = U @ Vt
    t = b_in_a.translation[:2]
    ca = _curves(a)
    cb = _curves(b).transformed(M, t)
    probes = []
    # probes around every boundary crossing, along the bisectors of the curves
    X = curve_crossings_2d(ca, cb, tol)
    if len(X["points"]):
        p, ta, tb = X["points"], X["ta"], X["tb"]
        # curves that cross at an angle: the four bisectors point into the
        # four quadrants; (nearly) parallel curves: the two sides of them
        sin = np.abs(ta[:, 0] * tb[:, 1] - ta[:, 1] * tb[:, 0])
        par = sin < 1e-3
        nrm_a = np.stack([-ta[:, 1], ta[:, 0]], axis=1)
        for dvec in (ta + tb, ta - tb, -ta + tb, -ta - tb):
            dvec = np.where(par[:, None], 0.0, dvec)
            n = np.hypot(dvec[:, 0], dvec[:, 1])
            ok = n > 0
            # |ta ± tb| = 2 sin(angle between the probe and the curves)
            reach = delta / np.clip(0.5 * n[ok], 1.0 / MAX_REACH, 1.0)
            probes.append(p[ok] + reach[:, None] * dvec[ok] / n[ok, None])
        probes.append(p[par] + delta * nrm_a[par])
        probes.append(p[par] - delta * nrm_a[par])
    # probes on both sides of every boundary piece's midpoint
    for c in (ca, cb):
        idx = np.arange(len(c))
        half = np.full(len(c), 0.5)
        mid, tg = c.points(idx, half), c.tangents(idx, half)
        nv = np.stack([-tg[:, 1], tg[:, 0]], axis=1)
        probes += [mid + delta * nv, mid - delta * nv]
    P = np.concatenate(probes) if probes else np.zeros((0, 2))
    if not len(P):
        return EntityPairResult.free(METHOD)
    uv_b = a_in_b.apply(np.column_stack([P, np.zeros(len(P))]))[:, :2]
    hit = _material(a, P, interior=True) & _material(b, uv_b, interior=True)
    if not hit.any():
        return EntityPairResult.free(METHOD)
    wit = P[hit]
    # a few distinct witnesses suffice
    _, first = np.unique(np.round(wit / (16.0 * delta)), axis=0, return_index=True)
    wit = wit[np.sort(first)][:MAX_WITNESSES]
    W = a.world.apply(np.column_stack([wit, np.zeros(len(wit))]))
    return EntityPairResult(True, True, W, [], METHOD)
