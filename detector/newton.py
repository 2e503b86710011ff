"""Newton iterations on the intersection and closest-point conditions.

The paper's Eq. 21: with ``y = (u, v, s, t, λ1..λ4)``,

    G(y) = [x_a(u, v) - x_b(s, t);  u - a_u - b_u sin λ1;  ...] = 0,

seven equations in eight unknowns, solved by Newton with the Moore–Penrose
pseudo-inverse, ``Δy = -Gyᵀ (Gy Gyᵀ)⁻¹ G``. The sine substitution (Eq. 7)
keeps every iterate inside the entities' parameter rectangles. All
functions here are batched: many seeds are iterated at once.
"""

from __future__ import annotations

import numpy as np

from cadlink.entities import Surface, Transform

__all__ = ["closest_pair", "closest_points", "intersect"]

#: Consecutive steps of :func:`closest_pair` that lower no row's objective by
#: more than rounding (and leave none to retry lightly damped), after which
#: it stops.
_IDLE = 5


def _eval(surface: Surface, world: Transform, u, v):
    ev = surface.evaluate(u, v, 1)
    return world.apply(ev.p), world.apply_vector(ev.du), world.apply_vector(ev.dv)


def intersect(sa: Surface, wa: Transform, rect_a, sb: Surface, wb: Transform, rect_b,
              seeds: np.ndarray, tol: float, iterations: int = 12):
    """Batched Moore–Penrose Newton on Eq. 21 from ``seeds (n, 4)`` = (u, v, s, t).

    Rows that converge, or whose residual stops shrinking (Newton from a
    seed far from any root), leave the active set early.

    Returns
    -------
    y : (n, 4) ndarray
        Final parameters (always inside the rectangles).
    ok : (n,) bool
        ``|x_a(u, v) - x_b(s, t)| < tol`` at the end.
    """
    box = np.concatenate([np.asarray(rect_a, float), np.asarray(rect_b, float)])
    mid = 0.5 * (box[0::2] + box[1::2])          # a_i of Eq. 7, order u v s t
    half = 0.5 * (box[1::2] - box[0::2])          # b_i
    y = np.clip(np.asarray(seeds, float), box[0::2], box[1::2])
    lam = np.arcsin(np.clip((y - mid) / half, -1.0, 1.0))
    y = mid + half * np.sin(lam)
    n = len(y)
    ok = np.zeros(n, dtype=bool)
    active = np.arange(n)
    prev = np.full(n, np.inf)
    eye7 = np.eye(7)
    for it in range(iterations + 1):
        if not len(active):
            break
        ya, la = y[active], lam[active]
        pa, au, av = _eval(sa, wa, ya[:, 0], ya[:, 1])
        pb, bs, bt = _eval(sb, wb, ya[:, 2], ya[:, 3])
        g = np.empty((len(active), 7))
        g[:, :3] = pa - pb
        g[:, 3:] = ya - mid - half * np.sin(la)
        res = np.linalg.norm(g[:, :3], axis=1)
        done = res < tol
        ok[active[done]] = True
        # quadratic convergence halves the residual at least; a row that does
        # not is heading nowhere from this seed
        stalled = (res > 0.5 * prev[active]) & (it >= 3)
        if it == iterations:
            break
        keep = ~done & ~stalled & np.isfinite(res)
        prev[active] = res
        active, ya, la, g = active[keep], ya[keep], la[keep], g[keep]
        au, av, bs, bt = au[keep], av[keep], bs[keep], bt[keep]
        if not len(active):
            break
        J = np.zeros((len(active), 7, 8))
        J[:, :3, 0], J[:, :3, 1], J[:, :3, 2], J[:, :3, 3] = au, av, -bs, -bt
        J[:, 3:, :4] = np.eye(4)
        J[:, 3:, 4:] = -(half * np.cos(la))[:, :, None] * np.eye(4)
        # the minimum-norm step in parameters measured in their rectangles'
        # half-widths: a patch's (u, v) scaled with its size (a length
        # parameter under a scale of the scene) takes the same steps
        J[:, :, :4] *= half
        JJt = J @ J.transpose(0, 2, 1)
        damp = 1e-14 * np.trace(JJt, axis1=1, axis2=2)[:, None, None] + 1e-300
        w = np.linalg.solve(JJt + damp * eye7, g[..., None])
        step = -(J.transpose(0, 2, 1) @ w)[..., 0]
        step[:, :4] *= half
        step = np.where(np.isfinite(step), step, 0.0)
        lam[active] = la + step[:, 4:]
        # the substitution pins the parameters inside the box: y = a + b sin λ
        y[active] = np.clip(ya + step[:, :4], box[0::2], box[1::2])
    return y, ok


