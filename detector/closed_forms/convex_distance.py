"""Closed-form distances of convex primitives, vectorized over poses.

A sphere is a point swept by a ball, a capsule a segment swept by a ball:
the distance of two such solids, or of one and a box, is the distance of
their *cores* (points, segments, the box) less the radii, and the closest
points are the cores' closest points moved by the radii towards each other.
The cores' distances have closed forms, here for ``n`` pose pairs at once
(rows of arrays, world coordinates):

- point to segment: the clamped projection;
- segment to segment: the clamped solution of the 2 x 2 normal equations
  (Ericson, Real-Time Collision Detection, 5.1.9), parallel ones included;
- point to box: the clamped point in the box frame;
- segment to box: the squared distance of ``p0 + t d`` to the box is a
  convex piecewise quadratic in ``t``, with breaks where the segment crosses
  a face plane; each of the (at most 7) pieces' minimizer is clamped to its
  interval and the least value taken (exact, no iteration).

A capped cylinder lies inside the capsule of its axis segment and radius,
so the capsule's distance is a lower bound; when the capsule's witness point
lies on the cylinder's side (the core point inside the axis segment, or the
direction to the other solid across the axis) it is also attained by a point
of the cylinder, and the two distances are equal. :func:`core_distances`
flags the rows where that holds; the others go to GJK.
"""

from __future__ import annotations

import numpy as np

__all__ = ["core_distances", "point_box", "point_segment", "segment_box", "segment_segment"]


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, y)


