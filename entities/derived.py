"""Surfaces derived from NURBS: a curve revolved about an axis, and offsets.

- :class:`CurveRevolution`: a (rational) NURBS space curve ``c(v)`` revolved
  about the local z axis, ``x(u, v) = Rz(u) c(v)`` — OCCT's
  ``Geom_SurfaceOfRevolution`` parametrization (u the angle, v the basis
  curve's parameter) in a frame whose z is the axis. The curve need not lie
  in a meridian plane.
- :class:`Offset`: ``x = b + d n`` with ``n = b_u x b_v / |b_u x b_v|`` the
  unit normal of a basis surface that has derivatives of any order
  (:class:`~entities.nurbs.Nurbs`, :class:`CurveRevolution`), as STEP's
  ``offset_surface`` / OCCT's ``Geom_OffsetSurface``.

Both evaluate partial derivatives of any order exactly (``derivatives``),
and both bound their images with certified extents: the revolution from the
Bezier nets of its curve and the exact range of ``a cos u + b sin u`` over an
angle interval, the offset from its basis's extents inflated by ``|d|``.
"""

from __future__ import annotations

from math import comb

import numpy as np

from .errors import GeometryError
from .nurbs import NurbsCurve
from .surface import TWO_PI, Surface, as_rects, trig_range

__all__ = ["CurveRevolution", "Offset", "curve_piece", "partial_keys"]

_ROUND = 64.0 * np.finfo(float).eps
#: |b_u x b_v| at most this times max(|b_u|, |b_v|)^2: the basis normal is undefined.
_SINGULAR = 1e-12


def partial_keys(order: int) -> list[tuple[int, int]]:
    """The ``(a, b)`` partials with ``a + b <= order``, by total order, u first."""
    return [(a, t - a) for t in range(order + 1) for a in range(t, -1, -1)]


def _directions(directions) -> np.ndarray:
    d = np.asarray(directions, dtype=float)
    if d.ndim == 1:
        d = d[None, :]
    if d.ndim != 2 or d.shape[1] != 3:
        raise GeometryError("directions must have shape (k, 3)", "directions")
    return d


def curve_piece(curve: NurbsCurve, t0: float, t1: float) -> NurbsCurve:
    """The piece ``[t0, t1]`` of a curve, exactly (to rounding), as a
    piecewise rational Bezier NURBS curve on the same parameters: each span
    covered becomes a Bezier segment (``NurbsCurve.bezier``), joined with
    knots of multiplicity p. The whole domain is the curve itself."""
    d0, d1 = curve.domain
    if t0 == d0 and t1 == d1:
        return curve
    p = curve.degree
    _, span, _, _ = curve.basis.pieces([t0], [t1])
    _, net = curve.bezier([t0], [t1])
    inner = curve.basis.breaks[span[:-1] + 1]       # interior pieces end at span ends
    knots = np.concatenate([[t0] * (p + 1), np.repeat(inner, p), [t1] * (p + 1)])
    H = np.concatenate([net[0], *(n[1:] for n in net[1:])])
    return NurbsCurve(p, knots, H[:, :-1] / H[:, -1:], H[:, -1])


