"""Vectorized geometry of triangles, numpy over ``(n, 3, 3)`` arrays.

The kernels :mod:`detector.mesh_entities` builds its closed forms from,
each over n triangles at once (no Python loop per triangle): the closest
point of a triangle to a point (Ericson's Voronoi regions), the triangle
inset by a distance, the segment where an affine function vanishes on it,
the exact range of the distance to an axis over a triangle clipped to a
slab, convex polygons clipped to a half-space and their range of distance
to the origin, and the point at a given radius on a segment.
"""

from __future__ import annotations

import numpy as np

__all__ = ["EDGES", "axis_range", "ball_range", "clip", "closest_on_triangles", "cross2",
           "cross3", "dot", "inset", "level_segment", "radius_point"]

#: The edges of a triangle, ``(i, j)`` for the edge ``T[i] -> T[j]``.
EDGES = ((0, 1), (1, 2), (2, 0))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products along the last axis."""
    return np.einsum("...i,...i->...", a, b)


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2D cross products (the z component) along the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def inset(T: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles ``(n, 3, 3)`` moved inwards by ``d`` in their planes (the
    homothety about the incentre), and whether anything is left (inradius
    above ``d``)."""
    la = np.linalg.norm(T[:, 2] - T[:, 1], axis=1)      # side opposite each corner
    lb = np.linalg.norm(T[:, 0] - T[:, 2], axis=1)
    lc = np.linalg.norm(T[:, 1] - T[:, 0], axis=1)
    per = la + lb + lc
    inc = (la[:, None] * T[:, 0] + lb[:, None] * T[:, 1] + lc[:, None] * T[:, 2]) / per[:, None]
    area2 = np.linalg.norm(cross3(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    rin = area2 / per
    ok = rin > d
    s = np.where(ok, 1.0 - d / np.where(ok, rin, 1.0), 0.0)
    return inc[:, None] + s[:, None, None] * (T - inc[:, None]), ok


def closest_on_triangles(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Closest points ``(n, 3)`` of triangles ``(n, 3, 3)`` to points ``(n, 3)``
    (Ericson's Voronoi-region form, branch-free)."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = vb / den
        w = vc / den
        out = a + v[:, None] * ab + w[:, None] * ac                 # face region
        # edge regions
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    out = np.where(on_bc[:, None], b + t_bc[:, None] * (c - b), out)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    out = np.where(on_ac[:, None], a + t_ac[:, None] * ac, out)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    out = np.where(on_ab[:, None], a + t_ab[:, None] * ab, out)
    # vertex regions
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    return np.where(np.isfinite(out), out, a)


def level_segment(T: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                           np.ndarray]:
    """Where the linear function with vertex values ``f (n, 3)`` is zero on the
    boundary of triangles ``T (n, 3, d)``: the segment's ends ``A, B (n, d)``
    (the first and last zero walking round the triangle: zero vertices and
    sign changes on edges), whether there is one, and whether it runs along
    an edge (two zero vertices)."""
    cand, ok = [], []
    for i, j in EDGES:
        cand.append(T[:, i])
        ok.append(f[:, i] == 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = f[:, i] / (f[:, i] - f[:, j])
        ch = np.sign(f[:, i]) * np.sign(f[:, j]) < 0
        t = np.where(ch, t, 0.0)
        cand.append(T[:, i] + t[:, None] * (T[:, j] - T[:, i]))
        ok.append(ch)
    C = np.stack(cand, axis=1)                  # (n, 6, d)
    M = np.stack(ok, axis=1)
    any_ = M.any(axis=1)
    first = np.argmax(M, axis=1)
    last = M.shape[1] - 1 - np.argmax(M[:, ::-1], axis=1)
    idx = np.arange(len(T))
    along = (f == 0).sum(axis=1) == 2
    return C[idx, first], C[idx, last], any_, along


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products along the last axis (np.cross without its axis shuffles)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def axis_range(T: np.ndarray, z0, z1
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The exact range ``[dmin, dmax]`` of the distance to the z axis over
    triangles ``T (n, 3, 3)`` (axis frame) clipped to ``z0 <= z <= z1``
    (floats, or one slab per triangle ``(n,)``), with
    points attaining both (inf / -inf and NaN where the clip is empty).

    ``dmax`` is at a vertex of the clipped polygon (a convex function): a
    vertex in the slab or an edge's crossing of a slab plane. ``dmin`` is 0
    where the axis pierces the clipped triangle, else on its boundary: the
    edges restricted to the slab and the segments where the slab planes cut
    the triangle, each a quadratic in its parameter."""
    n = len(T)
    idx = np.arange(n)
    z0 = np.broadcast_to(np.asarray(z0, float), (n,))[:, None]
    z1 = np.broadcast_to(np.asarray(z1, float), (n,))[:, None]
    Tb = T[:, [1, 2, 0]]                                     # edge k: T[k] -> T[k+1]
    E = Tb - T
    zc = np.stack([z0, z1], axis=1)                          # (n, 2, 1)
    fa = T[:, None, :, 2] - zc                               # (n, 2, 3)
    fb = Tb[:, None, :, 2] - zc
    ch = np.sign(fa) * np.sign(fb) < 0
    inside = (T[..., 2] >= z0) & (T[..., 2] <= z1)
    rv = np.hypot(T[..., 0], T[..., 1])
    a, d = T, E
    lo_c = hi_c = None
    if ch.any():
        # a slab plane cuts some triangle: the crossings are vertices of the
        # clipped polygon, and the cuts are boundary segments of it
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ch, fa / (fa - fb), 0.0)
        X = T[:, None] + t[..., None] * E[:, None]           # (n, 2, 3, 3) crossings
        C = np.concatenate([T, X.reshape(n, 6, 3)], axis=1)  # (n, 9, 3)
        M = np.concatenate([inside, ch.reshape(n, 6)], axis=1)
        rad = np.where(M, np.hypot(C[..., 0], C[..., 1]), -np.inf)
        # the cuts: first and last zero walking round the triangle
        # (v0, e0, v1, e1, v2, e2)
        V = np.broadcast_to(T[:, None], X.shape)
        Cc = np.stack([V, X], axis=3).reshape(n, 2, 6, 3)
        Mc = np.stack([fa == 0, ch], axis=3).reshape(n, 2, 6)
        first = np.argmax(Mc, axis=2)
        last = 5 - np.argmax(Mc[..., ::-1], axis=2)
        i2 = idx[:, None], np.arange(2)[None]
        capa, capb = Cc[(*i2, first)], Cc[(*i2, last)]       # (n, 2, 3)
        a = np.concatenate([T, capa], axis=1)                # (n, 5, 3)
        d = np.concatenate([E, capb - capa], axis=1)
        has = Mc.any(axis=2)
        lo_c, hi_c = np.where(has, 0.0, 1.0), np.where(has, 1.0, 0.0)   # a cut lies in its plane
    else:
        C, M, rad = T, inside, np.where(inside, rv, -np.inf)
    k = np.argmax(rad, axis=1)
    dmax = rad[idx, k]
    pmax = np.where(M.any(axis=1)[:, None], C[idx, k], np.nan)
    # the least distance on the boundary segments, each restricted to the slab
    E3 = a[:, :3, 2], d[:, :3, 2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ta, tb = (z0 - E3[0]) / E3[1], (z1 - E3[0]) / E3[1]
    flat = E3[1] == 0
    ins = inside                                             # an edge's start vertex
    lo = np.where(flat, np.where(ins, 0.0, 1.0), np.maximum(np.minimum(ta, tb), 0.0))
    hi = np.where(flat, np.where(ins, 1.0, 0.0), np.minimum(np.maximum(ta, tb), 1.0))
    if lo_c is not None:
        lo, hi = np.concatenate([lo, lo_c], axis=1), np.concatenate([hi, hi_c], axis=1)
    pa, pd = a[..., :2], d[..., :2]
    dd = dot(pd, pd)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(dd > 0, -dot(pa, pd) / dd, 0.0)
    ts = np.clip(ts, lo, hi)
    P = a + ts[..., None] * d
    rho = np.where(lo <= hi, np.hypot(P[..., 0], P[..., 1]), np.inf)
    k = np.argmin(rho, axis=1)
    dmin = rho[idx, k]
    pmin = np.where(np.isfinite(dmin)[:, None], P[idx, k], np.nan)
    # the axis piercing the triangle inside the slab: only where the axis
    # meets the triangle's bounding circle about its centroid
    g = T.mean(axis=1)
    reach2 = ((T[..., :2] - g[:, None, :2]) ** 2).sum(axis=2).max(axis=1)
    j = np.flatnonzero(g[:, 0] ** 2 + g[:, 1] ** 2 <= reach2)
    if len(j):
        Tj, Ej = T[j], E[j]
        N = cross3(Ej[:, 0], -Ej[:, 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            zp = dot(Tj[:, 0], N) / N[:, 2]
        fin = np.isfinite(zp)
        x = np.zeros((len(j), 3))
        x[:, 2] = np.where(fin, zp, 0.0)
        sides = dot(cross3(Ej, x[:, None] - Tj), N[:, None])    # (j, 3)
        pierce = (fin & (zp >= z0[j, 0]) & (zp <= z1[j, 0])
                  & ((sides >= 0).all(axis=1) | (sides <= 0).all(axis=1)))
        j = j[pierce]
        dmin[j] = 0.0
        pmin[j] = x[pierce]
    return dmin, dmax, pmin, pmax


def radius_point(plo: np.ndarray, phi: np.ndarray, a: np.ndarray, b: np.ndarray,
                  r: float) -> np.ndarray:
    """A point at radial distance ``r`` on each segment ``plo -> phi``, whose
    radial vectors (to the axis or the centre; affine along the segment) are
    ``a`` and ``b``: the root of ``|a + t (b - a)|^2 = r^2`` where
    ``|a| <= r <= |b|``, the end nearer ``r`` otherwise."""
    d = b - a
    qa = dot(d, d)
    qb = dot(a, d)
    f0, f1 = dot(a, a) - r * r, dot(b, b) - r * r
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-qb + np.sqrt(np.maximum(qb * qb - qa * f0, 0.0))) / qa
    t = np.clip(np.where(np.isfinite(t), t, 0.0), 0.0, 1.0)
    x = plo + t[:, None] * (phi - plo)
    x = np.where((f0 >= 0)[:, None], plo, x)
    return np.where((f1 <= 0)[:, None], phi, x)


def clip(T: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex polygons ``(n, k, 3)`` (triangles, or the output of this
    function) clipped to ``f >= 0`` (``f (n, k)`` the vertex values of an
    affine function): the polygons ``(n, k + 1, 3)`` in order, padded by
    repeating their last vertex (so every closing edge is right), and
    whether anything is left."""
    n, k = f.shape
    nxt = np.roll(np.arange(k), -1)
    Tb, fb = T[:, nxt], f[:, nxt]
    ch = np.sign(f) * np.sign(fb) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ch, f / (f - fb), 0.0)
    X = T + t[..., None] * (Tb - T)
    C = np.stack([T, X], axis=2).reshape(n, 2 * k, T.shape[2])   # v0, e0, v1, e1, ...
    M = np.stack([f >= 0, ch], axis=2).reshape(n, 2 * k)
    order = np.argsort(~M, axis=1, kind="stable")[:, :k + 1]      # the kept ones, in order
    count = M.sum(axis=1)
    last = np.maximum(np.minimum(count, k + 1) - 1, 0)
    order = np.where(np.arange(k + 1)[None] < count[:, None], order,
                     np.take_along_axis(order, last[:, None], axis=1))
    return np.take_along_axis(C, order[..., None], axis=1), count > 0


def ball_range(Q: np.ndarray, ok: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The range ``[dmin, dmax]`` of the distance to the origin over convex
    polygons ``Q (n, 4, 3)`` (padded as :func:`clip` gives them), with the
    points attaining it: ``dmax`` at a vertex; ``dmin`` at the origin's foot
    in the polygon's plane when it falls inside (the two fan triangles), else
    on a boundary edge (each a clamped projection: no degenerate case)."""
    n = len(Q)
    idx = np.arange(n)
    dv = (Q * Q).sum(axis=2)
    k = np.argmax(dv, axis=1)
    dmax, pmax = np.sqrt(dv[idx, k]), Q[idx, k]
    a, d = Q, Q[:, [1, 2, 3, 0]] - Q
    dd = (d * d).sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.where(dd > 0, -(a * d).sum(axis=2) / dd, 0.0), 0.0, 1.0)
    P = a + t[..., None] * d
    dp = (P * P).sum(axis=2)
    k = np.argmin(dp, axis=1)
    dmin2, pmin = dp[idx, k], P[idx, k]
    for i, j in ((1, 2), (2, 3)):
        A, B, C = Q[:, 0], Q[:, i], Q[:, j]
        N = cross3(B - A, C - A)
        nn = (N * N).sum(axis=1)
        good = nn > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            foot = N * ((A * N).sum(axis=1) / np.where(good, nn, 1.0))[:, None]
        s = [(cross3(Y - X, foot - X) * N).sum(axis=1) for X, Y in ((A, B), (B, C), (C, A))]
        inside = good & (s[0] >= 0) & (s[1] >= 0) & (s[2] >= 0)
        f2 = (foot * foot).sum(axis=1)
        better = inside & (f2 < dmin2)
        dmin2 = np.where(better, f2, dmin2)
        pmin = np.where(better[:, None], foot, pmin)
    dmin = np.where(ok, np.sqrt(dmin2), np.inf)
    return dmin, np.where(ok, dmax, -np.inf), pmin, pmax
