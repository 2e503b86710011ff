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
from .nurbs import Nurbs, NurbsCurve
from .surface import TWO_PI, Surface, as_directions, as_rects, trig_range

__all__ = ["CurveRevolution", "Offset", "normal_cone", "partial_keys"]

_ROUND = 64.0 * np.finfo(float).eps
#: |b_u x b_v| at most this times max(|b_u|, |b_v|)^2: the basis normal is undefined.
_SINGULAR = 1e-12
#: Added to every normal-cone angle (radians): far above the rounding of the
#: angles themselves, far below any tightness the subdivision needs.
_ANGLE_SLACK = 1e-12


def partial_keys(order: int) -> list[tuple[int, int]]:
    """The ``(a, b)`` partials with ``a + b <= order``, by total order, u first."""
    return [(a, t - a) for t in range(order + 1) for a in range(t, -1, -1)]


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
        d = as_directions(directions)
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

    def _meridian(self) -> np.ndarray | None:
        """The horizontal unit vector e of the meridian half-plane's radius
        when the curve lies in a plane through the axis, else None."""
        P = self.curve.control_points
        size = max(float(np.abs(P).max()), 1e-300)
        xy = P[:, :2]
        far = xy[np.argmax(np.linalg.norm(xy, axis=1))]
        if np.linalg.norm(far) <= 1e-12 * size:
            return None                    # on the axis: a degenerate revolution
        e = far / np.linalg.norm(far)
        off = np.abs(xy @ np.array([-e[1], e[0]]))
        return e if off.max() <= 1e-12 * size else None

    def check_rect(self, rect) -> None:
        """Periods and the v domain, and: a curve in a plane through the axis
        must not cross the axis inside the v range (the revolved halves would
        cover each other twice); touching it (a pole) is allowed."""
        super().check_rect(rect)
        e = self._meridian()
        if e is None:
            return
        c = self.curve
        v0, v1 = float(rect[2]), float(rect[3])
        if c.basis.periodic:
            v0, v1 = c.domain                # a wrapping range: the whole curve
        v0, v1 = max(v0, c.domain[0]), min(v1, c.domain[1])
        # rho(v) = e . A(v) / w(v) has the sign of the polynomial e . A of each
        # span: between its real roots the sign is constant, so its values
        # midway between them show every sign rho takes
        brk = c.basis.breaks
        j0, j1 = np.clip(np.searchsorted(brk, [v0, v1], side="right") - 1, 0, len(brk) - 2)
        t = []
        for j in range(int(j0), int(j1) + 1):
            poly = c.coefficients[j][:, :2] @ e
            h = brk[j + 1] - brk[j]
            s0, s1 = max(0.0, (v0 - brk[j]) / h), min(1.0, (v1 - brk[j]) / h)
            roots = np.roots(poly[::-1]) if np.any(poly[1:]) else np.array([])
            real = np.sort(roots[np.abs(roots.imag) <= 1e-9].real)
            cuts = np.concatenate([[s0], real[(real > s0) & (real < s1)], [s1]])
            t.append(brk[j] + h * 0.5 * (cuts[:-1] + cuts[1:]))
        t = np.concatenate(t)
        rho = c.points(t) @ np.append(e, 0.0)
        size = float(np.abs(c.control_points).max())
        if rho.max() > 1e-9 * size and rho.min() < -1e-9 * size:
            at = float(t[np.argmin(rho)])
            raise GeometryError(
                f"the curve crosses the axis inside v in [{v0:.6g}, {v1:.6g}] (its radius "
                f"changes sign; near v = {at:.6g}): the revolved surface would cover "
                "itself twice", "vRange")

    def _key(self):
        return (self.curve.degree, self.curve.knots, self.curve.homogeneous,
                self.curve_periodic)


# --------------------------------------------------------------------------
# normal cones: certified bounds of the unit normal over parameter rectangles
# --------------------------------------------------------------------------
def _poly_mul(a: np.ndarray, b: np.ndarray, axes: int) -> np.ndarray:
    """Product of power-basis polynomials ``(m, I[, J])`` (``axes`` 1 or 2)."""
    if axes == 1:
        out = np.zeros((len(a), a.shape[1] + b.shape[1] - 1))
        for i in range(a.shape[1]):
            out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
        return out
    out = np.zeros((len(a), a.shape[1] + b.shape[1] - 1, a.shape[2] + b.shape[2] - 1))
    for i in range(a.shape[1]):
        for j in range(a.shape[2]):
            out[:, i:i + b.shape[1], j:j + b.shape[2]] += a[:, i:i + 1, j:j + 1] * b
    return out


def _poly_cross(a: np.ndarray, b: np.ndarray, axes: int) -> np.ndarray:
    """Cross product of polynomial 3-vectors ``(m, ..., 3)``."""
    def c(i, j):
        return _poly_mul(a[..., i], b[..., j], axes) - _poly_mul(a[..., j], b[..., i], axes)
    return np.stack([c(1, 2), c(2, 0), c(0, 1)], axis=-1)


