"""NURBS: rational and non-rational B-spline curves and surfaces, exactly.

A B-spline of degree ``p`` with ``n`` control values has a flat knot vector
of ``n + p + 1`` non-decreasing knots (the STEP/OCCT knots with their
multiplicities expanded, the USD ``uKnots``); its domain is
``[t_p, t_n]``. A *periodic* direction is one whose two domain ends meet
(USD's ``periodic`` form repeats the first ``p`` control values at the end;
a clamped closed net meets with C0 only): evaluation wraps parameters by the
period ``t_n - t_p``.

Every non-empty span is converted once, in homogeneous coordinates
``(w P, w)`` and in its local parameter ``s in [0, 1]``, to its Bezier net
(:class:`Basis` ``bernstein``, the Cox–de Boor recursion in the Bernstein
basis: sums of non-negative terms) and to the power basis (``coefficients``).
From those:

- points and partial derivatives of any order, from the Bezier nets with
  Bernstein derivative weights (a value is a short sum of bounded terms:
  ~1e-15 relative at degree 10, where the power basis loses ~1e-11), by the
  quotient rule for rational nets (Leibniz's formula in two variables);
- extents: the restriction to any parameter sub-rectangle of a span is
  re-expressed exactly as a rational Bezier patch (from the power
  coefficients), whose Euclidean control points bound it (the convex-hull
  property; weights > 0), with the rounding of the re-expression allowed
  for. Smaller rectangles give tighter bounds, which is the subdivision
  search's refinement.
"""

from __future__ import annotations

from functools import cache
from math import comb, factorial

import numpy as np

from .errors import GeometryError
from .surface import Surface, as_directions, as_rects

__all__ = ["Basis", "Nurbs", "NurbsCurve"]

_ROUND = 64.0 * np.finfo(float).eps
_CHUNK = 8192
_CLOSED = 1e-9
# Pieces of a curve at most held at once while tightening its box.
_MAX_PIECES = 512
_CACHED = 1 << 17      # largest net array (floats, 1 MiB) kept by Nurbs._nets, two sets


def _integer(value, parameter: str, least: int) -> int:
    try:
        k = int(value)
    except (TypeError, ValueError):
        raise GeometryError(f"must be an integer (got {value!r})", parameter) from None
    if k != value or k < least:
        raise GeometryError(f"must be an integer >= {least} (got {value!r})", parameter)
    return k


@cache
def _bern_inv(p: int) -> np.ndarray:
    """Power coefficients on [0, 1] -> Bezier control values (degree p)."""
    return np.array([[comb(k, a) / comb(p, a) if a <= k else 0.0 for a in range(p + 1)]
                     for k in range(p + 1)])