def closest_points(sa: Surface, wa: Transform, rect_a, sb: Surface, wb: Transform, rect_b,
                   seeds: np.ndarray, iterations: int = 30):
    """Batched damped Gauss–Newton on ``min |x_a(u, v) - x_b(s, t)|`` inside the
    rectangles (projected onto them). Returns ``y (n, 4)`` and distances
    ``(n,)`` of the best iterate of each row."""
    lo = np.concatenate([np.asarray(rect_a, float)[0::2], np.asarray(rect_b, float)[0::2]])
    hi = np.concatenate([np.asarray(rect_a, float)[1::2], np.asarray(rect_b, float)[1::2]])
    y = np.clip(np.asarray(seeds, float), lo, hi)
    mu = np.full(len(y), 1e-6)
    best = np.full(len(y), np.inf)
    best_y = y.copy()
    for _ in range(iterations):
        pa, au, av = _eval(sa, wa, y[:, 0], y[:, 1])
        pb, bs, bt = _eval(sb, wb, y[:, 2], y[:, 3])
        g = pa - pb
        d = np.linalg.norm(g, axis=1)
        better = d < best
        best, best_y[better] = np.where(better, d, best), y[better]
        J = np.stack([au, av, -bs, -bt], axis=2)              # (n, 3, 4)
        JtJ = J.transpose(0, 2, 1) @ J
        scale = np.trace(JtJ, axis1=1, axis2=2)[:, None, None] + 1e-300
        A = JtJ + (mu[:, None, None] * scale) * np.eye(4)
        step = -np.linalg.solve(A, (J.transpose(0, 2, 1) @ g[..., None]))[..., 0]
        y = np.clip(y + np.where(np.isfinite(step), step, 0.0), lo, hi)
    # the last iterate, or an earlier better one (a rank-deficient problem,
    # such as concentric cylinders, can drift along its degenerate directions)
    pa = wa.apply(sa.points(y[:, 0], y[:, 1]))
    pb = wb.apply(sb.points(y[:, 2], y[:, 3]))
    d = np.linalg.norm(pa - pb, axis=1)
    worse = d > best
    y[worse], d[worse] = best_y[worse], best[worse]
    return y, d