def _deriv(a: np.ndarray, axis: int) -> np.ndarray:
    """d/ds of power coefficients along ``axis`` (same length: top term 0)."""
    k = np.arange(a.shape[axis], dtype=float)
    shape = [1] * a.ndim
    shape[axis] = -1
    d = np.roll(a * k.reshape(shape), -1, axis=axis)
    idx = [slice(None)] * a.ndim
    idx[axis] = -1
    d[tuple(idx)] = 0.0
    return d


def _restrict_map(lo: np.ndarray, hi: np.ndarray, p: int) -> np.ndarray:
    """``(m, p+1, p+1)``: power coefficients on [0, 1] -> Bezier control
    values of the restriction to ``[lo, hi]``."""
    i = np.arange(p + 1)
    binom = np.array([[float(comb(k, a)) for k in range(p + 1)] for a in range(p + 1)])
    upper = i[:, None] <= i[None, :]
    exp = np.where(upper, i[None, :] - i[:, None], 0)
    h = (hi - lo)[:, None, None]
    t = binom * lo[:, None, None] ** exp * h ** i[None, :, None] * upper
    inv = np.array([[comb(k, a) / comb(p, a) if a <= k else 0.0 for a in range(p + 1)]
                    for k in range(p + 1)])
    return inv @ t


def _normal_polynomials(surface: Surface):
    """Per span, power coefficients (local parameters) of a polynomial vector
    with the direction of the basis normal: for ``b = A / w``,
    ``w (A_s x A_t) + w_t (A x A_s) + w_s (A_t x A)`` (a positive multiple
    of ``b_u x b_v``); for a revolution ``Rz(u) m(v)``, ``m`` of the
    curve ``A / w``: ``(-A_y, A_x, 0) x (A' w - A w')``."""
    if isinstance(surface, Nurbs):
        K = surface.coefficients
        su, sv, p1, q1, _ = K.shape
        K = K.reshape(su * sv, p1, q1, 4)
        A, w = K[..., :3], K[..., 3]
        As, At = _deriv(A, 1), _deriv(A, 2)
        ws, wt = _deriv(w, 1), _deriv(w, 2)

        N = (_poly_mul_vec(w, _poly_cross(As, At, 2)) + _poly_mul_vec(wt, _poly_cross(A, As, 2))
             + _poly_mul_vec(ws, _poly_cross(At, A, 2)))
        return N.reshape(su, sv, *N.shape[1:])
    K = surface.curve.coefficients                  # (m, p+1, 4)
    A, w = K[..., :3], K[..., 3]
    Ad, wd = _deriv(A, 1), _deriv(w, 1)
    T = (np.stack([_poly_mul(Ad[..., c], w, 1) for c in range(3)], axis=-1)
         - np.stack([_poly_mul(A[..., c], wd, 1) for c in range(3)], axis=-1))
    R = np.stack([-A[..., 1], A[..., 0], np.zeros_like(A[..., 0])], axis=-1)
    return _poly_cross(R, T, 1)


