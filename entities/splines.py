"""Spline surfaces: surfaces of revolution and ruled surfaces.

Both are built on not-a-knot cubic splines through sampled values
(:class:`scipy.interpolate.CubicSpline`), evaluated with scipy's own
derivatives. Their extents are exact: along a direction d, ``d . x`` is, after
fixing the parameter in which it is linear at one of two extreme values, a
scalar piecewise cubic in the other parameter, whose extrema
:func:`piecewise_cubic_range` finds in closed form (end values and the roots
of each piece's derivative quadratic).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from .errors import GeometryError
from .surface import TWO_PI, Surface, as_directions, as_rects, finite_array, trig_range

__all__ = ["Revolution", "Ruled", "piecewise_cubic_range"]

# Upper bound on (query, piece) pairs processed at once by piecewise_cubic_range.
_CHUNK = 1 << 18
# Rounding allowance of an extent, in units of eps times the magnitude of the
# terms summed (Horner's error bound with room for the linear combination).
_ROUND = 64.0 * np.finfo(float).eps


def _pair_candidates(coeffs, breaks, weights, lo, hi, i_lo, counts, weight_errors=None):
    """Candidate extremal points of every (query, piece) pair.

    Returns the query index of each pair ``(T,)``, the offset of each query's
    first pair ``(N,)``, and ``(T, 4)`` arrays of the candidate parameters,
    the cubic's values there and an allowance for rounding in units of
    ``_ROUND`` (the magnitude of the terms summed, plus the weights' own
    uncertainties times the components' magnitudes).
    """
    m = len(breaks) - 1
    offs = np.cumsum(counts) - counts
    total = int(counts.sum())
    q = np.repeat(np.arange(len(lo)), counts)
    piece = i_lo[q] + (np.arange(total) - offs[q])
    x0 = breaks[piece]
    left = np.where(piece == 0, -np.inf, x0)
    right = np.where(piece == m - 1, np.inf, breaks[np.minimum(piece + 1, m)])
    sa = np.maximum(lo[q], left) - x0
    sb = np.minimum(hi[q], right) - x0

    c = np.zeros((4, total))
    a = np.zeros((4, total))
    for j in range(coeffs.shape[2]):
        w = weights[q, j]
        cj = coeffs[:, piece, j]
        c += cj * w
        aw = np.abs(w)
        if weight_errors is not None:
            aw = aw + (2.0 / _ROUND) * weight_errors[q, j]
        a += np.abs(cj) * aw

    # Roots of the derivative 3 c0 s^2 + 2 c1 s + c2, by the stable formula.
    # A negative discriminant (no real root, or two roots merged by rounding)
    # gives the vertex -b / 2a; non-finite roots (degenerate pieces) fall
    # back to an end. Every candidate is clipped into the piece's interval,
    # so extra candidates are harmless: each is a value actually attained.
    qa, qb, qc = 3.0 * c[0], 2.0 * c[1], c[2]
    disc = np.maximum(qb * qb - 4.0 * qa * qc, 0.0)
    qq = -0.5 * (qb + np.copysign(np.sqrt(disc), qb))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = qq / qa
        r2 = qc / qq
    s = np.stack([sa, sb, r1, r2], axis=1)
    s = np.where(np.isfinite(s), s, sa[:, None])
    s = np.clip(s, sa[:, None], sb[:, None])
    c = c.T[:, :, None]
    a = a.T[:, :, None]
    vals = ((c[:, 0] * s + c[:, 1]) * s + c[:, 2]) * s + c[:, 3]
    t = np.abs(s)
    mag = ((a[:, 0] * t + a[:, 1]) * t + a[:, 2]) * t + a[:, 3]
    return q, offs, s + x0[:, None], vals, mag


def _piece_span(breaks, lo, hi):
    """First piece and number of pieces of each interval ``[lo, hi]``."""
    m = len(breaks) - 1
    i_lo = np.clip(np.searchsorted(breaks, lo, side="right") - 1, 0, m - 1)
    i_hi = np.clip(np.searchsorted(breaks, hi, side="left") - 1, 0, m - 1)
    return i_lo, np.maximum(i_hi, i_lo) - i_lo + 1


def piecewise_cubic_range(coeffs, breaks, lo, hi, weights=None, pad: bool = True,
                          weight_errors=None):
    """Exact min and max of a scalar piecewise cubic over intervals.

    Parameters
    ----------
    coeffs : (4, m) or (4, m, p) array_like
        scipy ``PPoly`` coefficients (highest power first, local variable
        ``x - breaks[i]``) of one cubic or of p component cubics.
    breaks : (m + 1,) array_like
        Increasing breakpoints. Like scipy, the first and last pieces extend
        beyond ``breaks[0]`` and ``breaks[-1]``.
    lo, hi : (N,) array_like
        Intervals ``[lo, hi]``, ``lo <= hi``.
    weights : (N, p) array_like, optional
        Query q is the cubic ``sum_j weights[q, j] * component_j``; omitted,
        the single cubic of ``coeffs`` is taken (p must be 1).
    pad : bool
        Widen the result by a rounding allowance (a few ulps of the magnitude
        of the terms summed), so that it bounds values computed in floating
        point too.
    weight_errors : (N, p) array_like, optional
        Absolute uncertainties of the weights (from their own rounding), added
        to the allowance when ``pad`` is set.

    Returns
    -------
    mn, mx : (N,) ndarray
        Extrema over each interval: the end values and the values at the roots
        of each piece's derivative inside the interval.
    """
    c = np.asarray(coeffs, dtype=float)
    if c.ndim == 2:
        c = c[:, :, None]
    x = np.asarray(breaks, dtype=float)
    lo = np.atleast_1d(np.asarray(lo, dtype=float))
    hi = np.atleast_1d(np.asarray(hi, dtype=float))
    lo, hi = np.broadcast_arrays(lo, hi)
    lo, hi = lo.ravel(), hi.ravel()
    n = lo.size
    if weights is None:
        if c.shape[2] != 1:
            raise ValueError("weights are required for a vector-valued piecewise cubic")
        w = np.ones((n, 1))
    else:
        w = np.broadcast_to(np.asarray(weights, dtype=float), (n, c.shape[2]))
    werr = None if weight_errors is None else \
        np.broadcast_to(np.asarray(weight_errors, dtype=float), (n, c.shape[2]))
    if c.shape[0] != 4 or c.shape[1] != len(x) - 1:
        raise ValueError("coeffs must have shape (4, m[, p]) for m + 1 breakpoints")

    i_lo, counts = _piece_span(x, lo, hi)
    mn = np.empty(n)
    mx = np.empty(n)
    step = max(1, _CHUNK // int(counts.max(initial=1)))
    for s in range(0, n, step):
        sl = slice(s, min(n, s + step))
        _, offs, _, vals, mag = _pair_candidates(
            c, x, w[sl], lo[sl], hi[sl], i_lo[sl], counts[sl],
            None if werr is None or not pad else werr[sl])
        mn[sl] = np.minimum.reduceat(vals.min(axis=1), offs)
        mx[sl] = np.maximum.reduceat(vals.max(axis=1), offs)
        if pad:
            slack = _ROUND * np.maximum.reduceat(mag.max(axis=1), offs)
            mn[sl] -= slack
            mx[sl] += slack
    return mn, mx


def _increasing(params, name: str, what: str) -> np.ndarray:
    t = finite_array(params, (), name, min_len=2)
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise GeometryError(
            f"{what} must be strictly increasing (value {i + 1} = {t[i + 1]!r} follows "
            f"{t[i]!r})", name)
    return t


def _count(a: np.ndarray, n: int, name: str, params_name: str) -> None:
    if len(a) != n:
        raise GeometryError(f"has {len(a)} samples but {params_name} has {n}", name)


class Revolution(Surface):
    """``x(u, v) = (f(v) cos u, f(v) sin u, g(v))`` about the local z axis.

    ``f`` and ``g`` are the not-a-knot cubic splines through the samples
    ``(f_k, g_k)`` at the increasing parameters ``v_k``; f must stay > 0 over
    ``[v_0, v_last]``, the range regions may use.
    """

    kind = "revolution"
    periods = (TWO_PI, None)
    default_u_range = (0.0, TWO_PI)

    def __init__(self, profile_params, profile):
        v = _increasing(profile_params, "profileParams", "profile parameters")
        fg = finite_array(profile, (2,), "profile")
        _count(fg, len(v), "profile", "profileParams")
        bad = fg[:, 0] <= 0
        if np.any(bad):
            i = int(np.argmax(bad))
            raise GeometryError(
                f"radius f must be > 0 at every sample (f = {fg[i, 0]!r} at sample {i}, "
                f"v = {v[i]!r})", "profile")
        self.profile_params = v
        self.profile = fg
        self._spline = CubicSpline(v, fg, bc_type="not-a-knot")
        self.default_v_range = (float(v[0]), float(v[-1]))
        self._check_radius()

    def _check_radius(self) -> None:
        """f > 0 between the samples: exact minimum of each cubic piece."""
        sp = self._spline
        x = sp.x
        m = len(x) - 1
        lo, hi = x[:-1], x[1:]
        i_lo, counts = _piece_span(x, lo, hi)
        w = np.tile([1.0, 0.0], (m, 1))
        _, _, t, vals, _ = _pair_candidates(sp.c, x, w, lo, hi, i_lo, counts)
        # Exactly one pair per piece here.
        j = np.argmin(vals, axis=1)
        fmin = vals[np.arange(m), j]
        if np.any(fmin <= 0):
            i = int(np.argmax(fmin <= 0))
            at = float(t[i, j[i]])
            raise GeometryError(
                f"the radius spline f(v) reaches 0 between samples {i} and {i + 1} "
                f"(v in [{x[i]:.6g}, {x[i + 1]:.6g}]): f({at:.6g}) = {fmin[i]:.3g}; "
                "f must stay > 0 over the samples' range", "profile")

    def _evaluate(self, u, v, order):
        sp = self._spline
        fg = sp(v)
        f, g = fg[:, 0], fg[:, 1]
        cu, su = np.cos(u), np.sin(u)
        zero = np.zeros_like(u)
        out = [np.column_stack([f * cu, f * su, g])]
        if order >= 1:
            d1 = sp(v, 1)
            f1, g1 = d1[:, 0], d1[:, 1]
            out += [np.column_stack([-f * su, f * cu, zero]),
                    np.column_stack([f1 * cu, f1 * su, g1])]
        if order >= 2:
            d2 = sp(v, 2)
            f2, g2 = d2[:, 0], d2[:, 1]
            out += [np.column_stack([-f * cu, -f * su, zero]),
                    np.column_stack([-f1 * su, f1 * cu, zero]),
                    np.column_stack([f2 * cu, f2 * su, g2])]
        return out

    def extent(self, directions, rects):
        """Exact bounds of ``d . x = c(u) f(v) + dz g(v)``.

        For fixed v the value is linear in ``c = dx cos u + dy sin u``, so the
        extrema lie at the extreme values of c over ``[u0, u1]``; for each,
        ``c f + dz g`` is a piecewise cubic in v with exact extrema.
        """
        d = as_directions(directions)
        r = as_rects(rects)
        n, k = len(r), len(d)
        cmin, cmax = trig_range(d[:, 0], d[:, 1], r[:, 0, None], r[:, 1, None])  # (n, k)
        dz = np.broadcast_to(d[None, :, 2], (n, k))
        w = np.stack([np.stack([cmin, dz], -1), np.stack([cmax, dz], -1)], axis=2)
        lo = np.broadcast_to(r[:, 2, None, None], (n, k, 2))
        hi = np.broadcast_to(r[:, 3, None, None], (n, k, 2))
        # c is computed as amp cos(u - phase); the argument's rounding makes its
        # error absolute, about eps amp (|u| + pi) — allowed for explicitly.
        amp = np.hypot(d[:, 0], d[:, 1])
        umag = np.maximum(np.abs(r[:, 0]), np.abs(r[:, 1]))[:, None]
        cerr = 4.0 * np.finfo(float).eps * amp * (umag + 8.0)                   # (n, k)
        err = np.zeros((n, k, 2, 2))
        err[..., 0] = cerr[:, :, None]
        sp = self._spline
        mn, mx = piecewise_cubic_range(sp.c, sp.x, lo.ravel(), hi.ravel(), w.reshape(-1, 2),
                                       weight_errors=err.reshape(-1, 2))
        return mn.reshape(n, k, 2).min(-1), mx.reshape(n, k, 2).max(-1)

    def domain(self):
        return (None, self.default_v_range)

    def _key(self):
        return (self.profile_params, self.profile)


class Ruled(Surface):
    """``x(u, v) = a(u) + v w(u)``: directrix a, director w.

    ``a`` and ``w`` are the not-a-knot cubic splines through the samples at
    the increasing parameters ``t_k``; u stays over ``[t_0, t_last]`` and a
    vRange (or loops) is required.
    """

    kind = "ruled"
    periods = (None, None)

    def __init__(self, ruled_params, directrix, director):
        t = _increasing(ruled_params, "ruledParams", "ruled parameters")
        a = finite_array(directrix, (3,), "directrix")
        _count(a, len(t), "directrix", "ruledParams")
        w = finite_array(director, (3,), "director")
        _count(w, len(t), "director", "ruledParams")
        zero = np.linalg.norm(w, axis=1) == 0
        if np.any(zero):
            i = int(np.argmax(zero))
            raise GeometryError(
                f"director w must be non-zero at every sample (zero at sample {i}, "
                f"t = {t[i]!r})", "director")
        self.ruled_params = t
        self.directrix = a
        self.director = w
        self._spline = CubicSpline(t, np.hstack([a, w]), bc_type="not-a-knot")
        self.default_u_range = (float(t[0]), float(t[-1]))

    def _evaluate(self, u, v, order):
        sp = self._spline
        aw = sp(u)
        vv = v[:, None]
        out = [aw[:, :3] + vv * aw[:, 3:]]
        if order >= 1:
            d1 = sp(u, 1)
            out += [d1[:, :3] + vv * d1[:, 3:], aw[:, 3:].copy()]
        if order >= 2:
            d2 = sp(u, 2)
            out += [d2[:, :3] + vv * d2[:, 3:], d1[:, 3:].copy(), np.zeros((u.size, 3))]
        return out

    def extent(self, directions, rects):
        """Exact bounds of ``d . x = d . a(u) + v d . w(u)``.

        Linear in v, so the extrema lie at ``v0`` or ``v1``; for each,
        ``d . a + v d . w`` is a piecewise cubic in u with exact extrema.
        """
        d = as_directions(directions)
        r = as_rects(rects)
        n, k = len(r), len(d)
        dd = np.broadcast_to(d[None, :, None, :], (n, k, 2, 3))
        vs = r[:, None, 2:4, None]                                   # (n, 1, 2, 1)
        w = np.concatenate([dd, vs * dd], axis=-1)                   # (n, k, 2, 6)
        lo = np.broadcast_to(r[:, 0, None, None], (n, k, 2))
        hi = np.broadcast_to(r[:, 1, None, None], (n, k, 2))
        sp = self._spline
        mn, mx = piecewise_cubic_range(sp.c, sp.x, lo.ravel(), hi.ravel(), w.reshape(-1, 6))
        return mn.reshape(n, k, 2).min(-1), mx.reshape(n, k, 2).max(-1)

    def domain(self):
        return (self.default_u_range, None)

    def _key(self):
        return (self.ruled_params, self.directrix, self.director)