class CurveRevolution(Surface):
    """A NURBS space curve revolved about the local z axis: ``x = Rz(u) c(v)``.

    Parameters
    ----------
    curve_degree : int
    curve_knots : array_like
        Flat knot vector of the curve (``len(curve_points) + degree + 1``).
    curve_points : (n, 3) array_like
        Control points in the entity frame (the axis is its z axis).
    curve_weights : (n,) array_like, optional
        All > 0; absent or empty: non-rational.
    curve_periodic : bool
        The curve is closed and wraps (then v is periodic too).
    """

    kind = "curveRevolution"
    default_u_range = (0.0, TWO_PI)

    def __init__(self, curve_degree, curve_knots, curve_points, curve_weights=None,
                 curve_periodic: bool = False):
        w = None if curve_weights is None or np.size(curve_weights) == 0 else curve_weights
        self.curve = NurbsCurve(curve_degree, curve_knots, curve_points, w,
                                bool(curve_periodic),
                                ("curveDegree", "curveKnots", "curvePoints", "curveWeights"))
        if self.curve.dim != 3:
            raise GeometryError("must be 3-D points (x, y, z)", "curvePoints")
        self.periods = (TWO_PI, self.curve.basis.period)
        self.default_v_range = self.curve.domain

    # contract attributes -------------------------------------------------------
    @property
    def curve_degree(self) -> int:
        return self.curve.degree

    @property
    def curve_knots(self) -> np.ndarray:
        return self.curve.knots

    @property
    def curve_points(self) -> np.ndarray:
        return self.curve.control_points

    @property
    def curve_weights(self) -> np.ndarray:
        return self.curve.weights

    @property
    def curve_periodic(self) -> bool:
        return self.curve.basis.periodic

    # evaluation ------------------------------------------------------------------
    def derivatives(self, u, v, order: int = 1) -> dict[tuple[int, int], np.ndarray]:
        """Partials ``{(a, b): d^(a+b) x / du^a dv^b}`` with ``a + b <= order``
        at flat parameters ``(n,)``, each ``(n, 3)``: ``Rz^(a)(u) c^(b)(v)``,
        the a-th derivative of the rotation turning by ``a pi / 2`` and
        dropping z."""
        u = np.asarray(u, dtype=float).reshape(-1)
        v = np.asarray(v, dtype=float).reshape(-1)
        C = self.curve.derivatives(v, order)
        cu, su = np.cos(u), np.sin(u)
        turns = [(cu, su), (-su, cu), (-cu, -su), (su, -cu)]   # d^a/du^a (cos u, sin u)
        out = {}
        for a, b in partial_keys(order):
            c = C[b]
            cs, sn = turns[a % 4]
            z = c[:, 2] if a == 0 else np.zeros(len(u))
            out[(a, b)] = np.column_stack([cs * c[:, 0] - sn * c[:, 1],
                                           sn * c[:, 0] + cs * c[:, 1], z])
        return out

    def _evaluate(self, u, v, order):
        X = self.derivatives(u, v, order)
        return [X[k] for k in partial_keys(order)]

    # bounds ------------------------------------------------------------------------
    def _terms(self, rects):
        """Owner row ``(r,)`` and Euclidean Bezier control points ``(r, p+1, 3)``
        of the curve's pieces over each rectangle's v interval."""
        r = as_rects(rects)
        k, net = self.curve.bezier(r[:, 2], r[:, 3])
        return r, k, net[..., :3] / net[..., 3:]

    def _ranges(self, Q, d, u0, u1):
        """Bounds of ``d . Rz(u) Q_i`` over ``[u0, u1]`` per control point:
        ``cos u (d_x Q_x + d_y Q_y) + sin u (d_y Q_x - d_x Q_y) + d_z Q_z``."""
        a = d[..., 0] * Q[..., 0] + d[..., 1] * Q[..., 1]
        b = d[..., 1] * Q[..., 0] - d[..., 0] * Q[..., 1]
        e = d[..., 2] * Q[..., 2]
        lo, hi = trig_range(a, b, u0, u1)
        # rounding of the Bezier re-expression (Q) and of the trig range
        slack = _ROUND * (self.curve.degree + 2) * (
            np.linalg.norm(Q, axis=-1) * np.linalg.norm(d, axis=-1) + 1e-300)
        return lo + e - slack, hi + e + slack

    def extent(self, directions, rects):
        """Bounds of ``d . x`` over each rectangle: for fixed u, ``d . x`` is
        linear in ``c(v)``, which lies in the convex hull of its pieces'
        Bezier control points; each control point's term has an exact range
        over the angle interval."""
        d = _directions(directions)
        r, k, Q = self._terms(rects)
        lo, hi = self._ranges(Q[:, :, None, :], d[None, None], r[k, 0, None, None],
                              r[k, 1, None, None])            # (m, p+1, K)
        out_lo = np.full((len(r), len(d)), np.inf)
        out_hi = np.full((len(r), len(d)), -np.inf)
        np.minimum.at(out_lo, k, lo.min(axis=1))
        np.maximum.at(out_hi, k, hi.max(axis=1))
        return out_lo, out_hi

    def paired_extent(self, directions, rects, chunk: int = 0):
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        r, k, Q = self._terms(rects)
        lo, hi = self._ranges(Q, d[k, None], r[k, 0, None], r[k, 1, None])   # (m, p+1)
        out_lo = np.full(len(r), np.inf)
        out_hi = np.full(len(r), -np.inf)
        np.minimum.at(out_lo, k, lo.min(axis=1))
        np.maximum.at(out_hi, k, hi.max(axis=1))
        return out_lo, out_hi

    def domain(self):
        return (None, None if self.curve_periodic else self.curve.domain)

    def _key(self):
        return (self.curve.degree, self.curve.knots, self.curve.homogeneous,
                self.curve_periodic)


def _product(F: dict, G: dict, a: int, b: int, op) -> np.ndarray:
    """The ``(a, b)`` partial of ``op(f, g)`` for a bilinear ``op`` (Leibniz)."""
    acc = 0.0
    for i in range(a + 1):
        for j in range(b + 1):
            acc = acc + comb(a, i) * comb(b, j) * op(F[(i, j)], G[(a - i, b - j)])
    return acc


def _dot(x, y):
    return np.einsum("nc,nc->n", x, y)[:, None]


