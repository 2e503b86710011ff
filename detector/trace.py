"""Tracing intersection curves into polylines: march along n_a x n_b with
Newton correction (the paper's curve segments, Sec. 3.3), kept where both
materials are present."""

from __future__ import annotations

import numpy as np

from .core import Context, PosedEntity

__all__ = ["trace_curves"]

_STEPS_PER_SIZE = 64      # marching steps across the smaller entity's box
_MAX_STEPS = 4000


def _frame(p: PosedEntity, u, v):
    ev = p.entity.surface.evaluate(np.atleast_1d(u), np.atleast_1d(v), 1)
    w = p.world
    return w.apply(ev.p)[0], w.apply_vector(ev.du)[0], w.apply_vector(ev.dv)[0]


def _full_period(p: PosedEntity) -> list[bool]:
    r, per = p.entity.rect, p.entity.surface.periods
    return [per[k] is not None and r[2 * k + 1] - r[2 * k] >= per[k] * (1 - 1e-12)
            for k in (0, 1)]


def _in_rect(p: PosedEntity, uv, full) -> bool:
    r = p.entity.rect
    return all(full[k] or (r[2 * k] - 1e-12 <= uv[k] <= r[2 * k + 1] + 1e-12) for k in (0, 1))


def _correct(a, b, y, tol, iterations=8):
    for _ in range(iterations):
        pa, au, av = _frame(a, y[0], y[1])
        pb, bs, bt = _frame(b, y[2], y[3])
        g = pa - pb
        if np.linalg.norm(g) < tol:
            return y, True
        J = np.column_stack([au, av, -bs, -bt])
        y = y - J.T @ np.linalg.solve(J @ J.T + 1e-300 * np.eye(3), g)
    return y, bool(np.linalg.norm(g) < 10 * tol)


def _march(a, b, y0, h, direction, tol, start):
    fa, fb = _full_period(a), _full_period(b)
    ys, y = [], y0.copy()
    for i in range(_MAX_STEPS):
        _, au, av = _frame(a, y[0], y[1])
        _, bs, bt = _frame(b, y[2], y[3])
        t = np.cross(np.cross(au, av), np.cross(bs, bt))
        nt = np.linalg.norm(t)
        if nt < 1e-14 * (np.linalg.norm(au) * np.linalg.norm(bs) + 1e-300) ** 2:
            break                                   # tangency: the curve ends here
        step = direction * h * t / nt
        da = np.linalg.lstsq(np.column_stack([au, av]), step, rcond=None)[0]
        db = np.linalg.lstsq(np.column_stack([bs, bt]), step, rcond=None)[0]
        y, ok = _correct(a, b, y + np.concatenate([da, db]), tol)
        if not ok or not (_in_rect(a, y[:2], fa) and _in_rect(b, y[2:], fb)):
            break
        ys.append(y.copy())
        if i > 2 and np.linalg.norm(a.world.apply(a.entity.surface.points(y[0], y[1]))
                                    - start) < 0.75 * h:
            return ys, True                         # closed loop
    return ys, False


def trace_curves(a: PosedEntity, b: PosedEntity, roots: np.ndarray, ctx: Context,
                 limit: int = 16) -> list[np.ndarray]:
    """World polylines of the intersection curves through ``roots (k, 4)``,
    cut to where both materials are present. At most ``limit`` curves."""
    la, ha = a.entity.bounds(a.pose)
    lb, hb = b.entity.bounds(b.pose)
    h = min(np.linalg.norm(ha - la), np.linalg.norm(hb - lb)) / _STEPS_PER_SIZE
    # a small curve (a shallow penetration's loop) needs steps of its own size
    xyz = a.world.apply(a.entity.surface.points(roots[:, 0], roots[:, 1]))
    spread = float(np.max(np.ptp(xyz, axis=0))) if len(xyz) > 1 else 0.0
    if spread > 0:
        h = min(h, spread / 16)
    tol = max(ctx.tol.geometric, 1e-12 * h)
    polylines: list[np.ndarray] = []
    covered = np.zeros((0, 3))
    for y0 in roots:
        start = a.world.apply(a.entity.surface.points(y0[0], y0[1]))
        if len(covered) and np.min(np.linalg.norm(covered - start, axis=1)) < h:
            continue
        fwd, closed = _march(a, b, y0, h, 1.0, tol, start)
        back = [] if closed else _march(a, b, y0, h, -1.0, tol, start)[0]
        ys = np.array([*back[::-1], y0, *fwd])
        pts = a.world.apply(a.entity.surface.points(ys[:, 0], ys[:, 1]))
        if closed:
            pts, ys = np.vstack([pts, pts[:1]]), np.vstack([ys, ys[:1]])
        covered = np.vstack([covered, pts])
        inside = (a.material(ys[:, :2]) * b.material(ys[:, 2:])).astype(bool)
        # runs of consecutive material points
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
        for s, e in zip(edges[::2], edges[1::2], strict=True):
            if e - s >= 2:
                polylines.append(pts[s:e])
        if len(polylines) >= limit:
            break
    return polylines
