"""The surface interface: vectorized evaluation, normals, exact extents.

A :class:`Surface` is a differentiable map ``x(u, v) -> R^3`` in its entity's
frame. Every surface evaluates arrays of parameters to points and analytic
first and second partial derivatives in one call, knows its periodic
directions, and bounds its image over any parameter rectangle along any
direction (:meth:`Surface.extent`) — the primitive from which all bounding
boxes in cadlink are built, so it must never under-estimate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .errors import GeometryError

__all__ = [
    "Surface",
    "SurfaceEval",
    "as_directions",
    "as_rects",
    "harmonic_range",
    "trig_range",
]

TWO_PI = 2.0 * np.pi
#: Relative slack allowed when a region touches a domain limit.
DOMAIN_SLACK = 1e-9


@dataclass(frozen=True)
class SurfaceEval:
    """Points and partial derivatives of a surface, each ``(..., 3)``.

    Derivatives above the requested order are ``None`` (the third partials
    ``duuu`` .. ``dvvv`` are filled only at order 3).
    """

    p: np.ndarray
    du: np.ndarray | None = None
    dv: np.ndarray | None = None
    duu: np.ndarray | None = None
    duv: np.ndarray | None = None
    dvv: np.ndarray | None = None
    duuu: np.ndarray | None = None
    duuv: np.ndarray | None = None
    duvv: np.ndarray | None = None
    dvvv: np.ndarray | None = None

    def map(self, transform) -> SurfaceEval:
        """The same evaluation seen through a rigid ``transform``."""
        vec = transform.apply_vector
        return SurfaceEval(
            transform.apply(self.p),
            *(None if d is None else vec(d)
              for d in (self.du, self.dv, self.duu, self.duv, self.dvv,
                        self.duuu, self.duuv, self.duvv, self.dvvv)),
        )


def as_rects(rects) -> np.ndarray:
    """Parameter rectangles as an ``(n, 4)`` float array ``[u0, u1, v0, v1]``."""
    r = np.asarray(rects, dtype=float)
    if r.ndim == 1:
        r = r[None, :]
    if r.ndim != 2 or r.shape[1] != 4:
        raise GeometryError("parameter rectangles must have shape (n, 4)", "rects")
    return r


def as_directions(directions) -> np.ndarray:
    """Directions as a ``(k, 3)`` float array (one 3-vector is ``k = 1``)."""
    d = np.asarray(directions, dtype=float)
    if d.ndim == 1:
        d = d[None, :]
    if d.ndim != 2 or d.shape[1] != 3:
        raise GeometryError("directions must have shape (k, 3)", "directions")
    return d


def harmonic_range(amp, phase, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Exact min and max of ``amp * cos(x - phase)`` over ``[lo, hi]``.

    All inputs broadcast; ``amp >= 0``. The maximum is ``amp`` when a crest
    ``phase + 2 pi k`` lies in the interval, else the larger end value;
    likewise the minimum with troughs ``phase + pi + 2 pi k``.
    """
    amp, phase, lo, hi = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                              for a in (amp, phase, lo, hi)))
    f_lo = amp * np.cos(lo - phase)
    f_hi = amp * np.cos(hi - phase)
    crest = np.ceil((lo - phase) / TWO_PI) * TWO_PI + phase <= hi
    trough = np.ceil((lo - phase - np.pi) / TWO_PI) * TWO_PI + phase + np.pi <= hi
    fmax = np.where(crest, amp, np.maximum(f_lo, f_hi))
    fmin = np.where(trough, -amp, np.minimum(f_lo, f_hi))
    return fmin, fmax


