"""Bicubic patches: Ferguson/Hermite (the paper's Eq. 3–5) and Bezier.

Either basis is converted once to the power-basis coefficient tensor
``K (4, 4, 3)``, ``x(u, v) = sum_ij u^i v^j K_ij``, from which points and
derivatives are exact. Extents use the convex-hull property: the patch
restricted to a parameter rectangle is re-expressed exactly as a Bezier patch
and bounded by its 16 control points.
"""

from __future__ import annotations

from math import comb

import numpy as np

from .errors import GeometryError
from .surface import Surface, as_directions, as_rects

__all__ = ["BASES", "BERNSTEIN", "HERMITE", "Bicubic"]

#: The paper's Hermite matrix M: ``[1 u u^2 u^3] M = [H0 H1 H2 H3]``.
HERMITE = np.array([[1.0, 0.0, 0.0, 0.0],
                    [0.0, 0.0, 1.0, 0.0],
                    [-3.0, 3.0, -2.0, -1.0],
                    [2.0, -2.0, 1.0, 1.0]])
#: Bernstein matrix: ``[1 u u^2 u^3] BERNSTEIN = [B0 B1 B2 B3]``.
BERNSTEIN = np.array([[1.0, 0.0, 0.0, 0.0],
                      [-3.0, 3.0, 0.0, 0.0],
                      [3.0, -6.0, 3.0, 0.0],
                      [-1.0, 3.0, -3.0, 1.0]])
# Its inverse: Bezier control points from power coefficients.
_BERNSTEIN_INV = np.array([[1.0, 0.0, 0.0, 0.0],
                           [1.0, 1.0 / 3.0, 0.0, 0.0],
                           [1.0, 2.0 / 3.0, 1.0 / 3.0, 0.0],
                           [1.0, 1.0, 1.0, 1.0]])
BASES = ("hermite", "bezier")

_ROUND = 64.0 * np.finfo(float).eps
_I = np.arange(4)
# Binomials C(i, a) at [a, i] and the mask a <= i of the reparametrization.
_BINOM = np.array([[float(comb(i, a)) for i in range(4)] for a in range(4)])
_UPPER = _I[:, None] <= _I[None, :]
_EXP = np.where(_UPPER, _I[None, :] - _I[:, None], 0)