def point_segment(p: np.ndarray, a0: np.ndarray, a1: np.ndarray):
    """Closest points of segments ``a0 a1 (n, 3)`` to points ``p (n, 3)``:
    ``(t, q)`` with ``q = a0 + t (a1 - a0)``, ``t in [0, 1]``."""
    d = a1 - a0
    dd = _dot(d, d)
    t = np.clip(_dot(p - a0, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    t = np.where(dd > 0, t, 0.0)
    return t, a0 + t[:, None] * d


def segment_segment(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray):
    """Closest points of segment pairs ``p0 p1`` and ``q0 q1`` (rows):
    ``(s, t, x, y)`` with ``x = p0 + s (p1 - p0)``, ``y = q0 + t (q1 - q0)``."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    den = a * e - b * b
    safe_a = np.where(a > 0, a, 1.0)
    safe_e = np.where(e > 0, e, 1.0)
    # s on the infinite lines (0 when parallel: any s is as good), clamped
    s = np.where(den > 1e-14 * a * e, np.clip((b * f - c * e) / np.where(den > 0, den, 1.0),
                                                0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    # t outside [0, 1]: clamp it and recompute s for it
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0),
                 np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments (points)
    s = np.where(a > 0, s, 0.0)
    t = np.where(e > 0, np.where(a > 0, t, np.clip(f / safe_e, 0.0, 1.0)), 0.0)
    s = np.where((e <= 0) & (a > 0), np.clip(-c / safe_a, 0.0, 1.0), s)
    return s, t, p0 + s[:, None] * d1, q0 + t[:, None] * d2


def point_box(p: np.ndarray, R: np.ndarray, c: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The points of boxes (rotations ``R (n, 3, 3)``, centres ``c (n, 3)``,
    half-extents ``half (3,)``) nearest to points ``p (n, 3)``."""
    local = np.einsum("nji,nj->ni", R, p - c)
    return np.einsum("nij,nj->ni", R, np.clip(local, -half, half)) + c


def segment_box(p0: np.ndarray, p1: np.ndarray, R: np.ndarray, c: np.ndarray,
                half: np.ndarray):
    """Closest points of segments ``p0 p1`` and boxes (as :func:`point_box`):
    ``(t, x, y)`` with ``x = p0 + t (p1 - p0)`` on the segment, ``y`` on the
    box (exact minimization of the piecewise quadratic, see the module docs)."""
    a = np.einsum("nji,nj->ni", R, p0 - c)                  # box frame
    d = np.einsum("nji,nj->ni", R, p1 - p0)
    n = len(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        cuts = np.concatenate([(half - a) / d, (-half - a) / d], axis=1)   # (n, 6)
    cuts = np.where(np.isfinite(cuts), np.clip(cuts, 0.0, 1.0), 0.0)
    br = np.sort(np.concatenate([np.zeros((n, 1)), cuts, np.ones((n, 1))], axis=1), axis=1)
    t0, t1 = br[:, :-1], br[:, 1:]                              # (n, 7) pieces
    mid = 0.5 * (t0 + t1)
    x = a[:, None, :] + mid[..., None] * d[:, None, :]          # (n, 7, 3)
    target = np.where(x > half, half, np.where(x < -half, -half, np.nan))
    out = ~np.isnan(target)
    dd = np.where(out, d[:, None, :], 0.0)
    off = np.where(out, a[:, None, :] - np.nan_to_num(target), 0.0)
    num, den = -np.sum(dd * off, axis=2), np.sum(dd * dd, axis=2)
    ts = np.where(den > 0, num / np.where(den > 0, den, 1.0), t0)
    ts = np.clip(ts, t0, t1)
    q = a[:, None, :] + ts[..., None] * d[:, None, :]
    g = q - np.clip(q, -half, half)
    k = np.argmin(np.sum(g * g, axis=2), axis=1)
    t = ts[np.arange(n), k]
    x = p0 + t[:, None] * (p1 - p0)
    return t, x, point_box(x, R, c, half)


def core_distances(kind_a: str, Ra: np.ndarray, ta: np.ndarray, pa: dict,
                   kind_b: str, Rb: np.ndarray, tb: np.ndarray, pb: dict):
    """Closed-form distances of ``n`` pose pairs of two convex primitives of
    kinds ``"sphere"``, ``"capsule"``, ``"cylinder"`` or ``"box"`` (at most
    one box; world rotations ``R (n, 3, 3)`` and centres ``t (n, 3)``;
    parameters ``radius``, ``half`` (half-height or box half-extents),
    ``axis`` (unit, in the solid frame)).

    Returns ``(d, xa, xb, ok)``: the distances (negative: the cores are
    closer than the radii), the witness points on a and b, and the rows
    where the form is exact (always, except for cylinders whose capsule
    witness falls off the side, or cores closer than the radii)."""
    n = len(ta)

    def core(kind, R, t, p):
        if kind == "sphere":
            return "point", t, t, float(p["radius"])
        if kind == "box":
            return "box", None, None, 0.0
        h = float(p["half"]) * (R @ np.asarray(p["axis"], float))
        return "segment", t - h, t + h, float(p["radius"])

    ca, a0, a1, ra = core(kind_a, Ra, ta, pa)
    cb, b0, b1, rb = core(kind_b, Rb, tb, pb)
    sa = sb = np.full(n, 0.5)
    if ca == "box" and cb == "box":
        raise ValueError("two boxes have no closed form here (GJK ends exactly on them)")
    if ca == "box":
        sb, xb, xa = segment_box(b0, b1, Ra, ta, np.asarray(pa["half"], float)) \
            if cb == "segment" else (sb, b0, point_box(b0, Ra, ta, np.asarray(pa["half"], float)))
    elif cb == "box":
        sa, xa, xb = segment_box(a0, a1, Rb, tb, np.asarray(pb["half"], float)) \
            if ca == "segment" else (sa, a0, point_box(a0, Rb, tb, np.asarray(pb["half"], float)))
    elif ca == "point" and cb == "point":
        xa, xb = a0, b0
    elif ca == "point":
        sb, xb = point_segment(a0, b0, b1)
        xa = a0
    elif cb == "point":
        sa, xa = point_segment(b0, a0, a1)
        xb = b0
    else:
        sa, sb, xa, xb = segment_segment(a0, a1, b0, b1)
    g = xb - xa
    dc = np.sqrt(_dot(g, g))
    u = g / np.where(dc > 0, dc, 1.0)[:, None]
    ok = dc > ra + rb
    for kind, s, R, p in ((kind_a, sa, Ra, pa), (kind_b, sb, Rb, pb)):
        if kind == "cylinder":
            axis = R @ np.asarray(p["axis"], float)
            inside = (s > 1e-12) & (s < 1.0 - 1e-12)
            ok &= inside | (np.abs(_dot(u, axis)) <= 1e-14)
    return dc - ra - rb, xa + ra * u, xb - rb * u, ok