def trig_range(a, b, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Exact min and max of ``a cos x + b sin x`` over ``[lo, hi]``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return harmonic_range(np.hypot(a, b), np.arctan2(b, a), lo, hi)


class Surface(ABC):
    """A parametric surface ``x(u, v)`` in its entity's frame.

    Subclasses set :attr:`kind` (the contract's ``cadlink:surface`` token),
    :attr:`periods` and the default ranges, and implement :meth:`_evaluate`
    and :meth:`extent`.
    """

    kind: ClassVar[str] = ""
    #: Period of u and of v, or None where the direction is not periodic.
    periods: tuple[float | None, float | None] = (None, None)
    #: Range used for u (v) when an entity gives neither a range nor loops;
    #: None where the direction is unbounded and a range is required.
    default_u_range: tuple[float, float] | None = None
    default_v_range: tuple[float, float] | None = None

    # evaluation -------------------------------------------------------------
    def evaluate(self, u, v, order: int = 1) -> SurfaceEval:
        """Points and partial derivatives up to ``order`` (0, 1 or 2; 3 where
        the surface has ``derivatives(u, v, order)`` of any order — NURBS,
        curve revolutions, offsets — whose second partials need them).

        Parameters
        ----------
        u, v : array_like
            Parameters; they broadcast to a common shape ``S``.
        order : int
            Highest derivative order wanted.

        Returns
        -------
        SurfaceEval
            Arrays of shape ``S + (3,)``; derivatives above ``order`` are None.
        """
        general = callable(getattr(self, "derivatives", None))
        if order not in ((0, 1, 2, 3) if general else (0, 1, 2)):
            raise ValueError("order must be 0, 1 or 2" + (" or 3" if general else
                                                          f" for a {self.kind} surface"))
        u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        shape = u.shape
        if order == 3:
            X = self.derivatives(u.ravel(), v.ravel(), 3)
            out = [X[(a, t - a)] for t in range(4) for a in range(t, -1, -1)]
        else:
            out = self._evaluate(u.ravel(), v.ravel(), order)
        out = [o.reshape((*shape, 3)) for o in out]
        return SurfaceEval(*out)

    @abstractmethod
    def _evaluate(self, u: np.ndarray, v: np.ndarray, order: int) -> list[np.ndarray]:
        """Flat ``(n,)`` parameters to ``[p, du, dv, (duu, duv, dvv)]`` of ``(n, 3)``."""

    def points(self, u, v) -> np.ndarray:
        """Points ``x(u, v)``, shape ``S + (3,)``."""
        return self.evaluate(u, v, 0).p

    def normals(self, u, v) -> np.ndarray:
        """Unit normals ``x_u x x_v / |x_u x x_v|``, shape ``S + (3,)``.

        At a singular point of the parametrization (a cone apex) the normal
        is undefined and NaN is returned there; surfaces whose singular points
        still have a tangent plane (sphere poles) override this.
        """
        ev = self.evaluate(u, v, 1)
        a, b = ev.du, ev.dv             # np.cross's products, without its axis handling
        n = np.empty_like(a)
        n[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
        n[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
        n[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        scale = np.maximum(np.linalg.norm(ev.du, axis=-1), np.linalg.norm(ev.dv, axis=-1))
        singular = norm <= 1e-12 * scale[..., None] ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(singular, np.nan, n / norm)

    # bounds -----------------------------------------------------------------
    @abstractmethod
    def extent(self, directions, rects) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``d . x(u, v)`` over parameter rectangles.

        Parameters
        ----------
        directions : (k, 3) array_like
            Directions ``d`` (need not be unit).
        rects : (n, 4) array_like
            Rectangles ``[u0, u1, v0, v1]``.

        Returns
        -------
        lo, hi : (n, k) ndarray
            ``lo <= d . x(u, v) <= hi`` for every (u, v) in the rectangle —
            exact extrema for analytic surfaces, never smaller than the truth.
        """

    def paired_extent(self, directions, rects, chunk: int = 48) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``(n,)`` of ``d_i . x`` over rectangle i, for paired rows
        ``directions (n, 3)`` and ``rects (n, 4)`` (the diagonal of
        :meth:`extent`). This generic version takes the diagonal in blocks;
        surfaces whose extents are elementwise override it."""
        d = np.asarray(directions, dtype=float)
        r = as_rects(rects)
        n = len(r)
        lo, hi = np.empty(n), np.empty(n)
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            elo, ehi = self.extent(d[s:e], r[s:e])
            k = np.arange(e - s)
            lo[s:e], hi[s:e] = elo[k, k], ehi[k, k]
        return lo, hi

    def box(self, rects, transform=None) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned boxes ``(n, 3)`` of the image of each rectangle.

        With ``transform`` the box is taken in its parent frame: the extents
        are computed along the parent axes pulled back into the surface frame,
        so a rotated surface gets its own tight box, not a box of a box.
        """
        if transform is None:
            R, t = np.eye(3), np.zeros(3)
        else:
            R, t = transform.matrix3, transform.translation
        lo, hi = self.extent(R, as_rects(rects))
        return lo + t, hi + t

    # parameter domain --------------------------------------------------------
    def domain(self) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
        """Limits of u and of v where the parametrization is valid (None: any).

        The sphere's latitude, a spline's sample range, a patch's unit square.
        """
        return (None, None)

    def check_rect(self, rect) -> None:
        """Raise :class:`GeometryError` if a region's bounding rectangle leaves
        the surface's valid domain.

        Along a periodic direction a region may not span more than one period
        (it would cover part of the surface twice); elsewhere it must stay
        within :meth:`domain` (to a relative slack of 1e-9). Subclasses
        extend it with limits of their own.
        """
        u0, u1, v0, v1 = (float(x) for x in rect)
        for name, (lo, hi), period, dom in zip(("uRange", "vRange"), ((u0, u1), (v0, v1)),
                                               self.periods, self.domain(), strict=True):
            if period is not None and hi - lo > period * (1 + 1e-12) + 1e-12:
                raise GeometryError(
                    f"region spans {hi - lo:.12g}, more than one period ({period:.12g})", name)
            if dom is not None:
                slack = DOMAIN_SLACK * max(1.0, dom[1] - dom[0])
                if lo < dom[0] - slack or hi > dom[1] + slack:
                    raise GeometryError(
                        f"[{lo:.6g}, {hi:.6g}] leaves the {self.kind}'s domain "
                        f"[{dom[0]:.6g}, {dom[1]:.6g}]", name)

    # identity ----------------------------------------------------------------
    @abstractmethod
    def _key(self) -> tuple:
        """Parameters that define the surface, for equality."""

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Surface) or other.kind != self.kind:
            return NotImplemented if not isinstance(other, Surface) else False
        a, b = self._key(), other._key()
        return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))

    def __hash__(self) -> int:
        return hash((self.kind, len(self._key())))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(map(repr, self._key()))})"


def positive(value, parameter: str) -> float:
    """``value`` as a finite float > 0, else a GeometryError naming ``parameter``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise GeometryError(f"must be a number (got {value!r})", parameter) from None
    if not np.isfinite(x) or x <= 0:
        raise GeometryError(f"must be a finite number > 0 (got {x!r})", parameter)
    return x


def finite_array(value, shape_tail: tuple[int, ...], parameter: str, min_len: int = 0):
    """``value`` as a finite float array of shape ``(n,) + shape_tail``."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be an array of numbers", parameter) from None
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        want = "(n" + "".join(f", {s}" for s in shape_tail) + ")"
        raise GeometryError(f"must have shape {want} (got {a.shape})", parameter)
    if len(a) < min_len:
        raise GeometryError(f"needs at least {min_len} values (got {len(a)})", parameter)
    if not np.all(np.isfinite(a)):
        raise GeometryError("must be finite (NaN or infinity found)", parameter)
    return a