class Offset(Surface):
    """The offset ``x = b + d n`` of a basis surface, ``n`` its unit normal
    ``b_u x b_v / |b_u x b_v|``.

    Parameters
    ----------
    basis : Surface
        A surface with derivatives of any order (``nurbs``,
        ``curveRevolution``); analytic bases are mapped to analytic kinds
        instead (the offset of a cylinder is a cylinder).
    distance : float
        The signed offset d along n.

    Where the basis normal is undefined (``b_u x b_v = 0``: a pole, an apex)
    the offset point is undefined too: NaN, like a cone's normal at its apex.
    """

    kind = "offset"

    def __init__(self, basis: Surface, distance: float):
        if not isinstance(basis, Surface) or not callable(getattr(basis, "derivatives", None)) \
                or isinstance(basis, Offset):
            got = getattr(basis, "kind", type(basis).__name__)
            raise GeometryError(f"an offset's basis must be a nurbs or curveRevolution surface "
                                f"(got {got!r})", "basis:surface")
        try:
            dist = float(distance)
        except (TypeError, ValueError):
            raise GeometryError(f"must be a number (got {distance!r})",
                                "offsetDistance") from None
        if not np.isfinite(dist):
            raise GeometryError(f"must be finite (got {dist!r})", "offsetDistance")
        self.basis = basis
        self.distance = dist
        self.periods = basis.periods
        self.default_u_range = basis.default_u_range
        self.default_v_range = basis.default_v_range

    # evaluation ------------------------------------------------------------------
    def derivatives(self, u, v, order: int = 1) -> dict[tuple[int, int], np.ndarray]:
        """Partials ``{(a, b): ...}`` with ``a + b <= order`` at flat
        parameters ``(n,)``, each ``(n, 3)``, from the basis's partials of
        order + 1: ``N = b_u x b_v`` and ``s = N . N`` by Leibniz's rule,
        ``m = sqrt(s)`` from ``m m = s``, ``n = N / m`` by the quotient rule.
        NaN where the basis normal is undefined."""
        B = self.basis.derivatives(u, v, order + 1)
        keys = partial_keys(order)
        Bu = {(a, b): B[(a + 1, b)] for a, b in keys}
        Bv = {(a, b): B[(a, b + 1)] for a, b in keys}
        N = {k: _product(Bu, Bv, *k, np.cross) for k in keys}
        S = {k: _product(N, N, *k, _dot) for k in keys}
        m0 = np.sqrt(S[(0, 0)])
        scale = np.maximum(np.linalg.norm(Bu[(0, 0)], axis=1),
                           np.linalg.norm(Bv[(0, 0)], axis=1))
        singular = m0[:, 0] <= _SINGULAR * scale ** 2      # as Surface.normals
        m0 = np.where(singular[:, None], np.nan, m0)
        M = {(0, 0): m0}
        n = {}
        for a, b in keys:
            if (a, b) != (0, 0):     # s = m m: 2 m m_ab = s_ab - (the other Leibniz terms)
                acc = S[(a, b)].copy()
                for i in range(a + 1):
                    for j in range(b + 1):
                        if (i, j) not in ((0, 0), (a, b)):
                            acc -= comb(a, i) * comb(b, j) * M[(i, j)] * M[(a - i, b - j)]
                M[(a, b)] = acc / (2 * m0)
            acc = N[(a, b)].copy()   # N = m n
            for i in range(a + 1):
                for j in range(b + 1):
                    if i or j:
                        acc -= comb(a, i) * comb(b, j) * M[(i, j)] * n[(a - i, b - j)]
            n[(a, b)] = acc / m0
        d = self.distance
        return {k: B[k] + d * n[k] for k in keys}

    def _evaluate(self, u, v, order):
        X = self.derivatives(u, v, order)
        return [X[k] for k in partial_keys(order)]

    # bounds ------------------------------------------------------------------------
    def _inflation(self, d: np.ndarray) -> np.ndarray:
        return abs(self.distance) * np.linalg.norm(d, axis=-1) * (1 + 8 * _ROUND)

    def extent(self, directions, rects):
        """The basis's extents inflated by ``|d| |direction|`` (``d n`` moves
        ``direction . x`` by at most that)."""
        d = _directions(directions)
        lo, hi = self.basis.extent(d, rects)
        pad = self._inflation(d)[None, :]
        return lo - pad, hi + pad

    def paired_extent(self, directions, rects, chunk: int = 48):
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        lo, hi = self.basis.paired_extent(d, rects)
        pad = self._inflation(d)
        return lo - pad, hi + pad

    def domain(self):
        return self.basis.domain()

    def check_rect(self, rect) -> None:
        self.basis.check_rect(rect)

    def _key(self):
        return (self.distance, self.basis)