@cache
def _restrict_tables(p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The degree-p constants of :func:`_restrict` (binomials, mask, exponents)."""
    i = np.arange(p + 1)
    binom = np.array([[float(comb(k, a)) for k in range(p + 1)] for a in range(p + 1)])
    upper = i[:, None] <= i[None, :]
    exp = np.where(upper, i[None, :] - i[:, None], 0)
    return binom * upper, exp, i[None, :, None], _bern_inv(p)


def _restrict(lo: np.ndarray, hi: np.ndarray, p: int) -> np.ndarray:
    """``(m, p+1, p+1)`` maps from power coefficients on [0, 1] to the Bezier
    control values of the restriction to ``[lo, hi]`` (``s = lo + (hi - lo) s'``)."""
    binom, exp, i, inv = _restrict_tables(p)
    h = (hi - lo)[:, None, None]
    t = binom * lo[:, None, None] ** exp * h ** i
    return inv @ t


@cache
def _binomials(d: int) -> np.ndarray:
    return np.array([float(comb(d, k)) for k in range(d + 1)])


@cache
def _table_plan(p: int, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The constants of :meth:`Basis.derivative_table`: for r = 0..order the
    Bernstein polynomials ``C(d, k) s^k (1-s)^(d-k)`` of degree d = p - r
    (column gathers ``ks``, ``ds`` and the binomials, stacked), and the block
    matrix taking them to the weights of the p + 1 Bezier coefficients: the
    r-th derivative of ``sum b_k B^p_k`` is ``p!/(p-r)! sum_j (Δ^r b)_j
    B^(p-r)_j``, with the forward differences ``(Δb)_j = b_(j+1) - b_j``."""
    ks, ds, binom, M = [], [], [], []
    for r in range(min(order, p) + 1):
        d = p - r
        k = np.arange(d + 1)
        ks.append(k)
        ds.append(d - k)
        binom.append(_binomials(d))
        D = np.eye(p + 1)
        for _ in range(r):
            D = D[1:] - D[:-1]
        block = np.zeros((d + 1, order + 1, p + 1))
        block[:, r, :] = D * (factorial(p) / factorial(d))
        M.append(block.reshape(d + 1, -1))
    return (np.concatenate(ks), np.concatenate(ds), np.concatenate(binom), np.vstack(M))


def _reduce(values: np.ndarray, owner: np.ndarray, n: int, ufunc) -> np.ndarray:
    """``ufunc`` (np.minimum / np.maximum) of the rows of ``values`` per owner
    ``0..n-1``; ``owner`` is sorted and names every owner (one reduceat), else
    the unbuffered ``ufunc.at``."""
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    if len(starts) == n and (n == 0 or owner[-1] == n - 1):
        return ufunc.reduceat(values, starts, axis=0) if n else values[:0]
    fill = np.inf if ufunc is np.minimum else -np.inf
    out = np.full((n, *values.shape[1:]), fill)
    ufunc.at(out, owner, values)
    return out


class Basis:
    """One direction of a B-spline: degree, flat knots, spans as polynomials.

    Attributes
    ----------
    degree : int
    knots : (n + p + 1,) ndarray
    count : int
        Number of control values ``n``.
    periodic : bool
    breaks : (m + 1,) ndarray
        The distinct knots of the domain: span ``j`` is ``[breaks[j], breaks[j+1]]``.
    first : (m,) ndarray
        Index of the first control value acting on each span.
    coefficients : (m, p+1, p+1) ndarray
        ``[span, a, i]``: power coefficient of ``s^i`` of the a-th basis
        function acting on the span, in the local ``s in [0, 1]``.
    """

    def __init__(self, degree, knots, count: int, periodic: bool = False,
                 names: tuple[str, str] = ("degree", "knots")):
        p = _integer(degree, names[0], 1)
        try:
            t = np.array(knots, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise GeometryError("must be an array of numbers", names[1]) from None
        if not np.all(np.isfinite(t)):
            raise GeometryError("must be finite (NaN or infinity found)", names[1])
        if count < p + 1:
            raise GeometryError(f"a degree-{p} B-spline needs at least {p + 1} control values "
                                f"along this direction (got {count})", names[1])
        if len(t) != count + p + 1:
            raise GeometryError(f"needs {count + p + 1} knots for {count} control values of "
                                f"degree {p} (got {len(t)})", names[1])
        if np.any(np.diff(t) < 0):
            i = int(np.argmax(np.diff(t) < 0))
            raise GeometryError(f"must be non-decreasing (knot {i + 1} = "
                                f"{float(t[i + 1]):.17g} < {float(t[i]):.17g})", names[1])
        inner = t[p + 1:count]
        if len(inner):
            _, mult = np.unique(inner, return_counts=True)
            if mult.max() > p:
                raise GeometryError(f"an interior knot repeats {int(mult.max())} times, more "
                                    f"than the degree {p}", names[1])
        lo, hi = t[p], t[count]
        if not hi > lo:
            raise GeometryError(f"the domain [{float(lo):.17g}, {float(hi):.17g}] is empty",
                                names[1])
        self.degree, self.knots, self.count, self.periodic = p, t, count, bool(periodic)
        j = np.flatnonzero(t[p:count] < t[p + 1:count + 1]) + p     # non-empty spans
        self.breaks = np.append(t[j], t[count])
        self.first = j - p
        self.coefficients = np.stack([self._span(int(k)) for k in j])
        self.bernstein = np.stack([self._bernstein(int(k)) for k in j])

    def _span(self, j: int) -> np.ndarray:
        """Cox–de Boor on polynomials of the span ``[t_j, t_j+1]``, ``u = t_j + h s``."""
        t, p = self.knots, self.degree
        h = t[j + 1] - t[j]
        # N[i] for i = j - k .. j at level k, as coefficient rows of s^0..s^p
        N = np.zeros((1, p + 1))
        N[0, 0] = 1.0
        for k in range(1, p + 1):
            new = np.zeros((k + 1, p + 1))
            for a in range(k + 1):
                i = j - k + a
                acc = np.zeros(p + 1)
                if a >= 1:           # (u - t_i) / (t_{i+k} - t_i) N_{i,k-1}
                    den = t[i + k] - t[i]
                    if den > 0:
                        prev = N[a - 1]
                        acc += (t[j] - t[i]) / den * prev
                        acc[1:] += h / den * prev[:-1]
                if a <= k - 1:       # (t_{i+k+1} - u) / (t_{i+k+1} - t_{i+1}) N_{i+1,k-1}
                    den = t[i + k + 1] - t[i + 1]
                    if den > 0:
                        prev = N[a]
                        acc += (t[i + k + 1] - t[j]) / den * prev
                        acc[1:] -= h / den * prev[:-1]
                new[a] = acc
            N = new
        return N

    def _bernstein(self, j: int) -> np.ndarray:
        """The same recursion in the Bernstein basis of the span: ``[a, k]`` is
        the k-th Bezier coefficient of the a-th basis function. Each level
        multiplies by a linear factor ``α (1 - s) + β s`` with α, β >= 0 on the
        span, which degree elevation turns into sums of non-negative terms: no
        cancellation, unlike the power basis (whose coefficients reach
        ``C(p, p/2)^2`` and lose digits at high degree)."""
        t, p = self.knots, self.degree
        N = np.ones((1, 1))
        for k in range(1, p + 1):
            e = np.arange(k + 1)
            down, up = (k - e) / k, e / k            # elevation weights of c_e, c_{e-1}
            new = np.zeros((k + 1, k + 1))
            for a in range(k + 1):
                i = j - k + a
                acc = np.zeros(k + 1)
                for prev, num0, num1, den in (
                        (N[a - 1] if a >= 1 else None, t[j] - t[i], t[j + 1] - t[i],
                         t[i + k] - t[i]),
                        (N[a] if a <= k - 1 else None, t[i + k + 1] - t[j],
                         t[i + k + 1] - t[j + 1], t[i + k + 1] - t[i + 1])):
                    if prev is None or not den > 0:
                        continue
                    al, be = num0 / den, num1 / den
                    acc[:k] += down[:k] * al * prev
                    acc[1:] += up[1:] * be * prev
                new[a] = acc
            N = new
        return N

    def derivative_table(self, s: np.ndarray, order: int) -> np.ndarray:
        """Weights of the span's Bezier coefficients in ``d^r/ds^r`` for
        r = 0..order, ``(order+1, n, p+1)``: the Bernstein polynomials of
        degree p - r times the r-th forward differences (times p!/(p-r)!), so
        a value is a short sum of bounded terms (a parameter far outside the
        domain overflows to inf, which callers see as non-finite values)."""
        p = self.degree
        s = np.asarray(s, dtype=float).reshape(-1)
        n = len(s)
        with np.errstate(over="ignore", invalid="ignore"):
            if n <= 64:
                # few points: a fixed handful of operations (one small product)
                ks, ds, binom, M = _table_plan(p, order)
                e = np.arange(p + 1)
                B = binom * (s[:, None] ** e)[:, ks] * ((1.0 - s)[:, None] ** e)[:, ds]
                W = (B @ M).reshape(n, order + 1, p + 1)
                return np.ascontiguousarray(W.transpose(1, 0, 2))
            # many: elementwise only (a threaded BLAS product of this shape
            # costs more than it saves on a shared machine)
            out = np.zeros((order + 1, n, p + 1))
            S, C = np.empty((n, p + 1)), np.empty((n, p + 1))      # s^k, (1 - s)^k
            S[:, 0] = C[:, 0] = 1.0
            t = 1.0 - s
            for k in range(1, p + 1):
                np.multiply(S[:, k - 1], s, out=S[:, k])
                np.multiply(C[:, k - 1], t, out=C[:, k])
            for r in range(min(order, p) + 1):
                d = p - r
                W = _binomials(d) * S[:, :d + 1] * C[:, d::-1]      # B^d_k(s), (n, d+1)
                for e in range(d + 1, p + 1):
                    # d/ds sum b_k B^e_k = e sum (b_(k+1) - b_k) B^(e-1)_k: the
                    # weight of b_k is B^(e-1)_(k-1) - B^(e-1)_k
                    V = np.zeros((n, e + 1))
                    V[:, 1:] = W
                    V[:, :-1] -= W
                    W = V
                out[r] = W * (factorial(p) / factorial(d)) if r else W
            return out

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.breaks[0]), float(self.breaks[-1])

    @property
    def period(self) -> float | None:
        lo, hi = self.domain
        return hi - lo if self.periodic else None

    @property
    def spans(self) -> int:
        return len(self.first)

    def locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Span index, local parameter ``s`` and span length of parameters ``t``
        (wrapped by the period; elsewhere the end spans extend polynomially)."""
        lo, hi = self.domain
        t = np.asarray(t, dtype=float)
        if self.periodic:
            # wrap only outside the domain: t = hi is the end of the last span
            # (the closure checks compare it with t = lo)
            t = np.where((t < lo) | (t > hi), lo + np.mod(t - lo, hi - lo), t)
        j = np.searchsorted(self.breaks, t, side="right") - 1
        j = np.minimum(np.maximum(j, 0), self.spans - 1)
        h = self.breaks[j + 1] - self.breaks[j]
        return j, (t - self.breaks[j]) / h, h

    def pieces(self, lo, hi) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The spans covered by intervals ``[lo_k, hi_k]``: rows ``(k, span,
        s0, s1)`` in the spans' local parameters, sorted by k. A periodic
        direction wraps (an interval may cross the seam, at most one period);
        elsewhere an interval is clipped to the domain."""
        lo = np.asarray(lo, dtype=float).reshape(-1)
        hi = np.asarray(hi, dtype=float).reshape(-1)
        d0, d1 = self.domain
        idx = np.arange(len(lo))
        if self.periodic:
            per = d1 - d0
            shift = np.floor((lo - d0) / per) * per
            a, b = lo - shift, hi - shift
            a = np.minimum(a, d1)
            cross = b > d1
            idx = np.concatenate([idx, idx[cross]])
            a, b = (np.concatenate([a, np.full(cross.sum(), d0)]),
                    np.concatenate([np.minimum(b, d1), np.minimum(b[cross] - per, d1)]))
        else:
            a, b = np.clip(lo, d0, d1), np.clip(hi, d0, d1)
        brk = self.breaks
        j0 = np.clip(np.searchsorted(brk, a, side="right") - 1, 0, self.spans - 1)
        j1 = np.clip(np.searchsorted(brk, b, side="left") - 1, 0, self.spans - 1)
        j1 = np.maximum(j1, j0)
        cnt = j1 - j0 + 1
        rows = np.repeat(np.arange(len(a)), cnt)
        span = j0[rows] + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        h = brk[span + 1] - brk[span]
        s0 = np.clip((a[rows] - brk[span]) / h, 0.0, 1.0)
        s1 = np.clip((b[rows] - brk[span]) / h, 0.0, 1.0)
        k = idx[rows]
        order = np.argsort(k, kind="stable")
        return k[order], span[order], s0[order], s1[order]


def _homogeneous(points, weights, shape: tuple[int, ...], names: tuple[str, str]
                 ) -> np.ndarray:
    """Control points and weights as ``shape + (dim + 1,)`` ``(w P, w)``."""
    try:
        P = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be an array of points", names[0]) from None
    n = int(np.prod(shape))
    dim = P.shape[-1] if P.ndim >= 2 else 0
    if P.ndim < 2 or P.size != n * dim or dim not in (2, 3):
        raise GeometryError(f"must hold {n} control points of 2 or 3 coordinates "
                            f"(got shape {P.shape})", names[0])
    P = P.reshape((*shape, dim))
    if not np.all(np.isfinite(P)):
        raise GeometryError("must be finite (NaN or infinity found)", names[0])
    if weights is None or np.size(weights) == 0:
        w = np.ones(shape)
    else:
        try:
            w = np.array(weights, dtype=float)
        except (TypeError, ValueError):
            raise GeometryError("must be an array of numbers", names[1]) from None
        if w.size != n:
            raise GeometryError(f"needs one weight per control point ({n}; got {w.size})",
                                names[1])
        w = w.reshape(shape)
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise GeometryError("every weight must be finite and > 0", names[1])
    return np.concatenate([P * w[..., None], w[..., None]], axis=-1)


@cache
def _keys(order: int) -> tuple[tuple[int, int], ...]:
    """``(a, b)`` with ``a + b <= order``, by total order then a descending:
    ``(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), ...``."""
    return tuple((a, t - a) for t in range(order + 1) for a in range(t, -1, -1))


def _quotient(A: dict, order: int, two: bool) -> dict:
    """Derivatives of ``x = A[:-1] / A[-1]`` from those of the homogeneous
    ``A`` (keys ``(a, b)``; one-variable when not ``two``), Leibniz's rule."""
    w = A[(0, 0)][:, -1:]
    X = {}
    keys = _keys(order) if two else [(a, 0) for a in range(order + 1)]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # far outside the domain w may overflow: non-finite values, not warnings
        for a, b in keys:
            acc = A[(a, b)][:, :-1].copy()
            for i in range(a + 1):
                for j in range(b + 1):
                    if i or j:
                        acc -= comb(a, i) * comb(b, j) * A[(i, j)][:, -1:] * X[(a - i, b - j)]
            X[(a, b)] = acc / w
    return X


class NurbsCurve:
    """A NURBS curve in the plane or in space (``dim`` 2 or 3).

    Parameters
    ----------
    degree : int
    knots : array_like
        Flat knot vector, ``len(points) + degree + 1`` values.
    points : (n, dim) array_like
    weights : (n,) array_like, optional
        All > 0; absent: a non-rational curve.
    periodic : bool
        The curve is closed and wraps by its domain's length.
    names : tuple of str
        The contract attributes named in errors (degree, knots, points, weights).
    """

    def __init__(self, degree, knots, points, weights=None, periodic: bool = False,
                 names: tuple[str, str, str, str] = ("degree", "knots", "points", "weights")):
        try:
            n = len(points)
        except TypeError:
            raise GeometryError("must be an array of points", names[2]) from None
        self.basis = Basis(degree, knots, n, periodic, names[:2])
        self.homogeneous = _homogeneous(points, weights, (n,), names[2:])
        self.dim = self.homogeneous.shape[-1] - 1
        b = self.basis
        net = np.stack([self.homogeneous[f:f + b.degree + 1] for f in b.first])  # (m, p+1, d+1)
        self.coefficients = np.einsum("mai,mac->mic", b.coefficients, net)
        self.bezier_nets = np.einsum("mak,mac->mkc", b.bernstein, net)
        if periodic:
            ends = self.points(np.array(b.domain))
            if np.linalg.norm(ends[0] - ends[1]) > _CLOSED * (1 + np.abs(ends).max()):
                raise GeometryError("a periodic curve must be closed (its two ends differ)",
                                    names[1])

    @property
    def degree(self) -> int:
        return self.basis.degree

    @property
    def knots(self) -> np.ndarray:
        return self.basis.knots

    @property
    def control_points(self) -> np.ndarray:
        h = self.homogeneous
        return h[:, :-1] / h[:, -1:]

    @property
    def weights(self) -> np.ndarray:
        return self.homogeneous[:, -1]

    @property
    def domain(self) -> tuple[float, float]:
        return self.basis.domain

    def derivatives(self, t, order: int = 1) -> list[np.ndarray]:
        """Points and derivatives ``[x, x', ...]`` up to ``order``, each ``(n, dim)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)
        j, s, h = self.basis.locate(t)
        P = self.basis.derivative_table(s, order)                # (o+1, n, p+1)
        A = np.matmul(P[:, :, None, :], self.bezier_nets[j])[:, :, 0]    # (o+1, n, d+1)
        A = A / h[None, :, None] ** np.arange(order + 1)[:, None, None]
        X = _quotient({(r, 0): A[r] for r in range(order + 1)}, order, False)
        return [X[(r, 0)] for r in range(order + 1)]

    def points(self, t) -> np.ndarray:
        return self.derivatives(t, 0)[0]

    def bezier(self, t0, t1) -> tuple[np.ndarray, np.ndarray]:
        """Rational Bezier nets of the pieces ``[t0_k, t1_k]``: the rows'
        owner k ``(r,)`` and the homogeneous control values ``(r, p+1, dim+1)``
        (each piece split at the spans it covers)."""
        k, span, s0, s1 = self.basis.pieces(t0, t1)
        M = _restrict(s0, s1, self.degree)
        return k, np.matmul(M, self.coefficients[span])

    def box(self, t0, t1) -> np.ndarray:
        """Boxes ``(n, 2 dim)`` ``[x0, x1, y0, y1, ...]`` of the curve over
        ``[t0_k, t1_k]``: never smaller than the truth (convex hull of the
        Bezier nets, with the re-expression's rounding)."""
        t0 = np.atleast_1d(np.asarray(t0, dtype=float))
        k, net = self.bezier(t0, t1)
        Q = net[..., :-1] / net[..., -1:]
        slack = _ROUND * (np.abs(Q).max(axis=1) + 1e-300) * self.degree
        lo = _reduce(Q.min(axis=1) - slack, k, len(t0), np.minimum)
        hi = _reduce(Q.max(axis=1) + slack, k, len(t0), np.maximum)
        return np.stack([lo, hi], axis=-1).reshape(len(t0), -1)

    def bounds(self, rel: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        """The curve's axis-aligned box ``(lo, hi)`` (``(dim,)`` each), tight to
        ``rel`` of its size and never smaller than the curve.

        The control hull alone can be far off (OCCT's 120-degree rational arcs
        put their middle poles at twice the radius). Here pieces are halved
        only where their certified :meth:`box` still reaches past the values
        the curve attains at the pieces' ends and midpoints by more than the
        allowance, so the work concentrates at the extremes.
        """
        lo_t, hi_t = self.domain
        t0, t1 = np.array([lo_t]), np.array([hi_t])
        P = self.points(np.linspace(lo_t, hi_t, 9))
        seen_lo, seen_hi = P.min(axis=0), P.max(axis=0)
        eps = rel * max(float(np.ptp(P, axis=0).max()), float(np.abs(P).max()), 1e-300)
        box_lo, box_hi = seen_lo.copy(), seen_hi.copy()
        for level in range(64):
            mid = 0.5 * (t0 + t1)
            P = self.points(np.concatenate([t0, mid, t1]))
            seen_lo = np.minimum(seen_lo, P.min(axis=0))
            seen_hi = np.maximum(seen_hi, P.max(axis=0))
            b = self.box(t0, t1).reshape(len(t0), self.dim, 2)
            loose = np.any((b[..., 0] < seen_lo - eps) | (b[..., 1] > seen_hi + eps), axis=1)
            if level == 63 or 2 * loose.sum() > _MAX_PIECES:
                loose[:] = False    # the hulls do not close in (rounding): take them
            box_lo = np.minimum(box_lo, b[~loose, :, 0].min(axis=0, initial=np.inf))
            box_hi = np.maximum(box_hi, b[~loose, :, 1].max(axis=0, initial=-np.inf))
            if not loose.any():
                break
            t0, t1, mid = t0[loose], t1[loose], mid[loose]
            t0, t1 = np.concatenate([t0, mid]), np.concatenate([mid, t1])
        return np.minimum(box_lo, seen_lo), np.maximum(box_hi, seen_hi)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NurbsCurve):
            return NotImplemented
        return (self.degree == other.degree and self.basis.periodic == other.basis.periodic
                and np.array_equal(self.knots, other.knots)
                and np.array_equal(self.homogeneous, other.homogeneous))

    def __hash__(self) -> int:
        return hash((self.degree, len(self.knots)))

    def __repr__(self) -> str:
        return (f"NurbsCurve(degree={self.degree}, {len(self.homogeneous)} points, "
                f"{self.basis.spans} spans)")


class Nurbs(Surface):
    """A (rational) B-spline surface of any degrees, spans and periodicity.

    Parameters
    ----------
    u_degree, v_degree : int
    u_knots, v_knots : array_like
        Flat knot vectors (``nu + p + 1`` and ``nv + q + 1`` values).
    control_points : (nu, nv, 3) or (nu * nv, 3) array_like
        The control net (the contract's ``points``), row-major: u is the row
        (slow) index, v the fast one.
    weights : (nu, nv) or (nu * nv,) array_like, optional
        All > 0; absent or empty: non-rational.
    u_periodic, v_periodic : bool
        The direction closes on itself and wraps by its domain's length.
    """

    kind = "nurbs"

    def __init__(self, u_degree, v_degree, u_knots, v_knots, control_points, weights=None,
                 u_periodic: bool = False, v_periodic: bool = False):
        try:
            P = np.array(control_points, dtype=float)
        except (TypeError, ValueError):
            raise GeometryError("must be an array of 3-vectors", "points") from None
        p = _integer(u_degree, "uDegree", 1)
        q = _integer(v_degree, "vDegree", 1)
        if P.ndim == 3:
            nu, nv = P.shape[:2]
        else:
            total = P.size // 3 if P.ndim == 2 and P.shape[-1] == 3 else -1
            nv = len(np.asarray(v_knots).reshape(-1)) - q - 1
            nu = total // nv if total > 0 and nv > 0 else -1
            if total <= 0 or nv <= 0 or nu * nv != total:
                raise GeometryError(f"{max(total, 0)} control points do not make a net of "
                                    f"rows of {nv} (len(vKnots) - vDegree - 1)", "points")
        self.u = Basis(p, u_knots, nu, u_periodic, ("uDegree", "uKnots"))
        self.v = Basis(q, v_knots, nv, v_periodic, ("vDegree", "vKnots"))
        self.homogeneous = _homogeneous(P, weights, (nu, nv), ("points", "weights"))
        if self.homogeneous.shape[-1] != 4:
            raise GeometryError("control points must have 3 coordinates", "points")
        U, V = self.u, self.v
        K = np.empty((U.spans, V.spans, p + 1, q + 1, 4))
        for a, fa in enumerate(U.first):
            for b, fb in enumerate(V.first):
                net = self.homogeneous[fa:fa + p + 1, fb:fb + q + 1]
                K[a, b] = np.einsum("ai,bj,abc->ijc", U.coefficients[a], V.coefficients[b],
                                    net)
        self.coefficients = K
        self._abs = np.abs(K)
        # the spans' homogeneous Bezier nets (non-negative combinations of the
        # control points): what evaluation uses
        KB = np.empty_like(K)
        for a, fa in enumerate(U.first):
            for b, fb in enumerate(V.first):
                net = self.homogeneous[fa:fa + p + 1, fb:fb + q + 1]
                KB[a, b] = np.einsum("ak,bl,abc->klc", U.bernstein[a], V.bernstein[b], net)
        self.bezier_nets = KB
        self._net_cache: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.periods = (U.period, V.period)
        self.default_u_range = U.domain
        self.default_v_range = V.domain
        self._rational = not np.all(self.homogeneous[..., 3] == 1.0)
        for name, basis, axis in (("uPeriodic", U, 0), ("vPeriodic", V, 1)):
            if basis.periodic:
                other = (V if axis == 0 else U).domain
                x = np.linspace(*other, 7)
                e = np.array(basis.domain)
                a = self.points(e[0], x) if axis == 0 else self.points(x, e[0])
                b = self.points(e[1], x) if axis == 0 else self.points(x, e[1])
                if np.abs(a - b).max() > _CLOSED * (1.0 + np.abs(self.net).max()):
                    raise GeometryError("a periodic direction must close: the surface at its "
                                        "two domain ends differs", name)

    # attributes of the contract ---------------------------------------------
    @property
    def u_degree(self) -> int:
        return self.u.degree

    @property
    def v_degree(self) -> int:
        return self.v.degree

    @property
    def u_knots(self) -> np.ndarray:
        return self.u.knots

    @property
    def v_knots(self) -> np.ndarray:
        return self.v.knots

    @property
    def net(self) -> np.ndarray:
        """``(nu, nv, 3)`` Euclidean control points."""
        h = self.homogeneous
        return h[..., :3] / h[..., 3:]

    @property
    def control_points(self) -> np.ndarray:
        """``(nu * nv, 3)`` Euclidean control points, row-major (u slow)."""
        return self.net.reshape(-1, 3)

    @property
    def weights(self) -> np.ndarray:
        """``(nu * nv,)`` weights, row-major."""
        return self.homogeneous[..., 3].reshape(-1)

    @property
    def u_periodic(self) -> bool:
        return self.u.periodic

    @property
    def v_periodic(self) -> bool:
        return self.v.periodic

    @property
    def rational(self) -> bool:
        return self._rational

    # evaluation ---------------------------------------------------------------
    def derivatives(self, u, v, order: int = 1) -> dict[tuple[int, int], np.ndarray]:
        """Partial derivatives ``{(a, b): d^(a+b) x / du^a dv^b}`` for
        ``a + b <= order`` at flat parameters ``(n,)``, each ``(n, 3)``."""
        u = np.asarray(u, dtype=float).reshape(-1)
        v = np.asarray(v, dtype=float).reshape(-1)
        n = len(u)
        if n <= _CHUNK:
            return self._chunk(u, v, order)
        keys = _keys(order)
        out = {k: np.empty((n, 3)) for k in keys}
        for s in range(0, n, _CHUNK):
            e = min(n, s + _CHUNK)
            X = self._chunk(u[s:e], v[s:e], order)
            for k in keys:
                out[k][s:e] = X[k]
        return out

    def _chunk(self, u: np.ndarray, v: np.ndarray, order: int) -> dict:
        """:meth:`derivatives` of one chunk: each point's span Bezier net
        ``(p+1, q+1, 4)`` contracted with the Bernstein derivative weights of u
        (one batched matmul for every order), then of v (one contraction for
        few points, else one per order pair); the quotient rule where the net
        is rational."""
        ju, su, hu = self.u.locate(u)
        jv, sv, hv = self.v.locate(v)
        m, p1, q1 = len(u), self.u.degree + 1, self.v.degree + 1
        Pu = self.u.derivative_table(su, order)                  # (o+1, m, p+1)
        Pv = self.v.derivative_table(sv, order)                  # (o+1, m, q+1)
        K = self.bezier_nets[ju, jv].reshape(m, p1, q1 * 4)
        KU = np.matmul(Pu[:, :, None, :], K).reshape(order + 1, m, q1, 4)
        r = np.arange(order + 1)
        if order:
            KU = KU / hu[None, :, None, None] ** r[:, None, None, None]
        if m <= 64:
            # few points: every order pair in one contraction (fixed cost first)
            AB = np.einsum("amjc,bmj->abmc", KU, Pv)
            if order:
                AB = AB / hv[None, None, :, None] ** r[None, :, None, None]
            A = {k: AB[k] for k in _keys(order)}
        else:
            A = {}
            for a, b in _keys(order):
                # A[a, b][m, c] = sum_j KU[a][m, j, c] Pv[b][m, j]
                x = (np.einsum("mjc,mj->mc", KU[a], Pv[b]) if q1 <= 4 else
                     np.matmul(Pv[b][:, None, :], KU[a])[:, 0])
                A[a, b] = x / hv[:, None] ** b if b else x
        if not self._rational:
            # w = 1 identically: the homogeneous partials are the partials
            return {k: x[:, :3] for k, x in A.items()}
        return _quotient(A, order, True)

    def _evaluate(self, u, v, order):
        X = self.derivatives(u, v, order)
        return [X[k] for k in _keys(order)]

    # bounds -------------------------------------------------------------------
    def _nets(self, rects) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bezier nets of every (rect, span x span) piece: owner ``(r,)``,
        homogeneous control points ``(r, (p+1)(q+1), 4)`` and their rounding
        magnitudes (same shape). The last two (small) rect sets are
        remembered: the subdivision search asks for extents along several
        direction sets of the same rects (a plane's normal, then the box
        axes)."""
        r = as_rects(rects)
        key = r.tobytes()
        hit = self._net_cache.get(key)
        if hit is not None:
            return hit
        ku, su, u0, u1 = self.u.pieces(r[:, 0], r[:, 1])
        kv, sv, v0, v1 = self.v.pieces(r[:, 2], r[:, 3])
        n = len(r)
        cu = np.bincount(ku, minlength=n)
        cv = np.bincount(kv, minlength=n)
        ou = np.cumsum(cu) - cu
        ov = np.cumsum(cv) - cv
        owner = np.repeat(np.arange(n), cu * cv)
        local = np.arange(len(owner)) - np.repeat(np.cumsum(cu * cv) - cu * cv, cu * cv)
        iu = ou[owner] + local // cv[owner]
        iv = ov[owner] + local % cv[owner]
        p1, q1 = self.u.degree + 1, self.v.degree + 1
        Mu = _restrict(u0[iu], u1[iu], self.u.degree)             # (m, a, i)
        Mv = _restrict(v0[iv], v1[iv], self.v.degree)[:, None]    # (m, 1, b, j)
        m = len(owner)
        spans = (su[iu], sv[iv])

        def through(Mu, K, Mv):
            # net[r, a, b, c] = sum_ij Mu[r, a, i] K[r, i, j, c] Mv[r, b, j]
            T = np.matmul(Mu, K[spans].reshape(m, p1, -1)).reshape(m, p1, q1, 4)
            return np.matmul(Mv, T).reshape(m, -1, 4)

        out = (owner, through(Mu, self.coefficients, Mv),
               through(np.abs(Mu), self._abs, np.abs(Mv)))
        if out[1].size <= _CACHED:
            cache = self._net_cache
            try:
                while len(cache) >= 2:
                    cache.pop(next(iter(cache)), None)
            except (RuntimeError, StopIteration):    # another thread changed it: no matter
                pass
            cache[key] = out
        return out

    @staticmethod
    def _bounds(dA, w, eA, ew):
        """Bounds of ``dA / w`` per control point with rounding slack."""
        val = dA / w
        slack = (_ROUND * (eA + np.abs(val) * ew)) / np.maximum(w - _ROUND * ew, 1e-300)
        return val - slack, val + slack

    def extent(self, directions, rects):
        """Bounds of ``d . x`` from the rational Bezier nets of each rectangle's
        pieces (the convex-hull property; exact at the net's corners)."""
        d = as_directions(directions)
        r = as_rects(rects)
        owner, net, mag = self._nets(r)
        dA = net[..., :3] @ d.T                                  # (m, c, k)
        eA = mag[..., :3] @ np.abs(d).T
        w = net[..., 3:]
        lo, hi = self._bounds(dA, w, eA, mag[..., 3:])
        return (_reduce(lo.min(axis=1), owner, len(r), np.minimum),
                _reduce(hi.max(axis=1), owner, len(r), np.maximum))

    def paired_extent(self, directions, rects, chunk: int = 0):
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        r = as_rects(rects)
        owner, net, mag = self._nets(r)
        do = d[owner][:, :, None]
        dA = np.matmul(net[..., :3], do)[..., 0]
        eA = np.matmul(mag[..., :3], np.abs(do))[..., 0]
        lo, hi = self._bounds(dA, net[..., 3], eA, mag[..., 3])
        return (_reduce(lo.min(axis=1), owner, len(r), np.minimum),
                _reduce(hi.max(axis=1), owner, len(r), np.maximum))

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_net_cache"] = {}             # a cache, not state: never pickled
        return state

    def domain(self):
        return (None if self.u.periodic else self.u.domain,
                None if self.v.periodic else self.v.domain)

    def _key(self):
        return (self.u.degree, self.v.degree, self.u.knots, self.v.knots, self.homogeneous,
                self.u.periodic, self.v.periodic)
