"""Regions of the (u, v) parameter plane: ranges, loops and the indicator.

An entity is a surface restricted to a :class:`Region` of its parameter
plane (paper Sec. 2). A region is given by box constraints
``u_min <= u <= u_max``, ``v_min <= v <= v_max`` (Eq. 6, Type I), by closed
boundary loops (:class:`Loop`) of straight and circular-arc edges (Type II),
or by both, in which case it is their intersection. Across loops the rule is
even-odd: a point is in the region when it is inside an odd number of loops,
i.e. when the *total* winding number of all loops about it is odd — so the
orientation of each loop does not matter, a loop inside a loop is a hole and
a third loop inside the hole is an island.

Loops (bulge form)
------------------
A loop is ``k`` vertices ``p_0 .. p_{k-1}`` and ``k`` bulges; edge ``i``
runs from ``p_i`` to ``p_{(i+1) % k}``. ``bulge[i] = tan(theta / 4)`` with
``theta`` the included angle of the arc, positive counter-clockwise; 0 is a
straight edge. For the edge ``A -> B`` with bulge ``b``, chord ``d = B - A``
of length ``c`` and right unit normal ``n = (d_y, -d_x) / c``::

    theta  = 4 atan(b)                          (signed sweep, CCW > 0)
    radius = c (1 + b^2) / (4 |b|)
    mid    = (A + B) / 2 + (b c / 2) n          (the arc's midpoint)
    center = (A + B) / 2 + (c (b^2 - 1) / (4 b)) n

so a positive bulge bows the arc to the right of ``A -> B`` (e.g.
``A = (1, 0)``, ``B = (-1, 0)``, ``b = 1`` is the upper unit semicircle
through ``(0, 1)``). Bulges of magnitude ``<= TOL.zero`` are straight edges
(their sagitta ``|b| c / 2`` is far below any boundary band).

Curve edges (nurbs form)
------------------------
An edge may instead be a 2-D :class:`~entities.nurbs.NurbsCurve`
(``Loop(points, bulges, curves)``, ``curves[i]`` the edge ``p_i -> p_{i+1}``,
traversed over its whole domain; its ends must be those vertices to
``CURVE_END_TOL`` of the loop's size and its bulge 0; one vertex with one
closed curve edge is a loop). Such an edge is exact everywhere: its
winding-number share is the share of its chord plus that of the closed path
(curve, chord back), found by subdividing the curve level by level against
its pieces' rational Bezier nets — a point farther from a piece's chord than
the net's deviation ``delta`` is outside that closed path, and halving a
piece adds the exact crossing count of one triangle — vectorized over all
(point, piece) pairs; never a fixed polyline. The band (a point *on* the
boundary) holds every point within ``tol`` of the curve and none farther
than ``1.5 tol`` (near a vertex that its curve's end misses by ``g``,
allowed up to ``CURVE_END_TOL`` of the size, none farther than about
``tol + 4 g``); :func:`boundary_distance` is within ``TOL.param / 2``
above the exact distance (branch and bound on the same bounds).

Point-in-boundary indicator (paper Sec. 3.1.1)
----------------------------------------------
:func:`winding_number` computes the winding number ζ of Eq. 9–10 exactly for
arc edges, either by the paper's angle sum (Eq. 15, ``method="angle"``) or,
without trigonometry, by signed crossings of a horizontal ray
(``method="crossing"``, the default). An arc contributes its chord's share
plus ``sign(b)`` when the point lies in the circular segment between chord
and arc. :func:`in_sector` is the sector test of Eq. 16–17,
:func:`combined_indicator` the product Π of Eq. 11–14 and
:func:`sine_substitution` the change of variable of Eq. 7.

Boundary convention
-------------------
The winding number of a point *on* a boundary is undefined, so every
classification tests a boundary band first. A point within ``tol``
(default ``TOL.param``) of a constraint's boundary — any loop edge, or a
side of the range rectangle — is *on* that boundary:

* ``Region.contains(uv, boundary="closed")`` counts boundary points as
  inside: use it for **positive** entities (material includes its edges);
* ``Region.contains(uv, boundary="open")`` counts them as outside: use it for
  **negative** entities (holes), so that in Π = ∏ ζ_k ∏ (1 − ζ_l) every
  boundary is material and a peg exactly filling a hole touches its edge.

Precisely, the closed region is the set of points that lie in, or within
``tol`` of, every constraint (the ranges and the loops' even-odd set); the
open region is the set of points inside every constraint by more than
``tol``. Away from the bands, loops decide by winding parity and ranges by
``lo <= u <= hi``. Every loop edge counts as boundary, even one that the
even-odd rule makes interior (two loops sharing an edge).

Loop validation errors name the scene-contract parameters ``"loops:points"``,
``"loops:counts"``, ``"loops:bulges"``, ``"uRange"`` and ``"vRange"``, and for
curve edges ``"loops:curveEdges"`` (the item count), ``"loops:curvePoints"``
(not a 2-D curve, ends away from the vertices) and the other
``loops:curve*`` arrays (:func:`curves_from_arrays`).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from .edges import Edges
from .errors import GeometryError
from .nurbs import NurbsCurve
from .surface import TWO_PI
from .tolerance import TOL

__all__ = [
    "CURVE_ATTRIBUTES",
    "Loop",
    "Region",
    "boundary_distance",
    "combined_indicator",
    "curve_arrays",
    "curves_from_arrays",
    "from_sine",
    "in_sector",
    "mapped_curve",
    "reversed_curve",
    "sine_substitution",
    "to_sine",
    "trimmed_curve",
    "winding_number",
]


#: Upper bound on the elements of one (points x edges) temporary. Far below
#: the 2e6 memory budget: blocks this size stay in cache and run ~2x faster.
CHUNK_ELEMENTS = 1 << 18
_MIN_CHUNK_POINTS = 256


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _as_points(points, parameter: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """``points`` of shape ``S + (2,)`` as a finite ``(n, 2)`` array and ``S``."""
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be an array of numbers", parameter) from None
    if p.ndim == 0 or p.shape[-1] != 2:
        raise GeometryError(f"must have shape (n, 2) (got {p.shape})", parameter)
    shape = p.shape[:-1]
    p = p.reshape(-1, 2)
    if not np.all(np.isfinite(p)):
        raise GeometryError("must be finite (NaN or infinity found)", parameter)
    return p, shape


def _as_point(value, parameter: str) -> np.ndarray:
    """One finite point ``(2,)``."""
    try:
        p = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be a pair of numbers", parameter) from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise GeometryError(f"must be 2 finite numbers (got {value!r})", parameter)
    return p


def _as_range(value, parameter: str) -> tuple[float, float] | None:
    """A range ``(lo, hi)`` of finite numbers with ``lo < hi``, or None."""
    if value is None:
        return None
    try:
        r = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError(f"must be 2 numbers (got {value!r})", parameter) from None
    if r.shape != (2,):
        raise GeometryError(f"must be 2 numbers lo, hi (got shape {r.shape})", parameter)
    lo, hi = float(r[0]), float(r[1])
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise GeometryError(f"must be finite (got [{lo!r}, {hi!r}])", parameter)
    if not lo < hi:
        what = "empty" if lo == hi else "inverted"
        raise GeometryError(f"is {what}: needs lo < hi (got [{lo!r}, {hi!r}])", parameter)
    return lo, hi


def _one_minus(u: np.ndarray, c: np.ndarray, w2: np.ndarray) -> np.ndarray:
    """``1 - u / c`` without cancellation, given ``c^2 = u^2 + w2``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(u > 0, w2 / (c * (c + u)), (c - u) / c)


def _arc_boxes(a: np.ndarray, b: np.ndarray, bulge: np.ndarray) -> np.ndarray:
    """Exact boxes ``(m, 4)`` ``[u0, u1, v0, v1]`` of arcs ``a -> b`` (bulge != 0).

    Each box holds the endpoints and the circle's axis-extreme points that
    lie on the arc. For the direction ``e`` let ``t = n . e`` (``n`` the right
    unit normal of the chord) and ``t' = sign(b) t``: the circle's extreme
    coordinate ``e . center + r`` is ``e . mid + (c/4) [beta (1 + t') +
    (1 - t') / beta]`` (``beta = |b|``) and lies on the arc iff
    ``beta^2 (1 + t') > 1 - t'``. Written this way there is no cancellation
    for flat arcs, whose centers are far away.
    """
    d = b - a
    c = np.hypot(d[:, 0], d[:, 1])
    mid = 0.5 * (a + b)
    sb = np.sign(bulge)
    beta = np.abs(bulge)
    out = np.empty((len(a), 4))
    for j, (axis, e_sign) in enumerate(((0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0))):
        # u = c t' with n = (d_y, -d_x) / c, and c^2 = u^2 + other^2
        comp = d[:, 1] if axis == 0 else -d[:, 0]
        other = d[:, 0] if axis == 0 else d[:, 1]
        u = sb * e_sign * comp
        w2 = other * other
        omt = _one_minus(u, c, w2)        # 1 - t'
        opt = _one_minus(-u, c, w2)       # 1 + t'
        on = beta * beta * opt > omt
        reach = 0.25 * c * (beta * opt + omt / beta)
        # the largest e . x over the arc: endpoints, and the extreme point if on it
        best = np.maximum(e_sign * a[:, axis], e_sign * b[:, axis])
        best = np.where(on, np.maximum(best, e_sign * mid[:, axis] + reach), best)
        out[:, j] = e_sign * best
    return out


def _segment_area(chord: np.ndarray, bulge: np.ndarray) -> np.ndarray:
    """Unsigned area between an arc and its chord, ``r^2 (theta - sin theta) / 2``."""
    out = np.zeros(len(bulge))
    arc = bulge != 0
    beta = np.abs(bulge[arc])
    theta = 4.0 * np.arctan(beta)
    r = 0.25 * chord[arc] * (beta + 1.0 / beta)
    t2 = theta * theta
    # small angle: theta - sin(theta) by its series (no cancellation)
    series = theta * t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)))
    tms = np.where(theta < 1e-2, series, theta - np.sin(theta))
    out[arc] = 0.5 * r * r * tms
    return out


