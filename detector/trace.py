"""Tracing intersection curves into polylines: march along n_a x n_b with
Newton correction (the paper's curve segments, Sec. 3.3), kept where both
materials are present.

Every seed is marched forwards and backwards at once: the marchers are rows
of arrays and each step evaluates both surfaces once for all of them (and
the Newton correction a few times more), so a step costs a handful of numpy
calls whatever the number of curves. The step adapts to the curve: it
starts at the fine step ``h`` (1/16 of the roots' spread for a small loop,
else 1/64 of the smaller entity's box), doubles up to that coarse bound
while the corrector moves the predicted point by less than a fortieth of
the step, and a step whose corrector fails or moves the point by more than
a tenth of it is retried at half the length (down to ``h``). The chord
error stays below about a tenth of the step (a circle of radius r gets
steps of at most 0.2 r), and a long curve found through close roots is no
longer crossed in thousands of steps of the roots' size.
"""

from __future__ import annotations

import numpy as np

from .core import Context, PosedEntity

__all__ = ["trace_curves"]

_STEPS_PER_SIZE = 64      # coarse marching steps across the smaller entity's box
_MAX_STEPS = 4000         # steps per marcher (accepted or retried)
_NEWTON = 8               # corrector iterations
_BEND = 0.1               # corrector displacement / step above which the step is halved


class _Side:
    """One posed entity's evaluation on arrays: world points and partials."""

    def __init__(self, p: PosedEntity):
        self.p, self.surface, self.world = p, p.entity.surface, p.world
        r, per = p.entity.rect, self.surface.periods
        self.lo, self.hi = r[0::2] - 1e-12, r[1::2] + 1e-12
        self.full = np.array([per[k] is not None and r[2 * k + 1] - r[2 * k] >= per[k]
                              * (1 - 1e-12) for k in (0, 1)])

    def frame(self, uv: np.ndarray):
        ev = self.surface.evaluate(uv[:, 0], uv[:, 1], 1)
        w = self.world
        return w.apply(ev.p), w.apply_vector(ev.du), w.apply_vector(ev.dv)

    def in_rect(self, uv: np.ndarray) -> np.ndarray:
        return np.all(self.full | ((uv >= self.lo) & (uv <= self.hi)), axis=1)


def _cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise cross products of ``(m, 3)`` stacks (``np.cross`` costs more
    in its axis handling than in the products, at a marcher's sizes)."""
    out = np.empty_like(x)
    out[:, 0] = x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1]
    out[:, 1] = x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2]
    out[:, 2] = x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]
    return out