def _control_points(points) -> np.ndarray:
    try:
        p = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be an array of 3-vectors", "controlPoints") from None
    if p.shape == (4, 4, 3):
        p = p.reshape(16, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise GeometryError(
            f"must be 16 points of 3 coordinates, shape (16, 3) or (4, 4, 3) (got shape "
            f"{p.shape})", "controlPoints")
    if len(p) != 16:
        raise GeometryError(
            f"a bicubic patch needs exactly 16 control points (4x4, row-major); "
            f"{len(p)} were given", "controlPoints")
    if not np.all(np.isfinite(p)):
        raise GeometryError("must be finite (NaN or infinity found)", "controlPoints")
    return p


def _basis_token(basis) -> str:
    if not isinstance(basis, str) or basis not in BASES:
        raise GeometryError(f"must be 'hermite' or 'bezier' (got {basis!r})", "basis")
    return basis


def _powers(x: np.ndarray, order: int) -> list[np.ndarray]:
    """``[1 x x^2 x^3]`` and its derivatives up to ``order``, each ``(4, n)``."""
    one, zero = np.ones_like(x), np.zeros_like(x)
    out = [np.stack([one, x, x * x, x * x * x])]
    if order >= 1:
        out.append(np.stack([zero, one, 2.0 * x, 3.0 * x * x]))
    if order >= 2:
        out.append(np.stack([zero, zero, 2.0 * one, 6.0 * x]))
    return out


def _subnet(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(n, 4, 4)`` maps from power coefficients on [0, 1] to the Bezier
    control points of the restriction to ``[lo, hi]`` (``x = lo + (hi - lo) s``)."""
    h = (hi - lo)[:, None, None]
    t = _BINOM * lo[:, None, None] ** _EXP * h ** _I[None, :, None] * _UPPER
    return _BERNSTEIN_INV @ t


class Bicubic(Surface):
    """A bicubic patch on ``[0, 1]^2``.

    Parameters
    ----------
    control_points : (16, 3) or (4, 4, 3) array_like
        Row-major 4x4 array of vectors. ``hermite``: the corner-information
        matrix B (rows x(0,·), x(1,·), x_u(0,·), x_u(1,·); columns ·(v=0),
        ·(v=1), ·_v(v=0), ·_v(v=1)), ``x = U M B Mᵀ Vᵀ``. ``bezier``: the
        control net P, ``x = sum_ij B_i(u) B_j(v) P_ij``, i along u.
    basis : {"hermite", "bezier"}
    """

    kind = "bicubic"
    periods = (None, None)
    default_u_range = (0.0, 1.0)
    default_v_range = (0.0, 1.0)

    def __init__(self, control_points, basis: str = "hermite"):
        self.basis = _basis_token(basis)
        self.control_points = _control_points(control_points)
        g = self.control_points.reshape(4, 4, 3)
        m = HERMITE if self.basis == "hermite" else BERNSTEIN
        #: Power-basis coefficients: ``x(u, v) = sum_ij u^i v^j K[i, j]``.
        self.coefficients = np.einsum("ia,abc,jb->ijc", m, g, m)

    @classmethod
    def hermite(cls, corner_matrix) -> Bicubic:
        """The Ferguson patch of a 4x4 corner-information matrix of vectors."""
        return cls(corner_matrix, "hermite")

    @classmethod
    def bezier(cls, control_net) -> Bicubic:
        """The Bezier patch of a 4x4 control net (i along u)."""
        return cls(control_net, "bezier")

    @property
    def bezier_points(self) -> np.ndarray:
        """The patch's Bezier control net ``(4, 4, 3)``, i along u."""
        if self.basis == "bezier":
            return self.control_points.reshape(4, 4, 3).copy()
        b = _BERNSTEIN_INV
        return np.einsum("ai,ijc,bj->abc", b, self.coefficients, b)

    def _evaluate(self, u, v, order):
        # Contract u first with one (12, 4) @ (4, n) product per u-derivative,
        # then v by four broadcast multiply-adds; (.., n) layouts keep both fast.
        Kt = self.coefficients.reshape(4, 12).T
        U = _powers(u, order)
        V = _powers(v, order)
        UK = [(Kt @ a).reshape(4, 3, -1) for a in U]

        def ev(i, j):
            a, b = UK[i], V[j]
            return np.ascontiguousarray((a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
                                         + a[3] * b[3]).T)

        out = [ev(0, 0)]
        if order >= 1:
            out += [ev(1, 0), ev(0, 1)]
        if order >= 2:
            out += [ev(2, 0), ev(1, 1), ev(0, 2)]
        return out

    def extent(self, directions, rects):
        """Bounds of ``d . x`` from the Bezier net of each sub-patch.

        Exact re-expression of the restriction to each rectangle, then the
        convex-hull property: the bounds are the extreme values of ``d . P``
        over the 16 control points (tight at the corners, never too small).
        """
        d = as_directions(directions)
        r = as_rects(rects)
        qu = _subnet(r[:, 0], r[:, 1])
        qv = _subnet(r[:, 2], r[:, 3])
        K = self.coefficients
        kd = np.einsum("ijc,kc->ijk", K, d)
        net = np.einsum("najk,nbj->nabk", np.einsum("nai,ijk->najk", qu, kd), qv)
        kabs = np.einsum("ijc,kc->ijk", np.abs(K), np.abs(d))
        mag = np.einsum("najk,nbj->nabk", np.einsum("nai,ijk->najk", np.abs(qu), kabs),
                        np.abs(qv))
        n = len(r)
        net = net.reshape(n, 16, -1)
        slack = _ROUND * mag.reshape(n, 16, -1).max(axis=1)
        return net.min(axis=1) - slack, net.max(axis=1) + slack

    def domain(self):
        return ((0.0, 1.0), (0.0, 1.0))

    def _key(self):
        return (self.control_points, self.basis)