# ---------------------------------------------------------------------------
# NURBS curve edges
# ---------------------------------------------------------------------------
#: Gauss-Legendre nodes on [0, 1] for the curve edges' area integral (each
#: span cut in _AREA_CUTS pieces): exact for polynomial curves up to degree
#: ~11, far below 1e-15 relative for the rational ones of CAD.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W
_AREA_CUTS = 8
#: Curve ends must meet their loop vertices to this fraction of the loop's size.
CURVE_END_TOL = 1e-9
#: The subdivision of a curve edge stops after this many halvings (then the
#: point counts as on the curve).
_MAX_LEVELS = 64
#: Relative rounding of a re-expressed Bezier net (as in entities.nurbs).
_ROUND_REL = 64.0 * np.finfo(float).eps


def _loop_size(p: np.ndarray, curves: Sequence[NurbsCurve | None]) -> float:
    """The larger side of the box of the vertices and every curve's control points."""
    pts = [p] + [c.control_points for c in curves if c is not None]
    allp = np.concatenate(pts)
    return float(np.max(np.ptp(allp, axis=0))) if len(allp) else 0.0


def _as_curves(curves, p: np.ndarray, bu: np.ndarray) -> tuple[NurbsCurve | None, ...]:
    """Validate a loop's ``curves`` (None or one item per vertex)."""
    k = len(p)
    if curves is None:
        return (None,) * k
    try:
        cv = tuple(curves)
    except TypeError:
        raise GeometryError(f"curves must be a sequence (got {type(curves).__name__})",
                            "loops:curveEdges") from None
    if len(cv) != k:
        raise GeometryError(f"needs one item (a curve or None) per vertex ({k} vertices, "
                            f"{len(cv)} items)", "loops:curveEdges")
    size = _loop_size(p, [c for c in cv if isinstance(c, NurbsCurve)])
    for i, c in enumerate(cv):
        if c is None:
            continue
        if not isinstance(c, NurbsCurve) or c.dim != 2:
            raise GeometryError(f"edge {i}: a curve edge must be a 2-D NurbsCurve "
                                f"(got {c!r})", "loops:curvePoints")
        if bu[i] != 0:
            raise GeometryError(f"edge {i} is a curve edge: its bulge must be 0 "
                                f"(got {bu[i]!r})", "loops:bulges")
        ends = c.points(np.array(c.domain))
        want = np.stack([p[i], p[(i + 1) % k]])
        gap = np.hypot(*(ends - want).T)
        if np.any(gap > CURVE_END_TOL * size):
            j = int(np.argmax(gap))
            raise GeometryError(
                f"edge {i}: the curve's {'start' if j == 0 else 'end'} "
                f"{ends[j].tolist()} is not vertex {(i + j) % k} {want[j].tolist()} "
                f"(gap {float(gap[j]):.3g} > {CURVE_END_TOL:g} x size {size:.6g})",
                "loops:curvePoints")
    return cv


def reversed_curve(c: NurbsCurve) -> NurbsCurve:
    """The curve ``c`` traversed backwards over the same domain (``t -> lo + hi - t``)."""
    lo, hi = c.domain
    w = c.weights
    return NurbsCurve(c.degree, (lo + hi) - c.knots[::-1], c.control_points[::-1],
                      None if np.all(w == 1.0) else w[::-1], c.basis.periodic)


def trimmed_curve(c: NurbsCurve, t0: float, t1: float) -> NurbsCurve:
    """The piece ``[t0, t1]`` of ``c`` (``t0 < t1``) as a NURBS curve of its own,
    exactly: the rational Bezier nets of the spans it covers, joined at knots
    of multiplicity ``degree``, over the same parameters ``[t0, t1]``.

    For a STEP edge's pcurve or a USD trim curve used over a sub-range
    (``trimCurve:ranges``). A periodic curve may be trimmed across its seam
    (``t1`` up to one period past ``t0``); the result's parameters then run
    on from ``t0`` by the pieces' lengths.
    """
    t0, t1 = float(t0), float(t1)
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise GeometryError(f"needs a finite range t0 < t1 (got [{t0!r}, {t1!r}])",
                            "loops:curveKnots")
    b = c.basis
    _, span, s0, s1 = b.pieces(np.array([t0]), np.array([t1]))
    h = (b.breaks[span + 1] - b.breaks[span]) * (s1 - s0)
    keep = h > 0
    if not keep.any():
        raise GeometryError(f"the range [{t0!r}, {t1!r}] misses the curve's domain "
                            f"{c.domain}", "loops:curveKnots")
    _, net = c.bezier(np.array([t0]), np.array([t1]))
    net, h = net[keep], h[keep]
    p = c.degree
    ends = t0 + np.concatenate([[0.0], np.cumsum(h)])
    H = np.concatenate([net[0]] + [piece[1:] for piece in net[1:]])
    knots = np.concatenate([[ends[0]] * (p + 1), np.repeat(ends[1:-1], p), [ends[-1]] * (p + 1)])
    w = H[:, -1]
    return NurbsCurve(p, knots, H[:, :-1] / w[:, None], None if np.allclose(w, 1.0, rtol=0,
                      atol=1e-15) else w)


def mapped_curve(c: NurbsCurve, matrix, offset) -> NurbsCurve:
    """The curve under the affine map ``x -> M x + o`` of the plane (exact on the
    control points: a NURBS curve is affinely invariant)."""
    M = np.asarray(matrix, dtype=float)
    o = np.asarray(offset, dtype=float)
    w = c.weights
    return NurbsCurve(c.degree, c.knots, c.control_points @ M.T + o,
                      None if np.all(w == 1.0) else w, c.basis.periodic)


def _curve_area(c: NurbsCurve) -> float:
    """``(1/2) integral (x y' - y x') dt`` over the curve (Gauss-Legendre per piece)."""
    brk = c.basis.breaks
    cuts = (brk[:-1, None] + (brk[1:] - brk[:-1])[:, None]
            * (np.arange(_AREA_CUTS + 1) / _AREA_CUTS)[None, :])
    t0, t1 = cuts[:, :-1].reshape(-1), cuts[:, 1:].reshape(-1)
    h = t1 - t0
    t = (t0[:, None] + h[:, None] * _GL_X[None, :]).reshape(-1)
    x, dx = c.derivatives(t, 1)
    f = (x[:, 0] * dx[:, 1] - x[:, 1] * dx[:, 0]).reshape(len(h), -1)
    return 0.5 * float(np.sum(f @ _GL_W * h))


