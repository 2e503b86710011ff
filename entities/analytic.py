"""Analytic surfaces: plane, cylinder, cone, sphere, torus, catenoid.

Parametrizations are the scene contract's (all angles in radians). Every
extent is exact: along a direction d, ``d . x`` is linear in
``c(θ) = d_x cos θ + d_y sin θ`` for a fixed profile parameter, so its extrema
over a rectangle lie at the extreme values of c over the angle interval,
and the remaining one-dimensional problem has a closed form.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from .errors import GeometryError
from .surface import DOMAIN_SLACK, TWO_PI, Surface, positive, trig_range

__all__ = ["Catenoid", "Cone", "Cylinder", "Plane", "Sphere", "Torus"]



def _stack(*cols) -> np.ndarray:
    """Columns (arrays of one length, or scalars) side by side, ``(n, k)``
    (filled in place: the hot path of every small evaluation)."""
    n = max(np.size(c) for c in cols)
    out = np.empty((n, len(cols)))
    for k, c in enumerate(cols):
        out[:, k] = c
    return out


def _zeros(n: int) -> np.ndarray:
    return np.zeros((n, 3))


class Plane(Surface):
    """The plane ``x(u, v) = (u, v, 0)``; both ranges or loops are required."""

    kind = "plane"

    def _evaluate(self, u, v, order):
        n = u.size
        out = [_stack(u, v, 0.0)]
        if order >= 1:
            out += [np.tile([1.0, 0.0, 0.0], (n, 1)), np.tile([0.0, 1.0, 0.0], (n, 1))]
        if order >= 2:
            out += [_zeros(n), _zeros(n), _zeros(n)]
        return out

    def normals(self, u, v):
        shape = np.broadcast_shapes(np.shape(u), np.shape(v))
        return np.broadcast_to([0.0, 0.0, 1.0], (*shape, 3)).copy()

    def extent(self, directions, rects):
        d = np.asarray(directions, dtype=float)
        r = np.asarray(rects, dtype=float)
        au = d[None, :, 0] * r[:, 0:2, None]   # (n, 2, k)
        av = d[None, :, 1] * r[:, 2:4, None]
        return au.min(1) + av.min(1), au.max(1) + av.max(1)

    def paired_extent(self, directions, rects, chunk: int = 0):
        d = np.asarray(directions, dtype=float)
        r = np.asarray(rects, dtype=float)
        au = d[:, 0, None] * r[:, 0:2]                 # (n, 2)
        av = d[:, 1, None] * r[:, 2:4]
        return au.min(1) + av.min(1), au.max(1) + av.max(1)

    def _key(self):
        return ()


class _Axisymmetric(Surface):
    """Surfaces ``(F(s) cos θ, F(s) sin θ, G(s))`` about the local z axis.

    ``_angle`` says which parameter is θ (0: u, 1: v); the other is the
    profile parameter s. Subclasses give the exact range of
    ``c F(s) + dz G(s)`` over an s-interval in :meth:`_profile_range`.
    """

    _angle = 0

    def extent(self, directions, rects):
        d = np.asarray(directions, dtype=float)
        r = np.asarray(rects, dtype=float)
        a = 2 * self._angle
        s = 2 - a
        a0, a1 = r[:, a, None], r[:, a + 1, None]
        s0, s1 = r[:, s, None], r[:, s + 1, None]
        cmin, cmax = trig_range(d[:, 0], d[:, 1], a0, a1)      # (n, k)
        dz = d[None, :, 2]
        lo1, hi1 = self._profile_range(cmin, dz, s0, s1)
        lo2, hi2 = self._profile_range(cmax, dz, s0, s1)
        return np.minimum(lo1, lo2), np.maximum(hi1, hi2)

    def paired_extent(self, directions, rects, chunk: int = 0):
        # the same formulas row by row: every step is elementwise
        d = np.asarray(directions, dtype=float)
        r = np.asarray(rects, dtype=float)
        a = 2 * self._angle
        s = 2 - a
        cmin, cmax = trig_range(d[:, 0], d[:, 1], r[:, a], r[:, a + 1])
        lo1, hi1 = self._profile_range(cmin, d[:, 2], r[:, s], r[:, s + 1])
        lo2, hi2 = self._profile_range(cmax, d[:, 2], r[:, s], r[:, s + 1])
        return np.minimum(lo1, lo2), np.maximum(hi1, hi2)

    @abstractmethod
    def _profile_range(self, c, dz, s0, s1) -> tuple[np.ndarray, np.ndarray]:
        """Exact range of ``c F(s) + dz G(s)`` for s in ``[s0, s1]``."""


class Cylinder(_Axisymmetric):
    """``x(u, v) = (r cos u, r sin u, v)``; vRange (or loops) required."""

    kind = "cylinder"
    periods = (TWO_PI, None)
    default_u_range = (0.0, TWO_PI)

    def __init__(self, radius: float):
        self.radius = positive(radius, "radius")

    def _evaluate(self, u, v, order):
        r = self.radius
        c, s = np.cos(u), np.sin(u)
        out = [_stack(r * c, r * s, v)]
        if order >= 1:
            out += [_stack(-r * s, r * c, 0.0), np.tile([0.0, 0.0, 1.0], (u.size, 1))]
        if order >= 2:
            out += [_stack(-r * c, -r * s, 0.0), _zeros(u.size), _zeros(u.size)]
        return out

    def _profile_range(self, c, dz, s0, s1):
        ends = np.minimum(dz * s0, dz * s1), np.maximum(dz * s0, dz * s1)
        return c * self.radius + ends[0], c * self.radius + ends[1]

    def _key(self):
        return (self.radius,)


class Cone(_Axisymmetric):
    """``x(u, v) = ((r0 + v tan α) cos u, (r0 + v tan α) sin u, v)``.

    ``radius`` is r0 (at v = 0), ``half_angle`` α with |α| < π/2; the region
    must keep the radius non-negative (it may reach 0 at the apex).
    """

    kind = "cone"
    periods = (TWO_PI, None)
    default_u_range = (0.0, TWO_PI)

    def __init__(self, radius: float, half_angle: float):
        self.radius = positive(radius, "radius")
        try:
            a = float(half_angle)
        except (TypeError, ValueError):
            raise GeometryError(f"must be a number (got {half_angle!r})", "halfAngle") from None
        if not np.isfinite(a) or abs(a) >= np.pi / 2:
            raise GeometryError(f"must satisfy |halfAngle| < pi/2 (got {a!r})", "halfAngle")
        self.half_angle = a
        self.slope = float(np.tan(a))

    def radius_at(self, v) -> np.ndarray:
        """Radius ``r0 + v tan α`` of the parallel circle at ``v``."""
        return self.radius + np.asarray(v, dtype=float) * self.slope

    def _evaluate(self, u, v, order):
        k = self.slope
        rho = self.radius_at(v)
        c, s = np.cos(u), np.sin(u)
        out = [_stack(rho * c, rho * s, v)]
        if order >= 1:
            out += [_stack(-rho * s, rho * c, 0.0), _stack(k * c, k * s, 1.0)]
        if order >= 2:
            out += [_stack(-rho * c, -rho * s, 0.0), _stack(-k * s, k * c, 0.0), _zeros(u.size)]
        return out

    def _profile_range(self, c, dz, s0, s1):
        # c (r0 + k s) + dz s is linear in s.
        f0 = c * self.radius_at(s0) + dz * s0
        f1 = c * self.radius_at(s1) + dz * s1
        return np.minimum(f0, f1), np.maximum(f0, f1)

    def check_rect(self, rect):
        super().check_rect(rect)
        v0, v1 = float(rect[2]), float(rect[3])
        rmin = min(self.radius_at(v0), self.radius_at(v1))
        if rmin < -DOMAIN_SLACK * max(1.0, self.radius):
            raise GeometryError(
                f"cone radius r0 + v tan(halfAngle) becomes negative ({rmin:.6g}) inside "
                f"v in [{v0:.6g}, {v1:.6g}]; the apex is at v = {-self.radius / self.slope:.6g}",
                "vRange")

    def _key(self):
        return (self.radius, self.half_angle)


class Sphere(_Axisymmetric):
    """``x(u, v) = R (cos v cos u, cos v sin u, sin v)``, v ∈ [-π/2, π/2]."""

    kind = "sphere"
    periods = (TWO_PI, None)
    default_u_range = (0.0, TWO_PI)
    default_v_range = (-np.pi / 2, np.pi / 2)

    def __init__(self, radius: float):
        self.radius = positive(radius, "radius")

    def _evaluate(self, u, v, order):
        R = self.radius
        cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
        out = [_stack(R * cv * cu, R * cv * su, R * sv)]
        if order >= 1:
            out += [_stack(-R * cv * su, R * cv * cu, 0.0),
                    _stack(-R * sv * cu, -R * sv * su, R * cv)]
        if order >= 2:
            out += [_stack(-R * cv * cu, -R * cv * su, 0.0),
                    _stack(R * sv * su, -R * sv * cu, 0.0),
                    _stack(-R * cv * cu, -R * cv * su, -R * sv)]
        return out

    def normals(self, u, v):
        """Outward unit normals ``x / R`` — defined at the poles too."""
        return self.points(u, v) / self.radius

    def _profile_range(self, c, dz, s0, s1):
        R = self.radius
        return trig_range(R * c, R * dz, s0, s1)

    def domain(self):
        return (None, (-np.pi / 2, np.pi / 2))

    def _key(self):
        return (self.radius,)


class Torus(_Axisymmetric):
    """``x(u, v) = ((R + r cos u) cos v, (R + r cos u) sin v, r sin u)``.

    u runs around the tube, v around the axis; 0 < r < R.
    """

    kind = "torus"
    periods = (TWO_PI, TWO_PI)
    default_u_range = (0.0, TWO_PI)
    default_v_range = (0.0, TWO_PI)
    _angle = 1

    def __init__(self, major_radius: float, minor_radius: float):
        self.major_radius = positive(major_radius, "majorRadius")
        self.minor_radius = positive(minor_radius, "minorRadius")
        if self.minor_radius >= self.major_radius:
            raise GeometryError(
                f"must be smaller than majorRadius ({self.major_radius!r}); got "
                f"{self.minor_radius!r} (a spindle or horn torus self-intersects)",
                "minorRadius")

    def _evaluate(self, u, v, order):
        R, r = self.major_radius, self.minor_radius
        cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
        rho = R + r * cu
        out = [_stack(rho * cv, rho * sv, r * su)]
        if order >= 1:
            out += [_stack(-r * su * cv, -r * su * sv, r * cu), _stack(-rho * sv, rho * cv, 0.0)]
        if order >= 2:
            out += [_stack(-r * cu * cv, -r * cu * sv, -r * su),
                    _stack(r * su * sv, -r * su * cv, 0.0),
                    _stack(-rho * cv, -rho * sv, 0.0)]
        return out

    def _profile_range(self, c, dz, s0, s1):
        # c (R + r cos u) + dz r sin u
        r = self.minor_radius
        lo, hi = trig_range(r * c, r * dz, s0, s1)
        return c * self.major_radius + lo, c * self.major_radius + hi

    def _key(self):
        return (self.major_radius, self.minor_radius)


class Catenoid(_Axisymmetric):
    """``x(u, v) = (a cosh v cos u, a cosh v sin u, a v)``; vRange required."""

    kind = "catenoid"
    periods = (TWO_PI, None)
    default_u_range = (0.0, TWO_PI)

    def __init__(self, a: float):
        self.a = positive(a, "a")

    def _evaluate(self, u, v, order):
        a = self.a
        cu, su, ch, sh = np.cos(u), np.sin(u), np.cosh(v), np.sinh(v)
        out = [_stack(a * ch * cu, a * ch * su, a * v)]
        if order >= 1:
            out += [_stack(-a * ch * su, a * ch * cu, 0.0), _stack(a * sh * cu, a * sh * su, a)]
        if order >= 2:
            out += [_stack(-a * ch * cu, -a * ch * su, 0.0),
                    _stack(-a * sh * su, a * sh * cu, 0.0),
                    _stack(a * ch * cu, a * ch * su, 0.0)]
        return out

    def _profile_range(self, c, dz, s0, s1):
        # h(s) = a (c cosh s + dz s); h' = 0 at sinh s = -dz / c.
        a = self.a
        c, dz, s0, s1 = np.broadcast_arrays(c, dz, s0, s1)
        f0 = a * (c * np.cosh(s0) + dz * s0)
        f1 = a * (c * np.cosh(s1) + dz * s1)
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = np.arcsinh(-dz / c)
        inside = (c != 0) & (sc > s0) & (sc < s1)
        fc = np.where(inside, a * (c * np.cosh(np.where(inside, sc, 0.0)) + dz * sc), f0)
        return np.minimum(np.minimum(f0, f1), fc), np.maximum(np.maximum(f0, f1), fc)

    def _key(self):
        return (self.a,)