def _poly_mul_vec(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A scalar polynomial times a vector polynomial (two variables)."""
    return np.stack([_poly_mul(f, v[..., c], 2) for c in range(3)], axis=-1)


def _cone_of(owner: np.ndarray, C: np.ndarray, E: np.ndarray, n: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """The cone (unit axis ``(n, 3)``, half-angle ``(n,)``) holding every
    control vector ``C (r, k, 3)`` of each owner's pieces, widened by the
    rounding magnitudes ``E``; half-angle pi where no cone below pi / 2 does."""
    norm = np.linalg.norm(C, axis=-1)
    unit = C / np.maximum(norm, 1e-300)[..., None]
    axis = np.zeros((n, 3))
    np.add.at(axis, owner, unit.sum(axis=1))
    length = np.linalg.norm(axis, axis=1)
    axis = axis / np.maximum(length, 1e-300)[:, None]
    cos = np.einsum("rkc,rc->rk", unit, axis[owner])
    sin = np.linalg.norm(np.cross(unit, axis[owner][:, None, :]), axis=-1)
    err = _ROUND * np.linalg.norm(E, axis=-1) / np.maximum(norm, 1e-300)
    ang = np.arctan2(sin, cos) + err + _ANGLE_SLACK
    ang = np.where((norm > 0) & (cos > 0), ang, np.pi)
    half = np.zeros(n)
    np.maximum.at(half, owner, ang.max(axis=1))
    half = np.where((length > 0) & (half < np.pi / 2), half, np.pi)
    return axis, half


def normal_cone(surface: Surface, rects, polynomials=None) -> tuple[np.ndarray, np.ndarray]:
    """A cone holding the unit normal ``b_u x b_v / |.|`` of a ``nurbs`` or
    ``curveRevolution`` surface over each rectangle: unit axes ``(n, 3)`` and
    half-angles ``(n,)`` (pi when the normal may turn by a right angle or
    vanish there). Certified: from the Bezier control vectors of a
    polynomial multiple of the normal (convex hull inside the cone); it
    shrinks to the normal as the rectangle does."""
    r = as_rects(rects)
    P = _normal_polynomials(surface) if polynomials is None else polynomials
    if isinstance(surface, Nurbs):
        ku, su, u0, u1 = surface.u.pieces(r[:, 0], r[:, 1])
        kv, sv, v0, v1 = surface.v.pieces(r[:, 2], r[:, 3])
        n = len(r)
        cu = np.bincount(ku, minlength=n)
        cv = np.bincount(kv, minlength=n)
        ou, ov = np.cumsum(cu) - cu, np.cumsum(cv) - cv
        owner = np.repeat(np.arange(n), cu * cv)
        local = np.arange(len(owner)) - np.repeat(np.cumsum(cu * cv) - cu * cv, cu * cv)
        iu = ou[owner] + local // cv[owner]
        iv = ov[owner] + local % cv[owner]
        Mu = _restrict_map(u0[iu], u1[iu], P.shape[2] - 1)
        Mv = _restrict_map(v0[iv], v1[iv], P.shape[3] - 1)
        K = P[su[iu], sv[iv]].transpose(0, 3, 1, 2)          # (r, 3, I, J)

        def net(mu, k, mv):       # mu k mv^T per component, as batched matmuls
            out = mu[:, None] @ k @ mv[:, None].transpose(0, 1, 3, 2)
            return out.transpose(0, 2, 3, 1).reshape(len(owner), -1, 3)
        C = net(Mu, K, Mv)
        E = net(np.abs(Mu), np.abs(K), np.abs(Mv))
        return _cone_of(owner, C, E, n)
    k, span, s0, s1 = surface.curve.basis.pieces(r[:, 2], r[:, 3])
    M = _restrict_map(s0, s1, P.shape[1] - 1)
    C = np.einsum("rai,ric->rac", M, P[span])
    E = np.einsum("rai,ric->rac", np.abs(M), np.abs(P[span]))
    axis, half = _cone_of(k, C, E, len(r))
    um = 0.5 * (r[:, 0] + r[:, 1])                     # rotate by the u range
    c, s = np.cos(um), np.sin(um)
    axis = np.column_stack([c * axis[:, 0] - s * axis[:, 1], s * axis[:, 0] + c * axis[:, 1],
                            axis[:, 2]])
    half = half + 0.5 * (r[:, 1] - r[:, 0]) * (1 + 1e-15) + _ANGLE_SLACK
    return axis, np.where(half < np.pi / 2, half, np.pi)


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
    ``b_u x b_v / |b_u x b_v|``; extents from the basis's and a certified
    cone of its normal over each rectangle.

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
        self._normal = _normal_polynomials(basis)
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
    def _shift(self, d: np.ndarray, axis: np.ndarray, half: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``distance * d . n`` for n in the cones ``(axis, half)``,
        ``d (..., 3)`` broadcasting with ``axis (..., 3)``: the angle from d
        to the axis, less or more the half-angle."""
        dn = np.linalg.norm(d, axis=-1)
        dot = np.einsum("...c,...c->...", axis, d)
        crs = np.linalg.norm(np.cross(axis, d), axis=-1)
        phi = np.arctan2(crs, dot)
        top = dn * np.cos(np.maximum(phi - half, 0.0))
        bot = dn * np.cos(np.minimum(phi + half, np.pi))
        lo, hi = (bot, top) if self.distance >= 0 else (top, bot)
        slack = abs(self.distance) * dn * 1e-14
        return self.distance * lo - slack, self.distance * hi + slack

    def extent(self, directions, rects):
        """The basis's extents plus the bounds of ``distance * d . n``, n in a
        certified cone of the basis normal over each rectangle
        (:func:`normal_cone`): both tighten as the rectangle shrinks."""
        d = as_directions(directions)
        r = as_rects(rects)
        lo, hi = self.basis.extent(d, r)
        axis, half = normal_cone(self.basis, r, self._normal)
        slo, shi = self._shift(d[None, :, :], axis[:, None, :], half[:, None])
        return lo + slo, hi + shi

    def paired_extent(self, directions, rects, chunk: int = 48):
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        r = as_rects(rects)
        lo, hi = self.basis.paired_extent(d, r)
        axis, half = normal_cone(self.basis, r, self._normal)
        slo, shi = self._shift(d, axis, half)
        return lo + slo, hi + shi

    def domain(self):
        return self.basis.domain()

    def check_rect(self, rect) -> None:
        self.basis.check_rect(rect)

    def _key(self):
        return (self.distance, self.basis)