def _turn(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unsigned angles between the rows of ``u`` and ``v`` ``(n, 2)``."""
    return np.abs(np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], np.sum(u * v, axis=1)))


def _curve_samples(c: NurbsCurve, max_angle: float, max_length: float | None) -> np.ndarray:
    """Parameters ``t_0 = lo < ... < t_m = hi`` of a curve whose pieces turn by at
    most ``max_angle`` (tangent directions at both ends and the middle) and
    have chords of at most ``max_length``; refined by halving, level by level."""
    brk = c.basis.breaks
    todo = np.stack([brk[:-1], brk[1:]], axis=1)
    done = []
    for _ in range(40):
        if not len(todo):
            break
        t0, t1 = todo[:, 0], todo[:, 1]
        tm = 0.5 * (t0 + t1)
        x0, d0 = c.derivatives(t0, 1)
        xm, dm = c.derivatives(tm, 1)
        x1, d1 = c.derivatives(t1, 1)

        ch0, ch1 = xm - x0, x1 - xm
        bad = ((_turn(d0, dm) + _turn(dm, d1) > max_angle)
               | (_turn(ch0, ch1) > max_angle))
        if max_length is not None:
            bad |= np.hypot(*(x1 - x0).T) > max_length
        bad &= (t1 - t0) > 1e-12 * (brk[-1] - brk[0])
        done.append(todo[~bad])
        todo = np.concatenate([np.stack([t0[bad], tm[bad]], axis=1),
                               np.stack([tm[bad], t1[bad]], axis=1)])
    done.append(todo)
    pieces = np.concatenate(done)
    t = np.unique(np.concatenate([pieces[:, 0], [brk[-1]]]))
    return t


#: The contract attributes of curve edges (scene.md, loops), in order.
CURVE_ATTRIBUTES = ("loops:curveEdges", "loops:curveDegrees", "loops:curveCounts",
                    "loops:curvePoints", "loops:curveKnots", "loops:curveWeights")


def _int_array(value, parameter: str) -> np.ndarray:
    """A 1-D array of integers (bad input names ``parameter``)."""
    a = np.asarray(value)
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    if a.ndim != 1 or a.dtype == bool or not np.issubdtype(a.dtype, np.number):
        raise GeometryError(f"must be a list of integers (got shape {a.shape})", parameter)
    af = a.astype(float)
    if not np.all(np.isfinite(af)) or not np.all(af == np.round(af)):
        raise GeometryError(f"must be integers (got {a.tolist()})", parameter)
    return af.astype(np.int64)


def _real_array(value, parameter: str, width: int = 0) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be an array of numbers", parameter) from None
    if width:
        if a.size == 0:
            a = a.reshape(0, width)
        if a.ndim != 2 or a.shape[1] != width:
            raise GeometryError(f"must have shape (n, {width}) (got {a.shape})", parameter)
    elif a.ndim != 1:
        raise GeometryError(f"must be a list of numbers (got shape {a.shape})", parameter)
    if not np.all(np.isfinite(a)):
        raise GeometryError("must be finite (NaN or infinity found)", parameter)
    return a


def curves_from_arrays(n_points: int, edges, degrees, counts, points, knots,
                       weights=None) -> list[NurbsCurve | None]:
    """The curve edges of the contract's flat arrays, one item per loop vertex.

    Parameters
    ----------
    n_points : int
        Number of loop vertices (``len(loops:points)``).
    edges : (E,) array_like of int
        ``loops:curveEdges``: global vertex index of each curve edge's start.
    degrees, counts : (E,) array_like of int
        ``loops:curveDegrees`` and ``loops:curveCounts`` (control points per curve).
    points : (sum counts, 2) array_like
        ``loops:curvePoints``, every curve's control points in turn.
    knots : (sum (counts + degrees + 1),) array_like
        ``loops:curveKnots``, every curve's flat knots in turn.
    weights : (sum counts,) array_like, optional
        ``loops:curveWeights`` (all > 0); absent or empty: non-rational.

    Raises
    ------
    GeometryError
        Naming the malformed attribute.
    """
    e = _int_array(edges, "loops:curveEdges")
    E = len(e)
    if np.any((e < 0) | (e >= n_points)):
        bad = int(e[(e < 0) | (e >= n_points)][0])
        raise GeometryError(f"curve edge index {bad} is out of range (there are {n_points} "
                            f"loop vertices)", "loops:curveEdges")
    if len(np.unique(e)) != E:
        raise GeometryError(f"an edge is listed twice ({e.tolist()})", "loops:curveEdges")
    deg = _int_array(degrees, "loops:curveDegrees")
    if len(deg) != E:
        raise GeometryError(f"needs one degree per curve edge ({E}; got {len(deg)})",
                            "loops:curveDegrees")
    if np.any(deg < 1):
        raise GeometryError(f"degrees must be >= 1 (got {deg.tolist()})", "loops:curveDegrees")
    cnt = _int_array(counts, "loops:curveCounts")
    if len(cnt) != E:
        raise GeometryError(f"needs one count per curve edge ({E}; got {len(cnt)})",
                            "loops:curveCounts")
    if np.any(cnt < deg + 1):
        j = int(np.argmax(cnt < deg + 1))
        raise GeometryError(f"curve {j}: a degree-{int(deg[j])} curve needs at least "
                            f"{int(deg[j]) + 1} control points (got {int(cnt[j])})",
                            "loops:curveCounts")
    P = _real_array(points, "loops:curvePoints", 2)
    if int(cnt.sum()) != len(P):
        raise GeometryError(f"must sum to the number of curve points ({int(cnt.sum())} != "
                            f"{len(P)})", "loops:curveCounts")
    K = _real_array(knots, "loops:curveKnots")
    nk = cnt + deg + 1
    if int(nk.sum()) != len(K):
        raise GeometryError(f"needs count + degree + 1 knots per curve ({int(nk.sum())} in "
                            f"all; got {len(K)})", "loops:curveKnots")
    W = None
    if weights is not None and np.size(weights):
        W = _real_array(weights, "loops:curveWeights")
        if len(W) != len(P):
            raise GeometryError(f"needs one weight per curve point ({len(P)}; got {len(W)})",
                                "loops:curveWeights")
        if np.any(W <= 0):
            raise GeometryError("every weight must be > 0", "loops:curveWeights")
    out: list[NurbsCurve | None] = [None] * n_points
    p0 = np.cumsum(cnt) - cnt
    k0 = np.cumsum(nk) - nk
    names = ("loops:curveDegrees", "loops:curveKnots", "loops:curvePoints",
             "loops:curveWeights")
    for j in range(E):
        sl = slice(int(p0[j]), int(p0[j] + cnt[j]))
        try:
            out[int(e[j])] = NurbsCurve(int(deg[j]), K[int(k0[j]):int(k0[j] + nk[j])], P[sl],
                                        None if W is None else W[sl], names=names)
        except GeometryError as exc:
            raise GeometryError(f"curve {j}: {exc.message}", exc.parameter) from None
    return out


def curve_arrays(loops: Sequence[Loop]) -> dict[str, np.ndarray]:
    """The contract arrays of the loops' curve edges (inverse of
    :func:`curves_from_arrays`); empty without curve edges, no weights when
    every curve is non-rational."""
    curves = [c for lp in loops for c in lp.curves]
    idx = [i for i, c in enumerate(curves) if c is not None]
    if not idx:
        return {}
    cs = [curves[i] for i in idx]
    out = {
        "loops:curveEdges": np.array(idx, dtype=np.int64),
        "loops:curveDegrees": np.array([c.degree for c in cs], dtype=np.int64),
        "loops:curveCounts": np.array([len(c.weights) for c in cs], dtype=np.int64),
        "loops:curvePoints": np.concatenate([c.control_points for c in cs]),
        "loops:curveKnots": np.concatenate([c.knots for c in cs]),
    }
    w = np.concatenate([c.weights for c in cs])
    if np.any(w != 1.0):
        out["loops:curveWeights"] = w
    return out


# ---------------------------------------------------------------------------
# Loop
# ---------------------------------------------------------------------------
class Loop:
    """A closed loop of straight, circular-arc (bulge form) and NURBS curve edges.

    Parameters
    ----------
    points : (k, 2) array_like
        Vertices ``p_0 .. p_{k-1}`` in the (u, v) plane; the loop closes
        from the last vertex back to the first (do not repeat it).
    bulges : (k,) array_like, optional
        ``bulges[i] = tan(theta / 4)`` for the edge ``p_i -> p_{i+1}``,
        ``theta`` its included angle, positive counter-clockwise; 0 (or
        omitted) is a straight edge. See the module docstring for the arc
        geometry.
    curves : sequence of (NurbsCurve or None), optional
        One item per vertex: a 2-D :class:`~entities.nurbs.NurbsCurve` for a
        curve edge ``p_i -> p_{i+1}`` (its ends those vertices, its bulge 0),
        None for a line or arc edge.

    Raises
    ------
    GeometryError
        Naming ``"loops:points"`` for non-finite or mis-shaped vertices, one
        vertex, two vertices without an arc edge, a zero-length edge
        (repeated consecutive vertex) or zero area; ``"loops:bulges"`` for
        non-finite bulges or a count different from the vertices'.
    """

    __slots__ = ("_area", "_bbox", "_bulges", "_curves", "_edges", "_points")

    def __init__(self, points, bulges=None, curves=None):
        try:
            p = np.array(points, dtype=float)
        except (TypeError, ValueError):
            raise GeometryError("must be an array of numbers", "loops:points") from None
        if p.ndim != 2 or p.shape[1] != 2:
            raise GeometryError(f"must have shape (k, 2) (got {p.shape})", "loops:points")
        if not np.all(np.isfinite(p)):
            raise GeometryError("must be finite (NaN or infinity found)", "loops:points")
        k = len(p)
        if bulges is None:
            bu = np.zeros(k)
        else:
            try:
                bu = np.array(bulges, dtype=float)
            except (TypeError, ValueError):
                raise GeometryError("must be an array of numbers", "loops:bulges") from None
            if bu.ndim != 1:
                raise GeometryError(f"must have shape (k,) (got {bu.shape})", "loops:bulges")
            if len(bu) != k:
                raise GeometryError(
                    f"needs one bulge per vertex ({k} vertices, {len(bu)} bulges)",
                    "loops:bulges")
            if not np.all(np.isfinite(bu)):
                raise GeometryError("must be finite (NaN or infinity found)", "loops:bulges")
        # a bulge this small is a straight edge: its sagitta is below any band
        bu[np.abs(bu) <= TOL.zero] = 0.0
        cv = _as_curves(curves, p, bu)
        is_curve = np.array([c is not None for c in cv], dtype=bool)
        if k < 1 or (k == 1 and not is_curve[0]):
            raise GeometryError(
                f"a loop needs at least 2 vertices, or 1 with a curve edge (got {k})",
                "loops:points")
        if k == 2 and not np.any((bu != 0) | is_curve):
            raise GeometryError(
                "a loop of straight edges needs at least 3 vertices (got 2)", "loops:points")
        d = np.roll(p, -1, axis=0) - p
        chord = np.hypot(d[:, 0], d[:, 1])
        size = _loop_size(p, cv)
        bad = np.flatnonzero((chord <= TOL.zero * size) & ~is_curve)
        if len(bad):
            i = int(bad[0])
            raise GeometryError(
                f"zero-length edge: vertex {i} and vertex {(i + 1) % k} coincide "
                f"({p[i].tolist()})", "loops:points")
        self._points = _readonly(p)
        self._bulges = _readonly(bu)
        self._curves: tuple[NurbsCurve | None, ...] = cv
        self._edges: Edges | None = None
        self._bbox: tuple[float, float, float, float] | None = None
        self._area: float | None = None
        u0, u1, v0, v1 = self.bbox
        size = max(u1 - u0, v1 - v0)
        if abs(self.area) <= TOL.zero * size * size:
            raise GeometryError(
                f"loop has zero area (area {self.area!r}, size {size!r})", "loops:points")

    # basic properties ----------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """``(k, 2)`` vertices (read-only)."""
        return self._points

    @property
    def bulges(self) -> np.ndarray:
        """``(k,)`` bulges (read-only); 0 for straight edges."""
        return self._bulges

    def __len__(self) -> int:
        return len(self._points)

    def __repr__(self) -> str:
        arcs = int(np.count_nonzero(self._bulges))
        return f"Loop({len(self)} vertices, {arcs} arcs, area={self.area:.6g})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Loop):
            return NotImplemented
        return (np.array_equal(self._points, other._points)
                and np.array_equal(self._bulges, other._bulges)
                and self._curves == other._curves)

    def __hash__(self) -> int:
        return hash((len(self), float(self._points.sum()), float(self._bulges.sum())))

    @property
    def has_arcs(self) -> bool:
        """True when some edge is a circular arc."""
        return bool(np.any(self._bulges != 0))

    @property
    def crossing_rows(self) -> tuple[tuple[float, float, float, float], np.ndarray, np.ndarray]:
        """The loops' box, edge rows and arc rows of the containment test
        (:meth:`contains`), as float tables a compiled kernel can run the
        same test on (see ``_EdgeSet.rows``; cached)."""
        return self._edge_set().rows

    @property
    def curves(self) -> tuple[NurbsCurve | None, ...]:
        """One item per edge: the 2-D :class:`~entities.nurbs.NurbsCurve` of a
        curve edge (from ``points[i]`` to ``points[i+1]``), None for a line or arc."""
        return self._curves

    @property
    def has_curves(self) -> bool:
        """True when some edge is a NURBS curve."""
        return any(c is not None for c in self._curves)

    # geometry ------------------------------------------------------------
    def edge_arrays(self) -> Edges:
        """The loop's :class:`~entities.edges.Edges` (computed once, cached).

        Curve edges are there as chords flagged by :attr:`Edges.curve`."""
        if self._edges is None:
            self._edges = Edges.from_bulges(self._points, np.roll(self._points, -1, axis=0),
                                            self._bulges,
                                            [c is not None for c in self._curves])
        return self._edges

    @property
    def area(self) -> float:
        """Signed area, exact: shoelace on the vertices plus each arc's segment.

        Positive for a counter-clockwise loop.
        """
        if self._area is None:
            a = self._points
            b = np.roll(a, -1, axis=0)
            shoelace = 0.5 * float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
            chord = np.hypot(*(b - a).T)
            segments = float(np.sum(np.sign(self._bulges) * _segment_area(chord, self._bulges)))
            # a curve edge: its own integral of (x dy - y dx) / 2 instead of its chord's
            for i, c in enumerate(self._curves):
                if c is not None:
                    chord_term = 0.5 * (a[i, 0] * b[i, 1] - a[i, 1] * b[i, 0])
                    segments += _curve_area(c) - chord_term
            self._area = shoelace + segments
        return self._area

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """Bounding box ``(umin, umax, vmin, vmax)`` including arc bulges and curves.

        An arc adds each axis-extreme point of its circle that lies on it (exact);
        a curve edge its certified box, tight to 1e-12 of its size
        (:meth:`~entities.nurbs.NurbsCurve.bounds`, never smaller than the curve).
        """
        if self._bbox is None:
            p = self._points
            arc = self._bulges != 0
            boxes = _arc_boxes(p[arc], np.roll(p, -1, axis=0)[arc], self._bulges[arc])
            boxes = np.concatenate([boxes] + [np.stack(c.bounds(), axis=1).reshape(1, 4)
                                              for c in self._curves if c is not None])
            self._bbox = (float(min(p[:, 0].min(), boxes[:, 0].min(initial=np.inf))),
                          float(max(p[:, 0].max(), boxes[:, 1].max(initial=-np.inf))),
                          float(min(p[:, 1].min(), boxes[:, 2].min(initial=np.inf))),
                          float(max(p[:, 1].max(), boxes[:, 3].max(initial=-np.inf))))
        return self._bbox

    # derived loops -------------------------------------------------------
    def reversed(self) -> Loop:
        """The same point set traversed in the opposite orientation."""
        # new edge j is old edge k-2-j reversed: p[k-1-j] -> p[k-2-j], bulge -b
        k = len(self)
        curves = None
        if self.has_curves:
            curves = [None if (c := self._curves[(k - 2 - j) % k]) is None
                      else reversed_curve(c) for j in range(k)]
        return Loop(self._points[::-1], -np.roll(self._bulges[::-1], -1), curves)

    def rolled(self, k: int) -> Loop:
        """The same loop starting at vertex ``k``."""
        k = int(k) % len(self)
        curves = None
        if self.has_curves:
            curves = self._curves[k:] + self._curves[:k]
        return Loop(np.roll(self._points, -k, axis=0), np.roll(self._bulges, -k), curves)

    def polyline(self, max_angle: float, max_length: float | None = None) -> np.ndarray:
        """A closed polyline through every vertex, arcs sampled.

        Parameters
        ----------
        max_angle : float
            No piece of an arc subtends more than this angle (radians, > 0).
        max_length : float, optional
            No piece (straight or arc) is longer than this.

        Returns
        -------
        (m, 2) ndarray
            The polyline's vertices, closing back to the first (which is not
            repeated). The loop's vertices appear exactly, in order.
        """
        max_angle = float(max_angle)
        if not (np.isfinite(max_angle) and max_angle > 0):
            raise GeometryError(f"must be a finite angle > 0 (got {max_angle!r})", "max_angle")
        a = self._points
        b = np.roll(a, -1, axis=0)
        bu = self._bulges
        theta = 4.0 * np.arctan(bu)
        d = b - a
        c = np.hypot(d[:, 0], d[:, 1])
        beta = np.abs(bu)
        radius = np.zeros(len(a))             # 0 marks a straight edge here
        is_arc = beta > 0
        radius[is_arc] = 0.25 * c[is_arc] * (beta[is_arc] + 1.0 / beta[is_arc])
        length = np.where(is_arc, np.abs(theta) * radius, c)
        n = np.maximum(1, np.ceil(np.abs(theta) / max_angle - 1e-12)).astype(np.int64)
        if max_length is not None:
            max_length = float(max_length)
            if not (np.isfinite(max_length) and max_length > 0):
                raise GeometryError(
                    f"must be a finite length > 0 (got {max_length!r})", "max_length")
            n = np.maximum(n, np.ceil(length / max_length - 1e-12).astype(np.int64))
        edge = np.repeat(np.arange(len(a)), n)
        j = np.arange(len(edge)) - np.repeat(np.cumsum(n) - n, n)
        frac = j / n[edge]
        phi = theta[edge] * frac
        # straight: A + frac d; arc: the chord from A to the point at sweep phi
        # has length 2 r sin(|phi|/2) and direction rot(d/c, (phi - theta)/2)
        arc = beta[edge] > 0
        half = 0.5 * (phi - theta[edge])
        cos_h, sin_h = np.cos(half), np.sin(half)
        with np.errstate(invalid="ignore", divide="ignore"):     # a closed curve edge
            ux, uy = (d[edge] / c[edge, None]).T
        sub = np.where(arc, 2.0 * radius[edge] * np.sin(0.5 * np.abs(phi)), frac * c[edge])
        dirx = np.where(arc, ux * cos_h - uy * sin_h, ux)
        diry = np.where(arc, ux * sin_h + uy * cos_h, uy)
        out = a[edge] + sub[:, None] * np.stack([dirx, diry], axis=1)
        out[j == 0] = a[edge[j == 0]]
        if not self.has_curves:
            return out
        # curve edges: the vertex, then samples of the curve (adaptive)
        parts = []
        for i in range(len(a)):
            rows = out[edge == i]
            c = self._curves[i]
            if c is not None:
                t = _curve_samples(c, max_angle, max_length)
                rows = np.concatenate([a[i:i + 1], c.points(t[1:-1])])
            parts.append(rows)
        return np.concatenate(parts)

    def winding(self, points, method: str = "crossing") -> np.ndarray:
        """Winding number of this loop about ``points`` (see :func:`winding_number`)."""
        return winding_number(points, self, method)


# ---------------------------------------------------------------------------
# gathered edges of several loops
# ---------------------------------------------------------------------------
class _EdgeSet:
    """Edges of several loops, split into the arrays the kernels use.

    All edges (as chords): ``ax, ay, bx, by, dxs, dys, ylo, yhi``; arcs only:
    ``a_*``; straight edges only: ``l_*``.
    """

    def __init__(self, loops: Sequence[Loop]):
        edges = Edges.concat(lp.edge_arrays() for lp in loops)
        self.edges = edges
        a, b, bu, center, radius = edges.a, edges.b, edges.bulge, edges.center, edges.radius
        if loops:
            boxes = np.array([lp.bbox for lp in loops])
            self.bbox = (float(boxes[:, 0].min()), float(boxes[:, 1].max()),
                         float(boxes[:, 2].min()), float(boxes[:, 3].max()))
        else:
            self.bbox = (np.inf, -np.inf, np.inf, -np.inf)
        self.m = len(a)
        self.ax, self.ay = a[:, 0].copy(), a[:, 1].copy()
        self.bx, self.by = b[:, 0].copy(), b[:, 1].copy()
        dx, dy = self.bx - self.ax, self.by - self.ay
        # crossing form: K' = se * cross(d, s - A), se = +1 for upward (and
        # horizontal) edges, -1 for downward ones: an exact negation of K
        se = np.where(dy >= 0, 1.0, -1.0)
        self.dxs, self.dys = dx * se, dy * se
        self.ylo, self.yhi = np.minimum(self.ay, self.by), np.maximum(self.ay, self.by)
        arc = bu != 0
        self.is_arc = arc
        # -- NURBS curve edges: (curve, start vertex, end vertex); their chords
        # are in the chord arrays above, each curve adds (curve - chord)
        self.curves = [(c, a[i], b[i]) for i, c in
                       enumerate(c for lp in loops for c in lp.curves) if c is not None]
        # -- arcs
        ab = bu[arc]
        self.a_ax, self.a_ay = self.ax[arc], self.ay[arc]
        self.a_bx, self.a_by = self.bx[arc], self.by[arc]
        self.a_dx, self.a_dy = dx[arc], dy[arc]
        self.a_ccw = ab > 0
        self.a_sgn = np.where(ab > 0, 1, -1).astype(np.int8)
        # power of s with respect to the arc's circle: (s-A).(s-B) + K q
        self.a_q = 0.5 * (ab - 1.0 / ab)
        self.q = np.zeros(self.m)
        self.q[arc] = self.a_q
        self.ccw = bu > 0
        # K == 0 (s on the chord's line): the crossing count treats s as moved
        # by (+eps, +eps^2), where K has the sign of -d_y (or of d_x)
        psign = np.where(self.a_dy != 0, -np.sign(self.a_dy), np.sign(self.a_dx))
        self.a_tie = ab * psign < 0
        chord = np.hypot(self.a_dx, self.a_dy)
        self.a_cx, self.a_cy = center[arc, 0].copy(), center[arc, 1].copy()
        self.a_r = radius[arc]
        beta = np.abs(ab)
        # radial projection on the arc iff f1 K - f2 power / (r + |s - c|) < 0
        self.a_f1 = np.sign(ab) * (beta + 1.0 / beta)
        self.a_f2 = chord * (beta - 1.0 / beta)
        boxes = _arc_boxes(a[arc], b[arc], ab)
        self.a_ylo, self.a_yhi = boxes[:, 2].copy(), boxes[:, 3].copy()
        # -- straight edges
        line = ~arc & ~edges.curve
        self.l_ax, self.l_ay = self.ax[line], self.ay[line]
        self.l_dx, self.l_dy = dx[line], dy[line]
        self.l_inv = 1.0 / (self.l_dx * self.l_dx + self.l_dy * self.l_dy)
        self.l_ylo, self.l_yhi = self.ylo[line], self.yhi[line]
        self._loops = loops

    @functools.cached_property
    def rows(self) -> tuple[tuple[float, float, float, float], np.ndarray, np.ndarray]:
        """The loops' box and the arrays of the crossing test as two float
        tables, for a compiled kernel to run the same arithmetic: per edge
        (chord) ``ax, ay, bx, by, dxs, dys, dx, dy, 1 / |d|², straight``
        (:func:`_k_chords`, :func:`_k_line_dist2`; ``1 / |d|²`` is 0 for a
        point edge), per arc ``a_ax, a_ay, a_bx, a_by, a_dx, a_dy, a_ccw,
        a_tie, a_sgn, a_q, a_cx, a_cy, a_r, a_f1, a_f2``
        (:func:`_k_segments`, :func:`_k_arc_dist`)."""
        dx, dy = self.bx - self.ax, self.by - self.ay
        dd = dx * dx + dy * dy
        inv = np.divide(1.0, dd, out=np.zeros(self.m), where=dd > 0)
        straight = ~self.is_arc & ~self.edges.curve
        chords = np.column_stack([self.ax, self.ay, self.bx, self.by, self.dxs, self.dys,
                                  dx, dy, inv, straight]).astype(float).reshape(-1, 10)
        arcs = np.column_stack([self.a_ax, self.a_ay, self.a_bx, self.a_by, self.a_dx,
                                self.a_dy, self.a_ccw, self.a_tie, self.a_sgn, self.a_q,
                                self.a_cx, self.a_cy, self.a_r, self.a_f1, self.a_f2]
                               ).astype(float).reshape(-1, 15)
        return self.bbox, chords, arcs

    @functools.cached_property
    def _simple(self) -> tuple | None:
        """The loops' shape, when :meth:`definite` has a closed form for it."""
        return _simple_loop(self._loops, self.edges)

    def definite(self, p: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray] | None:
        """For one loop that is a whole circle or a convex polygon: the
        points ``(n, 2)`` inside it, and those outside it, by more than
        ``band`` (a closed form; the others are left to the general test),
        else None."""
        if self._simple is None:
            return None
        kind, data = self._simple
        if kind == "circle":
            c, r = data
            d = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]) - r
            return d < -band, d > band
        a, n = data                     # edge starts, inward unit normals
        depth = np.min(np.einsum("mkj,kj->mk", p[:, None, :] - a[None], n), axis=1)
        return depth > band, depth < -band