def _solve(M: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``M x = g`` for stacks ``(m, k, k)``, ``(m, k)``; singular rows by the
    pseudo-inverse (a tangency: the corrector then fails there, not the batch)."""
    try:
        return np.linalg.solve(M, g[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return (np.linalg.pinv(M) @ g[..., None])[..., 0]


def _correct(a: _Side, b: _Side, y: np.ndarray, tol: float):
    """Newton (minimum-norm, Eq. 21) from ``y (m, 4)`` onto both surfaces:
    the corrected points, whether each converged, its world point and the
    world partials there ``(au, av, bs, bt)`` (the next step's tangent)."""
    for _ in range(_NEWTON):
        pa, au, av = a.frame(y[:, :2])
        pb, bs, bt = b.frame(y[:, 2:])
        g = pa - pb
        done = np.linalg.norm(g, axis=1) < tol
        if done.all():
            return y, done, pa, (au, av, bs, bt)
        J = np.stack([au, av, -bs, -bt], axis=2)                      # (m, 3, 4)
        dy = np.einsum("mij,mi->mj", J, _solve(J @ J.transpose(0, 2, 1), g))
        y = np.where(done[:, None] | ~np.isfinite(dy), y, y - dy)
    pa, au, av = a.frame(y[:, :2])
    pb, bs, bt = b.frame(y[:, 2:])
    return y, np.linalg.norm(pa - pb, axis=1) < 10 * tol, pa, (au, av, bs, bt)


def _tangent_step(au, av, bs, bt, step):
    """Parameter increments of a world step ``(m, 3)`` on each surface (least
    squares on its two partials)."""
    def on(du, dv):
        A = np.stack([du, dv], axis=2)                                # (m, 3, 2)
        return _solve(A.transpose(0, 2, 1) @ A, np.einsum("mij,mi->mj", A, step))
    return np.hstack([on(au, av), on(bs, bt)])


def _march(a: _Side, b: _Side, y0: np.ndarray, direction: np.ndarray, h: float, h_max: float,
           tol: float):
    """March every row of ``y0 (m, 4)`` along ``direction (m,)`` x (n_a x n_b),
    at steps from ``h`` up to ``h_max`` as the curve's bending allows.

    Returns, per marcher, its accepted points ``(k, 4)`` and whether it came
    back to its start (a closed loop: the last point is then the one before
    the start)."""
    m = len(y0)
    y = y0.copy()
    start, au, av = a.frame(y0[:, :2])
    _, bs, bt = b.frame(y0[:, 2:])
    partials = np.stack([au, av, bs, bt], axis=1)                     # (m, 4, 3) at y
    here = start.copy()
    step = np.full(m, h)
    alive = np.ones(m, dtype=bool)
    closed = np.zeros(m, dtype=bool)
    travelled = np.zeros(m)
    trail: list[list[np.ndarray]] = [[] for _ in range(m)]
    for _ in range(_MAX_STEPS):
        k = np.flatnonzero(alive)
        if not len(k):
            break
        yk = y[k]
        au, av, bs, bt = partials[k].transpose(1, 0, 2)
        t = _cross(_cross(au, av), _cross(bs, bt))
        nt = np.linalg.norm(t, axis=1)
        scale = (np.linalg.norm(au, axis=1) * np.linalg.norm(bs, axis=1) + 1e-300) ** 2
        tangent = ~(nt >= 1e-14 * scale)               # tangency (or NaN): the curve ends here
        hk = step[k]
        d = (direction[k] * hk / np.where(tangent, 1.0, nt))[:, None] * t
        ynew, ok, pnew, fnew = _correct(a, b, yk + _tangent_step(au, av, bs, bt, d), tol)
        ok &= a.in_rect(ynew[:, :2]) & b.in_rect(ynew[:, 2:]) & ~tangent
        bent = np.linalg.norm(pnew - (here[k] + d), axis=1) / hk
        ok &= bent <= 1.0                  # moved farther than the step: another branch
        coarse = hk > h * (1 + 1e-9)
        # a failed or bent step longer than h is retried at half the length
        retry = coarse & (~ok | (bent > _BEND)) & ~tangent
        step[k[retry]] = np.maximum(h, 0.5 * hk[retry])
        accept = ok & ~retry
        alive[k[~accept & ~retry]] = False
        ka = k[accept]
        if not len(ka):
            continue
        ya, pa, ha_ = ynew[accept], pnew[accept], hk[accept]
        # back at the start (it lies on the last chord, the chord long enough
        # past the first steps): a closed loop, ending before the start
        c = pa - here[ka]
        s = np.clip(np.einsum("ij,ij->i", start[ka] - here[ka], c)
                    / np.maximum(np.einsum("ij,ij->i", c, c), 1e-300), 0.0, 1.0)
        near = np.linalg.norm(here[ka] + s[:, None] * c - start[ka], axis=1)
        back = (travelled[ka] > 2.5 * h) & (near < 0.25 * ha_)
        closed[ka[back]] = True
        alive[ka[back]] = False
        on = ~back
        for i, row in zip(ka[on], ya[on], strict=True):
            trail[i].append(row)
        y[ka], here[ka] = ya, pa
        partials[ka] = np.stack(fnew, axis=1)[accept]
        travelled[ka] += ha_
        # grow where the corrector barely moved the point
        step[ka] = np.where(bent[accept] < 0.25 * _BEND, np.minimum(h_max, 2 * ha_), ha_)
    return [np.array(tr).reshape(-1, 4) for tr in trail], closed


def _to_segments(x: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Distance of each point ``x (n, 3)`` to the nearest segment ``p0 -> p1``."""
    if not len(p0):
        return np.full(len(x), np.inf)
    c = p1 - p0                                                       # (s, 3)
    w = x[:, None, :] - p0[None]                                      # (n, s, 3)
    t = np.clip(np.einsum("nsj,sj->ns", w, c) / np.maximum(np.einsum("sj,sj->s", c, c),
                                                            1e-300), 0.0, 1.0)
    return np.min(np.linalg.norm(w - t[..., None] * c[None], axis=2), axis=1)


def _spaced(xyz: np.ndarray, h: float) -> np.ndarray:
    """Indices of seeds in order, one per ``h`` cell (the others are on the
    same curve as a kept one, or too close to tell)."""
    _, first = np.unique(np.floor(xyz / h), axis=0, return_index=True)
    return np.sort(first)


def trace_curves(a: PosedEntity, b: PosedEntity, roots: np.ndarray, ctx: Context,
                 limit: int = 16) -> list[np.ndarray]:
    """World polylines of the intersection curves through ``roots (k, 4)``,
    cut to where both materials are present. At most ``limit`` curves."""
    la, ha = a.entity.bounds(a.pose)
    lb, hb = b.entity.bounds(b.pose)
    h_max = min(np.linalg.norm(ha - la), np.linalg.norm(hb - lb)) / _STEPS_PER_SIZE
    h = h_max
    # a small curve (a shallow penetration's loop) needs steps of its own size
    sa, sb = _Side(a), _Side(b)
    xyz = sa.world.apply(sa.surface.points(roots[:, 0], roots[:, 1])).reshape(-1, 3)
    spread = float(np.max(np.ptp(xyz, axis=0))) if len(xyz) > 1 else 0.0
    if spread > 0:
        h = min(h, spread / 16)
    tol = max(ctx.tol.geometric, 1e-12 * h)
    polylines: list[np.ndarray] = []
    seg0, seg1 = np.zeros((0, 3)), np.zeros((0, 3))     # the traced chords
    todo = np.arange(len(roots))
    while len(todo) and len(polylines) < limit:
        todo = todo[_to_segments(xyz[todo], seg0, seg1) >= h]
        if not len(todo):
            break
        batch = todo[_spaced(xyz[todo], 4 * h)][:2 * limit]
        todo = np.setdiff1d(todo, batch)
        y0 = np.vstack([roots[batch], roots[batch]])
        sign = np.repeat([1.0, -1.0], len(batch))
        trails, closed = _march(sa, sb, y0, sign, h, h_max, tol)
        n = len(batch)
        for j, s in enumerate(batch):
            if _to_segments(xyz[s][None], seg0, seg1)[0] < h:
                continue                            # traced through by an earlier seed
            fwd = trails[j]
            back = np.zeros((0, 4)) if closed[j] else trails[n + j]
            ys = np.vstack([back[::-1], roots[s][None], fwd])
            pts = sa.world.apply(sa.surface.points(ys[:, 0], ys[:, 1]))
            if closed[j]:
                pts, ys = np.vstack([pts, pts[:1]]), np.vstack([ys, ys[:1]])
            seg0, seg1 = np.vstack([seg0, pts[:-1]]), np.vstack([seg1, pts[1:]])
            if len(pts) == 1:
                seg0, seg1 = np.vstack([seg0, pts]), np.vstack([seg1, pts])
            inside = (a.material(ys[:, :2]) * b.material(ys[:, 2:])).astype(bool)
            # runs of consecutive material points
            edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
            for e0, e1 in zip(edges[::2], edges[1::2], strict=True):
                if e1 - e0 >= 2:
                    polylines.append(pts[e0:e1])
            if len(polylines) >= limit:
                break
    return polylines
