"""Exact planar kernels of the plane–plane algorithm.

Boundary curves of the (u, v) plane (:class:`~entities.edges.Edges`: straight
pieces and circular arcs) against a 2D line (:func:`line_crossings`) and
against each other (:func:`curve_crossings_2d`), in closed form: no
polygonal approximation of arcs, the circle–line equation solved by the
half-angle substitution (stable for flat arcs), circle–circle restricted to
both spans and polished on the cancellation-free arc form.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from cadlink.entities import TOL, Edges
from cadlink.entities.edges import arc_point, norm_sweep, perp
from cadlink.entities.surface import TWO_PI

__all__ = ["as_edges", "curve_crossings_2d", "line_crossings"]


def as_edges(curves: Edges | Iterable) -> Edges:
    """``curves`` as one :class:`~entities.edges.Edges`: itself, or the
    ``edges`` of each curve of a sequence (e.g. :class:`detector.boundary_curves.BoundaryCurve`).

    Lines and arcs only: NURBS curve edges (``Edges.curve``) raise, as their
    arrays hold only the chord — callers decline such regions first."""
    out = curves if isinstance(curves, Edges) else Edges.concat(c.edges for c in curves)
    if out.has_curves:
        raise ValueError("the planar kernels take lines and arcs only (a NURBS curve edge's "
                         "chord is not the curve): decline the region first")
    return out


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _arc_roots_on_line(tb: Edges, idx: np.ndarray, q: np.ndarray, n: np.ndarray,
                       tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Sweep angles where arcs ``idx`` meet the lines ``n . x = n . q``.

    ``q, n`` are ``(k, 2)`` (one line per arc, ``n`` unit normals). Solves
    ``g(φ) = g0 + (cos φ - 1) α + sin φ β = 0`` with ``α = n.w``,
    ``β = n.Jw``, ``g0 = n.(A - q)`` by the half-angle substitution
    ``t = tan(φ/2)``: ``(g0 - 2α) t² + 2β t + g0 = 0``, stable for flat arcs.
    A line within ``tol`` of tangency (``|g|`` at an extreme of the circle
    along ``n`` at most ``tol``, on the arc) gives the single tangent point.

    Returns
    -------
    arc_index : (j,) ndarray
        Positions into ``idx`` of each root.
    phi : (j,) ndarray
        Sweep angles in the arc's sense, clamped into ``[0, θ]``.
    """
    A = tb.a[idx]
    w = tb.w[idx]
    th = tb.theta[idx]
    r = tb.radius[idx]
    g0 = np.einsum("ij,ij->i", n, A - q)
    al = np.einsum("ij,ij->i", n, w)
    be = np.einsum("ij,ij->i", n, perp(w))
    eps = tol / r                         # angle slack of a distance tol

    def on_arc(phi):
        pn = norm_sweep(phi, th)
        inside = np.abs(pn) <= np.abs(th) + eps
        wrap = np.abs(pn) >= TWO_PI - eps   # just before the start
        pn = np.where(wrap, 0.0, pn)
        pn = np.where(np.abs(pn) > np.abs(th), th, pn)
        return inside | wrap, pn

    out_i, out_phi = [], []
    # tangency: the circle's extremes along n, phi* = atan2(be, al) (+ pi)
    ps = np.arctan2(be, al)
    tangent = np.zeros(len(idx), dtype=bool)
    for extra in (0.0, np.pi):
        phis = ps + extra
        gs = g0 + al * (-2.0 * np.sin(0.5 * phis) ** 2) + be * np.sin(phis)
        ok, pn = on_arc(phis)
        hit = ok & (np.abs(gs) <= tol) & ~tangent
        tangent |= hit
        out_i.append(np.flatnonzero(hit))
        out_phi.append(pn[hit])
    # transversal roots of the quadratic
    qa, qb, qc = g0 - 2.0 * al, 2.0 * be, g0
    disc = qb * qb - 4.0 * qa * qc
    real = (disc >= 0) & ~tangent
    sq = np.sqrt(np.where(real, disc, 0.0))
    qq = -0.5 * (qb + np.where(qb >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(qa != 0, qq / qa, np.inf)          # t = inf is phi = pi
        r2 = np.where(qq != 0, qc / qq, 0.0)
    for tr in (r1, r2):
        phi = 2.0 * np.arctan(tr)
        ok, pn = on_arc(phi)
        hit = real & ok & np.isfinite(phi)
        out_i.append(np.flatnonzero(hit))
        out_phi.append(pn[hit])
    # one root twice when the quadratic degenerates (qq = 0 with qc = 0)
    ii = np.concatenate(out_i)
    pp = np.concatenate(out_phi)
    if len(ii):
        order = np.lexsort((pp, ii))
        ii, pp = ii[order], pp[order]
        dup = np.zeros(len(ii), dtype=bool)
        dup[1:] = (ii[1:] == ii[:-1]) & (np.abs(pp[1:] - pp[:-1]) * r[ii[1:]] <= tol)
        ii, pp = ii[~dup], pp[~dup]
    return ii, pp


def line_crossings(curves, q, d, tol: float = TOL.param
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact intersections of boundary curves with the 2D line ``q + λ d``.

    Straight pieces by their signed distances to the line, arcs by the
    circle–line equation restricted to the arc's angular span (no polygonal
    approximation; see :func:`_arc_roots_on_line`).

    Parameters
    ----------
    curves : Edges, or a sequence of curves with ``edges``
    q : (2,) array_like
        A point of the line.
    d : (2,) array_like
        Its direction (normalized here).
    tol : float
        Distance below which a point is on the line: an end within ``tol``
        is a crossing, a straight piece with both ends within ``tol`` lies on
        the line (both ends are returned), an arc within ``tol`` of tangency
        touches it once.

    Returns
    -------
    index : (k,) ndarray of int
        Which curve.
    tau : (k,) ndarray
        Curve parameters in ``[0, 1]``.
    lam : (k,) ndarray
        Line parameters ``λ`` (distance along ``d`` from ``q``).
    """
    tb = as_edges(curves)
    q = np.asarray(q, dtype=float).reshape(2)
    d = np.asarray(d, dtype=float).reshape(2)
    d = d / np.hypot(d[0], d[1])
    n = perp(d)
    idx_out, tau_out = [], []
    # straight pieces ------------------------------------------------------
    li = np.flatnonzero(~tb.is_arc)
    if len(li):
        fa = (tb.a[li] - q) @ n
        fb = (tb.b[li] - q) @ n
        on_a, on_b = np.abs(fa) <= tol, np.abs(fb) <= tol
        # an end on the line is a crossing; a piece with both ends on it lies on it
        idx_out += [li[on_a], li[on_b]]
        tau_out += [np.zeros(int(on_a.sum())), np.ones(int(on_b.sum()))]
        cross = ~on_a & ~on_b & ((fa < 0) != (fb < 0))
        t = fa[cross] / (fa[cross] - fb[cross])
        idx_out.append(li[cross])
        tau_out.append(t)
    # arcs ------------------------------------------------------------------
    ai = np.flatnonzero(tb.is_arc)
    if len(ai):
        k = len(ai)
        j, phi = _arc_roots_on_line(tb, ai, np.broadcast_to(q, (k, 2)),
                                    np.broadcast_to(n, (k, 2)), tol)
        idx_out.append(ai[j])
        tau_out.append(np.clip(phi / tb.theta[ai[j]], 0.0, 1.0))
    if not idx_out:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    idx = np.concatenate(idx_out).astype(np.int64)
    tau = np.concatenate(tau_out)
    pts = tb.points(idx, tau)
    lam = (pts - q) @ d
    order = np.argsort(lam, kind="stable")
    return idx[order], tau[order], lam[order]


def curve_crossings_2d(curves_a, curves_b, tol: float = TOL.param) -> dict[str, np.ndarray]:
    """All intersections of two sets of planar boundary curves.

    Segment–segment and segment–arc pairs by the line kernel of
    :func:`line_crossings` restricted to the segment; arc–arc pairs by the
    circle–circle equation restricted to both spans, polished by Newton on
    the cancellation-free arc form. Tangent and collinear contacts are
    included (a collinear overlap gives its end points).

    Parameters
    ----------
    curves_a, curves_b : Edges, or a sequence of curves with ``edges``
    tol : float
        Distance tolerance.

    Returns
    -------
    dict
        ``points (k, 2)``, ``ia``, ``ib`` (curve indices, ``(k,)``),
        ``tau_a``, ``tau_b`` (curve parameters), ``ta``, ``tb`` (unit
        tangents ``(k, 2)`` of each curve there).
    """
    A, B = as_edges(curves_a), as_edges(curves_b)
    res: dict[str, list[np.ndarray]] = {k: [] for k in ("ia", "ib", "tau_a", "tau_b")}

    def add(ia, ib, ta, tb_):
        res["ia"].append(np.asarray(ia, dtype=np.int64))
        res["ib"].append(np.asarray(ib, dtype=np.int64))
        res["tau_a"].append(np.asarray(ta, dtype=float))
        res["tau_b"].append(np.asarray(tb_, dtype=float))

    # every curve of one set against each straight piece of the other: its
    # crossings with the piece's line, kept where they fall on the piece
    # (transversal segment pairs are found twice; collinear overlaps give the
    # ends of each piece that lie on the other)
    for first, second, swap in ((A, B, False), (B, A, True)):
        for j in np.flatnonzero(~second.is_arc):
            a, b = second.a[j], second.b[j]
            length = float(np.hypot(*(b - a)))
            idx, tau, lam = line_crossings(first, a, (b - a) / length, tol)
            keep = (lam >= -tol) & (lam <= length + tol)
            idx, tau, lam = idx[keep], tau[keep], lam[keep]
            tj = np.clip(lam / length, 0.0, 1.0)
            if swap:
                add(np.full(len(idx), j), idx, tj, tau)
            else:
                add(idx, np.full(len(idx), j), tau, tj)
    # arc–arc ----------------------------------------------------------------
    ia_arc, ib_arc = np.flatnonzero(A.is_arc), np.flatnonzero(B.is_arc)
    if len(ia_arc) and len(ib_arc):
        ii, jj = np.meshgrid(ia_arc, ib_arc, indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        ca, cb = A.center[ii], B.center[jj]
        ra, rb = A.radius[ii], B.radius[jj]
        dv = cb - ca
        dd = np.hypot(dv[:, 0], dv[:, 1])
        ok = (dd <= ra + rb + tol) & (dd >= np.abs(ra - rb) - tol) & (dd > 0)
        ii, jj, ca, ra, rb, dv, dd = ii[ok], jj[ok], ca[ok], ra[ok], rb[ok], dv[ok], dd[ok]
        x = (dd * dd + ra * ra - rb * rb) / (2.0 * dd)
        hh = np.sqrt(np.maximum(ra * ra - x * x, 0.0))
        tangent = hh <= tol
        u = dv / dd[:, None]
        cand_i, cand_j, cand_p = [], [], []
        for sgn in (1.0, -1.0):
            keep = ~tangent if sgn < 0 else np.ones(len(ii), bool)
            p = ca + x[:, None] * u + sgn * hh[:, None] * perp(u)
            cand_i.append(ii[keep])
            cand_j.append(jj[keep])
            cand_p.append(p[keep])
        ii, jj, P = np.concatenate(cand_i), np.concatenate(cand_j), np.concatenate(cand_p)
        phi_a = _angle_on(A, ii, P)
        phi_b = _angle_on(B, jj, P)
        # polish both sweep angles (2x2 Newton on p_a(φa) = p_b(φb))
        for _ in range(2):
            pa = arc_point(A.a[ii], A.w[ii], A.center[ii], phi_a)
            pb = arc_point(B.a[jj], B.w[jj], B.center[jj], phi_b)
            ja = np.cos(phi_a)[:, None] * perp(A.w[ii]) - np.sin(phi_a)[:, None] * A.w[ii]
            jb = np.cos(phi_b)[:, None] * perp(B.w[jj]) - np.sin(phi_b)[:, None] * B.w[jj]
            det = _cross2(ja, -jb)
            good = np.abs(det) > 1e-12 * np.hypot(*ja.T) * np.hypot(*jb.T)
            f = pa - pb
            with np.errstate(divide="ignore", invalid="ignore"):
                da = _cross2(f, -jb) / det
                db = _cross2(ja, f) / det
            phi_a = np.where(good, phi_a - da, phi_a)
            phi_b = np.where(good, phi_b - db, phi_b)
        ea = tol / A.radius[ii]
        eb = tol / B.radius[jj]
        oka, pa_ = _clamp_span(phi_a, A.theta[ii], ea)
        okb, pb_ = _clamp_span(phi_b, B.theta[jj], eb)
        keep = oka & okb
        add(ii[keep], jj[keep], pa_[keep] / A.theta[ii][keep], pb_[keep] / B.theta[jj][keep])
    ia = np.concatenate(res["ia"]) if res["ia"] else np.zeros(0, np.int64)
    ib = np.concatenate(res["ib"]) if res["ib"] else np.zeros(0, np.int64)
    ta = np.concatenate(res["tau_a"]) if res["tau_a"] else np.zeros(0)
    tbb = np.concatenate(res["tau_b"]) if res["tau_b"] else np.zeros(0)
    pts = A.points(ia, ta) if len(ia) else np.zeros((0, 2))
    return {"points": pts, "ia": ia, "ib": ib, "tau_a": ta, "tau_b": tbb,
            "ta": A.tangents(ia, ta) if len(ia) else np.zeros((0, 2)),
            "tb": B.tangents(ib, tbb) if len(ib) else np.zeros((0, 2))}


def _angle_on(tb: Edges, idx: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Sweep angle (in the arc's sense) of points ``p`` seen from arcs' centres."""
    w = tb.w[idx]
    rel = p - tb.center[idx]
    phi = np.arctan2(_cross2(w, rel), np.einsum("ij,ij->i", w, rel))
    return norm_sweep(phi, tb.theta[idx])


def _clamp_span(phi, theta, eps) -> tuple[np.ndarray, np.ndarray]:
    pn = norm_sweep(phi, theta)
    inside = np.abs(pn) <= np.abs(theta) + eps
    wrap = np.abs(pn) >= TWO_PI - eps
    pn = np.where(wrap, 0.0, pn)
    pn = np.where(np.abs(pn) > np.abs(theta), theta, pn)
    return inside | wrap, pn