def _simple_loop(loops: Sequence[Loop], edges: Edges):
    """``("circle", (centre, radius))`` for one loop of arcs on one circle
    turning one way, ``("convex", (starts, inward unit normals))`` for one
    loop of straight edges turning one way, else None: the shapes whose
    points off a band :meth:`_EdgeSet.definite` classifies in closed form."""
    if len(loops) != 1 or edges.curve.any() or len(edges.a) < 2:
        return None
    bu = edges.bulge
    if np.all(bu != 0):
        c, r = edges.center, edges.radius
        scale = 1e-12 * (1.0 + float(np.abs(c).max()) + float(r.max()))
        if np.all(np.sign(bu) == np.sign(bu[0])) and np.ptp(r) <= scale \
                and np.all(np.ptp(c, axis=0) <= scale) \
                and abs(abs(float(edges.theta.sum())) - 2 * np.pi) <= 1e-9:
            return "circle", (c[0].copy(), float(r.mean()))
        return None
    if np.any(bu != 0) or len(edges.a) < 3:
        return None
    d = edges.b - edges.a
    length = np.hypot(d[:, 0], d[:, 1])
    if np.any(length <= 0):
        return None
    turn = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    area = 0.5 * float(np.sum(edges.a[:, 0] * edges.b[:, 1] - edges.b[:, 0] * edges.a[:, 1]))
    sense = np.sign(area)
    # one way round and once (the headings sweep 2 pi): convex and simple
    heading = np.arctan2(d[:, 1], d[:, 0])
    sweep = np.mod(np.roll(heading, -1) - heading + np.pi, 2 * np.pi) - np.pi
    if sense == 0 or np.any(turn * sense <= 0) or abs(abs(sweep.sum()) - 2 * np.pi) > 1e-6:
        return None
    n = sense * np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
    return "convex", (edges.a.copy(), n)