def closest_pair(sa: Surface, wa: Transform, rect_a, sb: Surface, wb: Transform, rect_b,
                 seeds: np.ndarray, iterations: int = 40, rtol: float = 1e-10):
    """Batched full Newton on the closest-point conditions of two surfaces,
    for pairs apart (a non-zero residual, where Gauss–Newton stalls).

    ``f = |x_a(u, v) - x_b(s, t)|² / 2`` has gradient ``Jᵀ g`` and Hessian
    ``JᵀJ + (g · ∂²x_a) ⊕ (-g · ∂²x_b)`` (second derivatives of both
    surfaces); the step is damped (Levenberg) until f decreases, and
    parameters stay inside the rectangles.

    Returns
    -------
    y : (n, 4) ndarray
    dist : (n,) ndarray
        ``|x_a - x_b|`` at ``y``.
    converged : (n,) bool
        A stationary point inside the rectangles: the segment between the
        two points is normal to both surfaces to ``rtol`` (relative), or a
        constrained one on the rectangle's boundary.
    """
    lo = np.concatenate([np.asarray(rect_a, float)[0::2], np.asarray(rect_b, float)[0::2]])
    hi = np.concatenate([np.asarray(rect_a, float)[1::2], np.asarray(rect_b, float)[1::2]])
    y = np.clip(np.asarray(seeds, float).reshape(-1, 4), lo, hi)
    n = len(y)
    mu = np.full(n, 1e-9)

    def state(y):
        ea, eb = sa.evaluate(y[:, 0], y[:, 1], 2), sb.evaluate(y[:, 2], y[:, 3], 2)
        g = wa.apply(ea.p) - wb.apply(eb.p)
        J = np.stack([wa.apply_vector(ea.du), wa.apply_vector(ea.dv),
                      -wb.apply_vector(eb.du), -wb.apply_vector(eb.dv)], axis=2)
        H = J.transpose(0, 2, 1) @ J
        second = [(0, 0, ea.duu, wa, 1), (0, 1, ea.duv, wa, 1), (1, 1, ea.dvv, wa, 1),
                  (2, 2, eb.duu, wb, -1), (2, 3, eb.duv, wb, -1), (3, 3, eb.dvv, wb, -1)]
        for i, j, d2, w, s in second:
            h = s * np.einsum("ij,ij->i", g, w.apply_vector(d2))
            H[:, i, j] += h
            if i != j:
                H[:, j, i] += h
        grad = (J.transpose(0, 2, 1) @ g[..., None])[..., 0]
        return 0.5 * np.einsum("ij,ij->i", g, g), grad, H, J, g

    f, grad, H, J, g = state(y)
    eye = np.eye(4)
    idle = 0
    for _ in range(iterations):
        # the full Hessian where it is positive definite, Gauss-Newton's
        # elsewhere; Marquardt's diagonal damping, so that a degenerate
        # direction (a pole of a parametrization) does not stall the others
        JtJ = J.transpose(0, 2, 1) @ J
        pd = np.all(np.linalg.eigvalsh(H) > 0, axis=1)
        Hs = np.where(pd[:, None, None], H, JtJ)
        diag = np.maximum(np.abs(np.diagonal(Hs, axis1=1, axis2=2)),
                          1e-12 * np.abs(Hs).trace(axis1=1, axis2=2)[:, None] + 1e-300)
        step = -np.linalg.solve(Hs + mu[:, None, None] * (diag[:, :, None] * eye),
                                grad[..., None])[..., 0]
        step = np.where(np.isfinite(step), step, 0.0)
        y_new = np.clip(y + step, lo, hi)
        f_new, grad_new, H_new, J_new, g_new = state(y_new)
        ok = f_new <= f
        # progress: some row's objective falls by more than rounding, or a
        # rejected step is still lightly damped (a smaller one may gain)
        gained = np.any(ok & (f - f_new > 1e-14 * f + 1e-300) | ~ok & (mu < 1e2))
        y[ok], f[ok], grad[ok], H[ok], J[ok], g[ok] = (y_new[ok], f_new[ok], grad_new[ok],
                                                       H_new[ok], J_new[ok], g_new[ok])
        mu = np.where(ok, np.maximum(mu * 0.1, 1e-12), mu * 10.0)
        if np.all(np.abs(step) <= 1e-15 * (1 + np.abs(y))):
            break
        # a run of steps that gain nothing (drifting along a degenerate
        # direction: parallel planes, coaxial cylinders) ends the search
        idle = 0 if gained else idle + 1
        if idle >= _IDLE:
            break
    # stationarity: the gradient is normal to the active bounds, and small
    # relative to |g| |J| elsewhere
    free = (y > lo + 1e-12 * (hi - lo)) & (y < hi - 1e-12 * (hi - lo))
    # relative to the gap, with a floor for the round-off of the points
    # themselves (a gap of 1e-8 leaves a gradient of round-off size)
    reach = np.linalg.norm(wa.apply(sa.points(y[:, 0], y[:, 1])), axis=1)[:, None]
    size = (np.linalg.norm(g, axis=1)[:, None] + 1e-5 * (1.0 + reach)) \
        * np.linalg.norm(J, axis=(1, 2))[:, None] + 1e-300
    pinned = ~free & (np.sign(grad) == np.where(y <= lo + 1e-12 * (hi - lo), 1.0, -1.0))
    converged = np.all((np.abs(grad) <= rtol * size) | pinned, axis=1)
    return y, np.sqrt(2.0 * f), converged