def _as_loops(loops) -> list[Loop]:
    if isinstance(loops, Loop):
        return [loops]
    if isinstance(loops, Region):
        return list(loops.loops)
    try:
        out = list(loops)
    except TypeError:
        raise GeometryError(
            f"must be a Loop or a sequence of Loops (got {type(loops).__name__})",
            "loops") from None
    for lp in out:
        if not isinstance(lp, Loop):
            raise GeometryError(
                f"must be a Loop or a sequence of Loops (got an item {type(lp).__name__})",
                "loops")
    return out


def _in_box(p: np.ndarray, box, pad: float = 0.0) -> np.ndarray:
    u0, u1, v0, v1 = box
    return ((p[:, 0] >= u0 - pad) & (p[:, 0] <= u1 + pad)
            & (p[:, 1] >= v0 - pad) & (p[:, 1] <= v1 + pad))


# ---------------------------------------------------------------------------
# blocking: every kernel sees (chunk of points) x (block of edges)
# ---------------------------------------------------------------------------
def _blocks(n: int, m: int) -> Iterator[tuple[slice, slice]]:
    """Point chunks x edge blocks of at most about ``CHUNK_ELEMENTS`` elements."""
    if n == 0 or m == 0:
        return
    per = min(n, max(_MIN_CHUNK_POINTS, CHUNK_ELEMENTS // m))
    eb = max(1, CHUNK_ELEMENTS // per)
    for i in range(0, n, per):
        for j in range(0, m, eb):
            yield slice(i, i + per), slice(j, j + eb)


def _y_blocks(ys: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              pad: float = 0.0) -> Iterator[tuple[slice, np.ndarray]]:
    """Like :func:`_blocks` for points sorted by v, keeping only the edges whose
    v-extent ``[lo, hi]`` (padded) meets the chunk's v-extent."""
    n, m = len(ys), len(lo)
    if n == 0 or m == 0:
        return
    span = float(ys[-1] - ys[0])
    # about how many edges a horizontal line meets, to size the chunks
    est = float(np.minimum(1.0, (hi - lo + 2 * pad) / span).sum()) if span > 0 else m
    per = min(n, max(_MIN_CHUNK_POINTS, int(CHUNK_ELEMENTS // (2.0 * est + 1.0))))
    for i in range(0, n, per):
        y0, y1 = ys[i], ys[min(i + per, n) - 1]
        act = np.flatnonzero((lo - pad <= y1) & (hi + pad >= y0))
        if len(act) == 0:
            continue
        eb = max(1, CHUNK_ELEMENTS // per)
        for j in range(0, len(act), eb):
            yield slice(i, i + per), act[j:j + eb]


# ---------------------------------------------------------------------------
# kernels: points (k, 1) columns px, py against an edge selection e
# ---------------------------------------------------------------------------
def _k_chords(px, py, es: _EdgeSet, e) -> np.ndarray:
    """Signed crossings of the ray s + t (1, 0), t > 0, with chords ``e``."""
    ay = es.ay[e]
    k = es.dxs[e] * (py - ay)
    k -= es.dys[e] * (px - es.ax[e])
    # +1 upward crossing, -1 downward, 0 none (half-open in v, so a vertex is
    # counted once); it counts where the edge passes right of s (K' > 0)
    step = (ay <= py).view(np.int8) - (es.by[e] <= py).view(np.int8)
    step *= k > 0
    return step.sum(axis=1, dtype=np.int64)


def _k_segments(px, py, es: _EdgeSet, e) -> np.ndarray:
    """``sum sign(b) [s strictly inside the circular segment]`` over arcs ``e``."""
    rx = px - es.a_ax[e]
    ry = py - es.a_ay[e]
    # the same K as the chord pass (up to an exact sign): consistent sides
    k = es.a_dx[e] * ry - es.a_dy[e] * rx
    side = np.where(k == 0, es.a_tie[e], (k < 0) == es.a_ccw[e])
    power = rx * (px - es.a_bx[e]) + ry * (py - es.a_by[e]) + k * es.a_q[e]
    inside = side & (power < 0)
    return (inside.view(np.int8) * es.a_sgn[e]).sum(axis=1, dtype=np.int64)


def _k_angle(px, py, es: _EdgeSet, e) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 15 over edges ``e``: the sum of chord angles, and the full turns arcs add."""
    ax, ay = es.ax[e] - px, es.ay[e] - py
    bx, by = es.bx[e] - px, es.by[e] - py
    cr = ax * by - ay * bx
    dt = ax * bx + ay * by
    ang = np.arctan2(cr, dt)
    total = ang.sum(axis=1)
    turns = np.zeros(len(px), dtype=np.int64)
    cols = np.flatnonzero(es.is_arc[e])
    if len(cols):
        # seen from inside its circle an arc sweeps D mod 2 pi (CCW), or
        # -((-D) mod 2 pi) (CW): its chord's principal angle plus a turn when
        # the signs disagree; dt + cr q is the power of s for the circle
        ga, gc, gd = ang[:, cols], cr[:, cols], dt[:, cols]
        inside = gd + gc * es.q[e][cols] < 0
        up = es.ccw[e][cols]
        plus = inside & up & (ga < 0)
        minus = inside & ~up & (ga > 0)
        turns += plus.sum(axis=1, dtype=np.int64) - minus.sum(axis=1, dtype=np.int64)
    return total, turns


def _k_line_dist2(px, py, es: _EdgeSet, e) -> np.ndarray:
    """Squared distance to the nearest straight edge of ``e``."""
    dx, dy = es.l_dx[e], es.l_dy[e]
    rx = px - es.l_ax[e]
    ry = py - es.l_ay[e]
    t = (rx * dx + ry * dy) * es.l_inv[e]
    np.clip(t, 0.0, 1.0, out=t)
    ex = rx - t * dx
    ey = ry - t * dy
    return (ex * ex + ey * ey).min(axis=1)


def _k_arc_dist(px, py, es: _EdgeSet, e) -> np.ndarray:
    """Distance to the nearest arc of ``e``."""
    rx = px - es.a_ax[e]
    ry = py - es.a_ay[e]
    sx = px - es.a_bx[e]
    sy = py - es.a_by[e]
    k = es.a_dx[e] * ry - es.a_dy[e] * rx
    power = rx * sx + ry * sy + k * es.a_q[e]
    denom = np.hypot(px - es.a_cx[e], py - es.a_cy[e])
    denom += es.a_r[e]
    power /= denom                      # = |s - c| - r, without cancellation
    # the radial projection of s lies on the arc side of the chord
    on_arc = es.a_f1[e] * k - es.a_f2[e] * power < 0
    ends = np.sqrt(np.minimum(rx * rx + ry * ry, sx * sx + sy * sy))
    return np.where(on_arc, np.abs(power), ends).min(axis=1)


# ---------------------------------------------------------------------------
# NURBS curve edges: subdivision against the certified piece boxes
# ---------------------------------------------------------------------------
def _seg_cross(px, py, ax, ay, bx, by) -> np.ndarray:
    """Signed crossings of the ray ``s + t (1, 0)``, t > 0, with segments ``a -> b``:
    the rule of :func:`_k_chords`, bit for bit (so a segment and its reverse
    cancel exactly, and a closed polygon's count is its winding number)."""
    dx, dy = bx - ax, by - ay
    se = np.where(dy >= 0, 1.0, -1.0)
    k = (dx * se) * (py - ay)
    k -= (dy * se) * (px - ax)
    step = (ay <= py).astype(np.int64) - (by <= py).astype(np.int64)
    return step * (k > 0)


def _piece_deltas(c: NurbsCurve, t0: np.ndarray, t1: np.ndarray, x0: np.ndarray,
                  x1: np.ndarray) -> np.ndarray:
    """How far curve pieces ``[t0, t1]`` may be from the segments ``x0 -> x1``.

    ``delta`` is the largest distance of a control point of the piece's
    rational Bezier net from the segment, plus the net's rounding, plus
    twice how far the net's ends are from ``x0`` and ``x1``. The piece lies in
    the convex hull of its net, so within ``delta`` of the segment; and as the
    piece runs from (near) ``x0`` to (near) ``x1`` every point of the segment
    is within ``delta`` of the piece. So for any point ``s``:
    ``|dist(s, piece) - dist(s, segment)| <= delta``, and the closed path
    (piece, then the segment back) lies in the convex set of points within
    ``delta`` of the segment. ``delta`` shrinks like the piece's length
    squared.
    """
    k, net = c.bezier(t0, t1)
    if len(k) != len(t0):                  # a piece across a span break: by spans
        lo = np.full(len(t0), 0.0)
        Qs = net[..., :-1] / net[..., -1:]
        d = _seg_distance(Qs, x0[k], x1[k]).max(axis=1)
        np.maximum.at(lo, k, d + _ROUND_REL * (np.abs(Qs).max(axis=(1, 2)) + 1e-300)
                      * c.degree)
        return lo
    Q = net[..., :-1] / net[..., -1:]                           # (r, p+1, 2)
    slack = _ROUND_REL * (np.abs(Q).max(axis=(1, 2)) + 1e-300) * c.degree
    ends = np.maximum(np.hypot(*(Q[:, 0] - x0).T), np.hypot(*(Q[:, -1] - x1).T))
    return _seg_distance(Q, x0, x1).max(axis=1) + slack + 2.0 * ends


def _seg_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points ``x`` ``(r, j, 2)`` from the segments ``a -> b`` ``(r, 2)``."""
    d = b - a
    dd = np.maximum(np.sum(d * d, axis=1), 1e-300)
    r = x - a[:, None, :]
    u = np.clip(np.sum(r * d[:, None, :], axis=2) / dd[:, None], 0.0, 1.0)
    e = r - u[..., None] * d[:, None, :]
    return np.hypot(e[..., 0], e[..., 1])


def _curve_start(c: NurbsCurve, a: np.ndarray, b: np.ndarray, m: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The curve's spans, each cut in ``m``, as parameters ``t`` ``(s+1,)`` and
    vertices ``x`` ``(s+1, 2)`` (the loop's vertices at the two ends)."""
    brk = c.basis.breaks
    t = (brk[:-1, None] + (brk[1:] - brk[:-1])[:, None] * (np.arange(m) / m)[None, :])
    t = np.append(t.reshape(-1), brk[-1])
    x = c.points(t)
    x[0], x[-1] = a, b
    return t, x


def _shared(t0: np.ndarray, *arrays: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Rows of ``arrays`` for the distinct pieces (keyed by ``t0``: the pieces of
    one level are disjoint) and the map back to every (point, piece) row."""
    _, first, inv = np.unique(t0, return_index=True, return_inverse=True)
    return inv.reshape(-1), [x[first] for x in arrays]


def _curve_winding(p: np.ndarray, c: NurbsCurve, a: np.ndarray, b: np.ndarray,
                   tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Winding of (curve ``a -> b``) minus (chord ``a -> b``) about points ``p``,
    and which points are within the curve's band.

    With ``ds`` the distance of a point from a piece's chord and ``delta``
    the piece's :func:`_piece_deltas`: ``ds > delta + tol`` puts the point
    off the band and outside the closed path (piece, chord back), which then
    adds 0; ``ds <= delta + tol`` with ``delta <= tol / 4`` puts it on the
    band (its distance to the curve is at most ``1.5 tol``; every point
    within ``tol`` of the curve gets there). Otherwise the piece is halved:
    (piece - chord) = (left half - its chord) + (right half - its chord) +
    the triangle of the three chord ends, whose crossing count is exact
    (:func:`_seg_cross`), level by level over all (point, piece) pairs.
    """
    n = len(p)
    w = np.zeros(n, dtype=np.int64)
    near = np.zeros(n, dtype=bool)
    if n == 0:
        return w, near
    t, x = _curve_start(c, a, b, 1)
    px, py = p[:, 0:1], p[:, 1:2]
    # the polyline through the span ends, minus the chord
    w += _seg_cross(px, py, x[:-1, 0][None], x[:-1, 1][None],
                    x[1:, 0][None], x[1:, 1][None]).sum(axis=1)
    w -= _seg_cross(p[:, 0], p[:, 1], a[0], a[1], b[0], b[1])
    m = len(t) - 1
    pid = np.repeat(np.arange(n), m)
    t0, t1 = np.tile(t[:-1], n), np.tile(t[1:], n)
    x0, x1 = np.tile(x[:-1], (n, 1)), np.tile(x[1:], (n, 1))
    # a zero band still stops at the rounding of the nets (tol = 0 callers)
    thin_at = max(0.25 * tol, 1e-13 * (1.0 + float(np.abs(c.control_points).max())))
    for level in range(_MAX_LEVELS + 1):
        if not len(pid):
            break
        inv, (u0, u1, y0, y1) = _shared(t0, t0, t1, x0, x1)
        delta = _piece_deltas(c, u0, u1, y0, y1)[inv]
        q = p[pid]
        ds = _seg_distance(q[:, None, :], x0, x1)[:, 0]
        keep = ds <= delta + tol
        thin = delta <= thin_at
        if level == _MAX_LEVELS:
            thin[:] = True
        near[pid[keep & thin]] = True
        go = keep & ~thin
        pid, t0, t1, x0, x1, q = pid[go], t0[go], t1[go], x0[go], x1[go], q[go]
        if not len(pid):
            break
        tm = 0.5 * (t0 + t1)
        ui, (um,) = _shared(t0, tm)
        xm = c.points(um)[ui]
        tri = (_seg_cross(q[:, 0], q[:, 1], x0[:, 0], x0[:, 1], xm[:, 0], xm[:, 1])
               + _seg_cross(q[:, 0], q[:, 1], xm[:, 0], xm[:, 1], x1[:, 0], x1[:, 1])
               - _seg_cross(q[:, 0], q[:, 1], x0[:, 0], x0[:, 1], x1[:, 0], x1[:, 1]))
        np.add.at(w, pid, tri)
        pid = np.concatenate([pid, pid])
        t0, t1 = np.concatenate([t0, tm]), np.concatenate([tm, t1])
        x0, x1 = np.concatenate([x0, xm]), np.concatenate([xm, x1])
    return w, near


def _curve_distance(p: np.ndarray, c: NurbsCurve, tol: float,
                    bound: np.ndarray | None = None) -> np.ndarray:
    """Distance from points ``p`` to the curve, within ``tol`` above the truth,
    or ``bound`` where that is smaller (a distance already known to another
    edge: pieces that cannot beat it are dropped at once).

    Branch and bound: the upper bound ``U`` is the distance to the nearest
    evaluated curve point, the lower bound of a piece ``dist(s, chord) -
    delta`` (:func:`_piece_deltas`); a piece is dropped once that is ``>= U
    - tol``, so the returned ``U`` is at most ``tol`` above the exact distance.
    """
    n = len(p)
    t, _ = _curve_start(c, p[0] if n else np.zeros(2), p[0] if n else np.zeros(2), 4)
    x = c.points(t)              # curve points (the ends may differ from the vertices)
    U = np.sqrt(((p[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    if bound is not None:
        U = np.minimum(U, bound)
    k = len(t) - 1
    pid = np.repeat(np.arange(n), k)
    t0, t1 = np.tile(t[:-1], n), np.tile(t[1:], n)
    x0, x1 = np.tile(x[:-1], (n, 1)), np.tile(x[1:], (n, 1))
    for _ in range(_MAX_LEVELS):
        if not len(pid):
            break
        q = p[pid]
        inv, (u0, u1, y0, y1) = _shared(t0, t0, t1, x0, x1)
        delta = _piece_deltas(c, u0, u1, y0, y1)[inv]
        lb = _seg_distance(q[:, None, :], x0, x1)[:, 0] - delta
        go = lb < U[pid] - tol
        pid, t0, t1, x0, x1, q = pid[go], t0[go], t1[go], x0[go], x1[go], q[go]
        if not len(pid):
            break
        tm = 0.5 * (t0 + t1)
        ui, (um,) = _shared(t0, tm)
        xm = c.points(um)[ui]
        np.minimum.at(U, pid, np.hypot(*(q - xm).T))
        pid = np.concatenate([pid, pid])
        t0, t1 = np.concatenate([t0, tm]), np.concatenate([tm, t1])
        x0, x1 = np.concatenate([x0, xm]), np.concatenate([xm, x1])
    return U


def _curves_winding(p: np.ndarray, es: _EdgeSet, tol: float = TOL.param
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Sum over curve edges of (curve - chord) winding, and the curve band flags."""
    w = np.zeros(len(p), dtype=np.int64)
    near = np.zeros(len(p), dtype=bool)
    for c, a, b in es.curves:
        box = c.box(*c.domain)[0]
        sel = np.flatnonzero(_in_box(p, (min(box[0], a[0], b[0]), max(box[1], a[0], b[0]),
                                         min(box[2], a[1], b[1]), max(box[3], a[1], b[1])),
                                     tol))
        for i in range(0, len(sel), 4096):
            s = sel[i:i + 4096]
            dw, dn = _curve_winding(p[s], c, a, b, tol)
            w[s] += dw
            near[s] |= dn
    return w, near


def _curves_distance(p: np.ndarray, es: _EdgeSet, tol: float = 0.5 * TOL.param,
                     bound: np.ndarray | None = None) -> np.ndarray:
    """The nearer of ``bound`` and every curve edge, per point (within ``tol``)."""
    d = np.full(len(p), np.inf) if bound is None else bound.copy()
    for c, _, _ in es.curves:
        for i in range(0, len(p), 4096):
            d[i:i + 4096] = _curve_distance(p[i:i + 4096], c, tol, d[i:i + 4096])
    return d


# ---------------------------------------------------------------------------
# drivers
# ---------------------------------------------------------------------------
def _winding_crossing(p: np.ndarray, es: _EdgeSet, with_curves: bool = True) -> np.ndarray:
    order = np.argsort(p[:, 1])
    ps = p[order]
    ys = ps[:, 1]
    w = np.zeros(len(p), dtype=np.int64)
    for sl, e in _y_blocks(ys, es.ylo, es.yhi):
        w[sl] += _k_chords(ps[sl, 0:1], ps[sl, 1:2], es, e)
    # an arc adds sign(b) inside its circular segment, within its own box
    for sl, e in _y_blocks(ys, es.a_ylo, es.a_yhi):
        w[sl] += _k_segments(ps[sl, 0:1], ps[sl, 1:2], es, e)
    out = np.empty_like(w)
    out[order] = w
    if es.curves and with_curves:
        out += _curves_winding(p, es)[0]
    return out


def _winding_angle(p: np.ndarray, es: _EdgeSet) -> np.ndarray:
    total = np.zeros(len(p))
    turns = np.zeros(len(p), dtype=np.int64)
    for sl, e in _blocks(len(p), es.m):
        t, k = _k_angle(p[sl, 0:1], p[sl, 1:2], es, e)
        total[sl] += t
        turns[sl] += k
    out = np.rint(total / TWO_PI).astype(np.int64) + turns
    if es.curves:
        out += _curves_winding(p, es)[0]
    return out


def _distance(p: np.ndarray, es: _EdgeSet) -> np.ndarray:
    """Exact distance to the nearest edge (all edges)."""
    d2 = np.full(len(p), np.inf)
    for sl, e in _blocks(len(p), len(es.l_ax)):
        d2[sl] = np.minimum(d2[sl], _k_line_dist2(p[sl, 0:1], p[sl, 1:2], es, e))
    d = np.sqrt(d2)
    for sl, e in _blocks(len(p), len(es.a_ax)):
        d[sl] = np.minimum(d[sl], _k_arc_dist(p[sl, 0:1], p[sl, 1:2], es, e))
    if es.curves:
        d = _curves_distance(p, es, bound=d)
    return d


def _near(p: np.ndarray, es: _EdgeSet, tol: float) -> np.ndarray:
    """``distance to the nearest edge <= tol``, testing only edges near in v."""
    order = np.argsort(p[:, 1])
    ps = p[order]
    ys = ps[:, 1]
    d = np.full(len(p), np.inf)
    for sl, e in _y_blocks(ys, es.l_ylo, es.l_yhi, tol):
        d[sl] = np.minimum(d[sl], np.sqrt(_k_line_dist2(ps[sl, 0:1], ps[sl, 1:2], es, e)))
    for sl, e in _y_blocks(ys, es.a_ylo, es.a_yhi, tol):
        d[sl] = np.minimum(d[sl], _k_arc_dist(ps[sl, 0:1], ps[sl, 1:2], es, e))
    out = np.empty(len(p), dtype=bool)
    out[order] = d <= tol
    return out


def winding_number(points, loops, method: str = "crossing") -> np.ndarray:
    """Total winding number of ``loops`` about each point, exact for arcs.

    Parameters
    ----------
    points : (n, 2) array_like
        Query points ``s`` (any leading shape ``S + (2,)``).
    loops : Loop or sequence of Loop
        The winding numbers of several loops add up.
    method : {"crossing", "angle"}
        ``"angle"`` is the paper's Eq. 15: the sum over edges of the angle
        ``atan2((p_i - s) x (p_{i+1} - s), (p_i - s) . (p_{i+1} - s))``
        divided by 2π and rounded, where an arc contributes its exact swept
        angle (from inside its circle ``D mod 2π`` for a CCW arc,
        ``-((-D) mod 2π)`` for a CW one, ``D`` the chord's angle; else the
        chord's principal value). ``"crossing"`` (default, faster, no
        trigonometry) counts signed crossings of a horizontal ray with the
        edges and chords (half-open in v, so vertices count once), plus
        ``sign(b)`` for each arc whose circular segment strictly contains
        ``s``. Both give the same integer off the boundary.

    Returns
    -------
    (n,) ndarray of int64
        Winding numbers (shape ``S``). A point exactly *on* a boundary has no
        winding number: the value returned there is one of the neighbouring
        values, not a classification. Use :meth:`Region.contains`, which
        tests the boundary band first.

    Notes
    -----
    Work is done in blocks of at most ``CHUNK_ELEMENTS`` (points x edges)
    elements. The crossing method sorts the points by v and, per chunk, only
    looks at edges whose v-extent meets the chunk's.
    """
    p, shape = _as_points(points, "points")
    es = _EdgeSet(_as_loops(loops))
    if method not in ("crossing", "angle"):
        raise GeometryError(f"must be 'crossing' or 'angle' (got {method!r})", "method")
    out = np.zeros(len(p), dtype=np.int64)
    if es.m:
        # outside the exact bounding box every winding number is 0
        sel = np.flatnonzero(_in_box(p, es.bbox))
        kernel = _winding_crossing if method == "crossing" else _winding_angle
        out[sel] = kernel(p[sel], es)
    return out.reshape(shape)


def boundary_distance(points, loops) -> np.ndarray:
    """Distance in the parameter plane from each point to the nearest loop edge.

    Parameters
    ----------
    points : (n, 2) array_like
        Query points (any leading shape ``S + (2,)``).
    loops : Loop or sequence of Loop

    Returns
    -------
    (n,) ndarray
        Distance to the nearest edge (shape ``S``): the segment distance for
        straight edges; for arcs ``| |s - c| - r |`` when the radial
        projection of ``s`` onto the circle lies on the arc (tested by the
        side of the chord it falls on), else the distance to the nearer
        endpoint. ``inf`` without edges.
    """
    p, shape = _as_points(points, "points")
    es = _EdgeSet(_as_loops(loops))
    return _distance(p, es).reshape(shape)


# ---------------------------------------------------------------------------
# sector, combination, substitution
# ---------------------------------------------------------------------------
def in_sector(points, center, p1, p5) -> np.ndarray:
    """The paper's sector test (Eq. 16–17).

    The sector has center ``c``, starts at ``p1`` and sweeps
    counter-clockwise to the direction of ``p5``; its radius is
    ``|p1 - c|``.

    Parameters
    ----------
    points : (n, 2) array_like
        Query points ``s`` (any leading shape ``S + (2,)``).
    center, p1, p5 : (2,) array_like

    Returns
    -------
    (n,) ndarray of bool
        ``0 < beta1 < beta2`` and ``|s - c| < |p1 - c|``, with ``beta1`` the
        counter-clockwise angle in ``[0, 2 pi)`` from ``p1 - c`` to ``s - c``
        and ``beta2`` that from ``p1 - c`` to ``p5 - c``.
    """
    s, shape = _as_points(points, "points")
    c = _as_point(center, "center")
    v1 = _as_point(p1, "p1") - c
    v5 = _as_point(p5, "p5") - c
    r1 = float(np.hypot(*v1))
    if r1 <= TOL.zero:
        raise GeometryError("p1 coincides with the center (zero radius)", "p1")
    if float(np.hypot(*v5)) <= TOL.zero:
        raise GeometryError("p5 coincides with the center (no direction)", "p5")

    def ccw_angle(v: np.ndarray) -> np.ndarray:
        return np.mod(np.arctan2(v1[0] * v[..., 1] - v1[1] * v[..., 0],
                                 v1[0] * v[..., 0] + v1[1] * v[..., 1]), TWO_PI)

    vs = s - c
    beta1 = ccw_angle(vs)
    beta2 = ccw_angle(v5)
    inside = (beta1 > 0) & (beta1 < beta2) & (np.hypot(vs[:, 0], vs[:, 1]) < r1)
    return inside.reshape(shape)


def _indicators(values, parameter: str) -> list[np.ndarray]:
    if isinstance(values, np.ndarray):
        values = np.atleast_2d(values)
    out = []
    for z in values:
        a = np.asarray(z)
        if a.dtype != bool:
            if not np.issubdtype(a.dtype, np.number) or not np.all((a == 0) | (a == 1)):
                raise GeometryError("indicator values must be 0 or 1 (or bool)", parameter)
        out.append(a.astype(bool))
    return out


def combined_indicator(positive, negative=()) -> np.ndarray:
    """Product indicator Π = ∏_k ζ_k ∏_l (1 − ζ_l) (Eq. 11–14).

    Parameters
    ----------
    positive : sequence of (n,) array_like
        Indicators ζ_k (bool or 0/1) of the positive entities; a 2-D array is
        read as one indicator per row.
    negative : sequence of (n,) array_like
        Indicators ζ_l of the negative entities (holes).

    Returns
    -------
    (n,) ndarray of int
        1 where the point is in every positive entity and in no negative
        one — interference — else 0.
    """
    pos = _indicators(positive, "positive")
    neg = _indicators(negative, "negative")
    if not pos and not neg:
        raise GeometryError("needs at least one indicator", "positive")
    try:
        shape = np.broadcast_shapes(*(z.shape for z in pos + neg))
    except ValueError:
        raise GeometryError("indicator arrays have different shapes", "positive") from None
    out = np.ones(shape, dtype=bool)
    for z in pos:
        out &= z
    for z in neg:
        out &= ~z
    return out.astype(np.int64)


def sine_substitution(lo, hi) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Coefficients of ``u = a + b sin(lambda)`` for ``lo <= u <= hi`` (Eq. 7).

    Parameters
    ----------
    lo, hi : float or array_like
        Bounds (broadcast), finite, ``lo < hi``.

    Returns
    -------
    a, b : float or ndarray
        ``a = (hi + lo) / 2``, ``b = (hi - lo) / 2``.
    """
    lo_a = np.asarray(lo, dtype=float)
    hi_a = np.asarray(hi, dtype=float)
    if not (np.all(np.isfinite(lo_a)) and np.all(np.isfinite(hi_a))):
        raise GeometryError("range bounds must be finite", "range")
    if not np.all(lo_a < hi_a):
        raise GeometryError("range needs lo < hi", "range")
    a = 0.5 * (hi_a + lo_a)
    b = 0.5 * (hi_a - lo_a)
    if a.ndim == 0:
        return float(a), float(b)
    return a, b


def to_sine(u, lo, hi) -> np.ndarray:
    """``lambda = arcsin((u - a) / b)`` in ``[-pi/2, pi/2]``, ``u`` clipped to the range."""
    a, b = sine_substitution(lo, hi)
    return np.arcsin(np.clip((np.asarray(u, dtype=float) - a) / b, -1.0, 1.0))


def from_sine(lam, lo, hi) -> np.ndarray:
    """``u = a + b sin(lambda)``."""
    a, b = sine_substitution(lo, hi)
    return a + b * np.sin(np.asarray(lam, dtype=float))


# ---------------------------------------------------------------------------
# Region
# ---------------------------------------------------------------------------
class Region:
    """A region of the (u, v) plane: box constraints and/or loops.

    Parameters
    ----------
    u_range, v_range : (2,) array_like, optional
        ``(lo, hi)`` with finite ``lo < hi``; None leaves the direction
        unbounded (by the ranges).
    loops : sequence of Loop
        Boundary loops, combined by the even-odd rule. Where both ranges and
        loops are given the region is their intersection.

    Raises
    ------
    GeometryError
        Naming ``"uRange"`` / ``"vRange"`` for a bad range, ``"loops"`` for
        something that is not a Loop.
    """

    __slots__ = ("_edges", "_loops", "_u", "_v")

    def __init__(self, u_range=None, v_range=None, loops: Iterable[Loop] = ()):
        self._u = _as_range(u_range, "uRange")
        self._v = _as_range(v_range, "vRange")
        self._loops = tuple(_as_loops(loops))
        self._edges: _EdgeSet | None = None

    @classmethod
    def from_arrays(cls, points, counts, bulges=None, u_range=None, v_range=None,
                    curves=None) -> Region:
        """Build from the scene contract's flat loop arrays.

        Parameters
        ----------
        points : (N, 2) array_like
            ``loops:points``, every loop's vertices in turn.
        counts : (L,) array_like of int
            ``loops:counts``, positive vertex counts summing to ``N``.
        bulges : (N,) array_like, optional
            ``loops:bulges``, one per vertex.
        u_range, v_range : (2,) array_like, optional
        curves : sequence of (NurbsCurve or None), optional
            One item per vertex (global index, like ``bulges``): the curve of
            the edge starting there, or None.
        """
        try:
            p = np.array(points, dtype=float)
        except (TypeError, ValueError):
            raise GeometryError("must be an array of numbers", "loops:points") from None
        if p.size == 0:
            p = p.reshape(0, 2)
        if p.ndim != 2 or p.shape[1] != 2:
            raise GeometryError(f"must have shape (N, 2) (got {p.shape})", "loops:points")
        if not np.all(np.isfinite(p)):
            raise GeometryError("must be finite (NaN or infinity found)", "loops:points")
        c = np.asarray(counts)
        if c.ndim != 1:
            raise GeometryError(f"must have shape (L,) (got {c.shape})", "loops:counts")
        if c.size and (c.dtype == bool or not np.issubdtype(c.dtype, np.number)):
            raise GeometryError("must be integers", "loops:counts")
        cf = c.astype(float)
        if not np.all(np.isfinite(cf)) or not np.all(cf == np.round(cf)):
            raise GeometryError(f"must be integers (got {c.tolist()})", "loops:counts")
        c = cf.astype(np.int64)
        if np.any(c <= 0):
            raise GeometryError(f"must be positive (got {c.tolist()})", "loops:counts")
        if int(c.sum()) != len(p):
            raise GeometryError(
                f"must sum to the number of points ({int(c.sum())} != {len(p)})",
                "loops:counts")
        if bulges is not None:
            try:
                b = np.array(bulges, dtype=float)
            except (TypeError, ValueError):
                raise GeometryError("must be an array of numbers", "loops:bulges") from None
            if b.ndim != 1 or len(b) != len(p):
                raise GeometryError(
                    f"needs one bulge per point ({len(p)} points, shape {b.shape})",
                    "loops:bulges")
        else:
            b = np.zeros(len(p))
        if curves is not None:
            try:
                cv = list(curves)
            except TypeError:
                raise GeometryError("curves must be a sequence", "loops:curveEdges") from None
            if len(cv) != len(p):
                raise GeometryError(f"needs one item (a curve or None) per point ({len(p)} "
                                    f"points, {len(cv)} items)", "loops:curveEdges")
        else:
            cv = None
        starts = np.cumsum(c) - c
        loops = []
        for i, (s0, k) in enumerate(zip(starts.tolist(), c.tolist(), strict=True)):
            try:
                loops.append(Loop(p[s0:s0 + k], b[s0:s0 + k],
                                  None if cv is None else cv[s0:s0 + k]))
            except GeometryError as exc:
                raise GeometryError(f"loop {i}: {exc.message}", exc.parameter) from None
        return cls(u_range, v_range, loops)

    # properties ------------------------------------------------------------
    @property
    def u_range(self) -> tuple[float, float] | None:
        """``(lo, hi)`` or None."""
        return self._u

    @property
    def v_range(self) -> tuple[float, float] | None:
        """``(lo, hi)`` or None."""
        return self._v

    @property
    def loops(self) -> tuple[Loop, ...]:
        """The boundary loops."""
        return self._loops

    @property
    def has_loops(self) -> bool:
        """True for the paper's Type II (boundary loops)."""
        return bool(self._loops)

    def __repr__(self) -> str:
        return (f"Region(u_range={self._u}, v_range={self._v}, "
                f"loops={len(self._loops)})")

    def _edge_set(self) -> _EdgeSet:
        if self._edges is None:
            self._edges = _EdgeSet(self._loops)
        return self._edges

    @property
    def edges(self) -> Edges:
        """Every loop edge, loop after loop, as one :class:`~entities.edges.Edges`
        (the loops' own arrays, gathered once and cached). Curve edges are
        flagged chords there (:attr:`Edges.curve`): see :attr:`curves`."""
        return self._edge_set().edges

    @property
    def crossing_rows(self) -> tuple[tuple[float, float, float, float], np.ndarray, np.ndarray]:
        """The loops' box, edge rows and arc rows of the containment test
        (:meth:`contains`), as float tables a compiled kernel can run the
        same test on (see ``_EdgeSet.rows``; cached)."""
        return self._edge_set().rows

    @property
    def curves(self) -> tuple[NurbsCurve | None, ...]:
        """One item per edge of :attr:`edges`: the NURBS curve of a curve edge, else None."""
        return tuple(c for lp in self._loops for c in lp.curves)

    @property
    def has_curves(self) -> bool:
        """True when some loop has a NURBS curve edge."""
        return any(lp.has_curves for lp in self._loops)

    def bbox(self) -> tuple[float, float, float, float]:
        """Tightest known rectangle ``(u0, u1, v0, v1)`` containing the region.

        The ranges intersected with the loops' exact bounding box; ``±inf``
        on an unbounded side. ``u0 > u1`` (or ``v0 > v1``) when the ranges and
        the loops do not overlap, i.e. the region is empty.
        """
        u0, u1 = self._u if self._u is not None else (-np.inf, np.inf)
        v0, v1 = self._v if self._v is not None else (-np.inf, np.inf)
        if self._loops:
            lu0, lu1, lv0, lv1 = self._edge_set().bbox
            u0, u1, v0, v1 = max(u0, lu0), min(u1, lu1), max(v0, lv0), min(v1, lv1)
        return float(u0), float(u1), float(v0), float(v1)

    # queries ---------------------------------------------------------------
    def _rect_signed_distance(self, p: np.ndarray) -> np.ndarray:
        """Signed distance to the range rectangle (< 0 inside); -inf without ranges."""
        n = len(p)
        if self._u is None and self._v is None:
            return np.full(n, -np.inf)
        out_sq = np.zeros(n)
        inner = np.full(n, np.inf)
        for rng, x in ((self._u, p[:, 0]), (self._v, p[:, 1])):
            if rng is None:
                continue
            lo, hi = rng
            below, above = lo - x, x - hi
            gap = np.maximum(np.maximum(below, above), 0.0)
            out_sq += gap * gap
            inner = np.minimum(inner, np.minimum(-below, -above))
        return np.where(out_sq > 0, np.sqrt(out_sq), -np.maximum(inner, 0.0))

    def winding(self, uv, method: str = "crossing") -> np.ndarray:
        """Total winding number of the region's loops about ``uv`` ``(n, 2)`` -> ``(n,)``."""
        return winding_number(uv, self._loops, method)

    def boundary_distance(self, uv) -> np.ndarray:
        """Distance from ``uv`` ``(n, 2)`` to the nearest constraint boundary ``(n,)``.

        The nearer of any loop edge and the range rectangle's sides (the
        rectangle's perimeter; the two lines ``u = lo``, ``u = hi`` when only
        ``u_range`` is given). This is the distance to the region's boundary
        wherever the constraints do not cut each other off, and never more
        than it. ``inf`` for the unbounded plane.
        """
        p, shape = _as_points(uv, "uv")
        d = np.abs(self._rect_signed_distance(p))
        if self._loops:
            d = np.minimum(d, _distance(p, self._edge_set()))
        return d.reshape(shape)

    def contains(self, uv, boundary: str = "closed", tol: float = TOL.param) -> np.ndarray:
        """Classify points as in the region, boundary band first.

        Parameters
        ----------
        uv : (n, 2) array_like
            Points of the parameter plane (any leading shape ``S + (2,)``).
        boundary : {"closed", "open"}
            Whether points within ``tol`` of the boundary are inside
            (``"closed"``, positive entities) or outside (``"open"``, negative
            entities). See the module docstring.
        tol : float
            Width of the boundary band.

        Returns
        -------
        (n,) ndarray of bool
            Shape ``S``.
        """
        if boundary not in ("closed", "open"):
            raise GeometryError(f"must be 'closed' or 'open' (got {boundary!r})", "boundary")
        tol = float(tol)
        if not (np.isfinite(tol) and tol >= 0):
            raise GeometryError(f"must be a finite number >= 0 (got {tol!r})", "tol")
        closed = boundary == "closed"
        p, shape = _as_points(uv, "uv")
        sd = self._rect_signed_distance(p)
        ok = sd <= tol if closed else sd < -tol
        if self._loops:
            es = self._edge_set()
            # beyond the loops' box padded by tol: outside every loop, off the band
            sel = np.flatnonzero(ok & _in_box(p, es.bbox, tol))
            ok[:] = False
            # a circle's or convex polygon's points off the band in closed
            # form (padded for round-off): the general test only for the rest
            sure = es.definite(p[sel], 2.0 * tol + 1e-12 * (1.0 + np.abs(es.bbox).max())) \
                if len(sel) else None
            if sure is not None:
                ok[sel[sure[0]]] = True
                sel = sel[~(sure[0] | sure[1])]
            if len(sel):
                ps = p[sel]
                on = _near(ps, es, tol)
                wn = _winding_crossing(ps, es, with_curves=False)
                if es.curves:
                    dw, dn = _curves_winding(ps, es, tol)
                    wn += dw
                    on |= dn
                odd = (wn & 1).astype(bool)
                ok[sel] = np.where(on, closed, odd)
        return ok.reshape(shape)
