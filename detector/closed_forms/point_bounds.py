"""Compiled point-distance bounds and the Lipschitz branch and bound on them.

:func:`detector.closed_forms.ball_distance.sampled_bound` covers one entity
with cells (a sphere's centre, a cylinder's axis segment, a plane's rect,
a plane's boundary pieces) and bounds the distance of each cell to the other
entity from below by the closed-form distance of its centre less its radius
(the distance to a set is 1-Lipschitz). Its inner loop is small arithmetic
repeated over a few dozen cells and up to 18 levels, per entity pair and
pose: in numpy each level costs about a millisecond of call overhead, so
the loop lives here as numba kernels (compiled once, cached on disk), on
pose-free tables built once per entity:

- :class:`Target`, an entity whose point distance (or a certified lower
  bound of it) has a closed form: a full sphere, an untrimmed torus, a
  whole-turn v-ranged cylinder, a whole-turn untrimmed surface of
  revolution (the distance to its profile's chords less their deviation),
  a plane trimmed by lines and arcs with its holes. A plane's material is
  classified by the same crossing test as
  :meth:`entities.Region.contains` (the arithmetic of its arrays,
  :attr:`entities.Region.crossing_rows`), a hole's boundary band
  belonging to the material as in
  :func:`~detector.closed_forms.planar_material.closed_material`;
- :class:`Source`, an entity's cells, as pieces (segments and arcs in the
  solid frame) or a plane's rect, with how far the entity lies from them.

Without numba the same functions run as plain Python (slowly).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from cadlink.entities import TOL

from ..core import PosedEntity
from .common import full_sphere, ranged_cylinder, untrimmed
from .planar_material import per_entity, plane_ok, plane_pieces

try:
    import numba
except ImportError:                          # pragma: no cover - plain Python kernels
    numba = None

__all__ = ["MAX_CELLS", "Source", "Target", "lower_distances", "order_bound", "source_of",
           "target_of"]

SPHERE, TORUS, CYLINDER, PLANE, REVOLUTION = range(5)

#: Live cells an order holds at once, and its subdivision levels.
MAX_CELLS = 1 << 15
LEVELS = 18
#: Chords per cubic piece of a revolution's profile (:func:`_profile_chords`).
CHORDS = 32


def _contiguous(table, names: tuple[str, ...]) -> None:
    """The named arrays of a frozen table as C-contiguous floats: one array
    layout for the kernels (one compiled signature)."""
    for name in names:
        object.__setattr__(table, name, np.ascontiguousarray(getattr(table, name), float))


@dataclass(frozen=True)
class Target:
    """An entity's closed-form point distance, as tables (pose-free).

    ``frame`` is the entity frame in its solid's (rotation ``[:, :3]``,
    origin ``[:, 3]``); ``fp`` the kind's numbers (sphere ``R``; torus ``R,
    r``; cylinder ``r, v0, v1``). A plane: its boundary pieces ``seg (k, 4)``
    and ``arc (m, 9)`` (ends, centre, radius, the chord's normal to the arc's
    side), its regions ``reg (R, 16)`` (the entity's, then its holes': closed
    boundary, ranges, loops' box, row spans of ``ch`` and ``ra``) and their
    crossing rows. A revolution: its profile chords with their deviations
    ``rev (k, 5)``.
    """

    kind: int
    frame: np.ndarray
    fp: np.ndarray
    seg: np.ndarray
    arc: np.ndarray
    reg: np.ndarray
    ch: np.ndarray
    ra: np.ndarray
    rev: np.ndarray

    def __post_init__(self):
        _contiguous(self, ("frame", "fp", "seg", "arc", "reg", "ch", "ra", "rev"))


@dataclass(frozen=True)
class Source:
    """How an entity is covered by cells (pose-free, in its solid frame).

    ``rows (k, 13)``: per piece ``type`` (0 a segment ``point + f vector``,
    1 an arc ``centre + cos(a0 + f sweep) U + sin(...) V``, 2 a plane's rect
    ``origin + u U + v V``), a point, two vectors, ``a0, sweep`` and the
    piece's length; ``lo, hi (n, dim)`` the first cells (piece ``floor(s)``
    at fraction ``s - floor(s)``, or ``(u, v)``); ``rho`` how far the entity
    lies from the covered set; ``own`` the plane's own material (a cell
    holding none drops out), or None.
    """

    rows: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    rho: float
    own: Target | None

    def __post_init__(self):
        _contiguous(self, ("rows", "lo", "hi"))


def _empty(width: int) -> np.ndarray:
    return np.zeros((0, width))


def _frame(e) -> np.ndarray:
    return np.column_stack([e.frame.matrix3, e.frame.translation])


def _profile_chords(e) -> np.ndarray:
    """A revolution entity's profile ``(f(v), g(v))`` over its v-range as
    chords ``(k, 5)``: ends ``a, b`` and a bound on how far the curve strays
    from each, ``h² / 8`` times the largest ``|(f'', g'')|`` over the
    chord's interval (linear inside a cubic piece: the larger of its two
    ends), the linear interpolation remainder."""
    _, _, v0, v1 = (float(c) for c in e.rect)
    knots = np.asarray(e.surface.profile_params, float)
    cuts = np.unique(np.concatenate([[v0, v1], knots[(knots > v0) & (knots < v1)]]))
    t = np.linspace(0.0, 1.0, CHORDS + 1)
    v = cuts[:-1, None] + t[None] * np.diff(cuts)[:, None]                # (pieces, n + 1)
    ev = e.surface.evaluate(np.zeros(v.size), v.ravel(), 2)
    fg = ev.p[:, [0, 2]].reshape(*v.shape, 2)
    bend = np.linalg.norm(ev.dvv[:, [0, 2]], axis=1).reshape(v.shape)
    h = np.diff(v, axis=1)
    dev = (h * h / 8.0 * np.maximum(bend[:, :-1], bend[:, 1:])).ravel()
    return np.column_stack([fg[:, :-1].reshape(-1, 2), fg[:, 1:].reshape(-1, 2), dev])


def _plane_target(pe: PosedEntity) -> Target | None:
    P = plane_pieces(pe)
    if not len(P.sa) + len(P.ca):
        return None
    regs, chs, ras = [], [], []
    nc = na = 0
    for ent in (pe.entity, *pe.holes):
        if any(p is not None for p in ent.surface.periods):
            return None
        reg = ent.effective_region
        (bu0, bu1, bv0, bv1), ch, ra = reg.crossing_rows if reg.has_loops else \
            ((np.inf, -np.inf, np.inf, -np.inf), _empty(10), _empty(15))
        u, v = reg.u_range, reg.v_range
        regs.append([float(not ent.is_negative), u is not None, *(u or (0.0, 0.0)),
                     v is not None, *(v or (0.0, 0.0)), reg.has_loops, bu0, bu1, bv0, bv1,
                     nc, nc + len(ch), na, na + len(ra)])
        chs.append(ch)
        ras.append(ra)
        nc, na = nc + len(ch), na + len(ra)
    return Target(PLANE, _frame(pe.entity), np.zeros(0), np.column_stack([P.sa, P.sb]),
                  np.column_stack([P.ca, P.cb, P.cc, P.cr, P.cn]).reshape(-1, 9),
                  np.array(regs, float), np.concatenate(chs), np.concatenate(ras), _empty(5))


#: Per entity and holes (:func:`per_entity`): its Target, its Sources.
_TARGETS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SOURCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_BOUNDARY_SOURCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def target_of(pe: PosedEntity) -> Target | None:
    """The entity's closed-form point distance (built once per entity and
    holes), or None when it has none (NURBS, cones, trimmed spheres ...)."""
    return per_entity(_TARGETS, pe, _target)


def _target(pe: PosedEntity) -> Target | None:
    e = pe.entity
    kind = e.surface.kind
    out = None
    base = dict(frame=_frame(e), seg=_empty(4), arc=_empty(9), reg=_empty(16), ch=_empty(10),
                ra=_empty(15), rev=_empty(5))
    u0, u1, v0, v1 = (float(c) for c in e.rect)
    if kind == "revolution":
        if untrimmed(pe) and u1 - u0 >= 2 * np.pi - 1e-12:
            out = Target(REVOLUTION, fp=np.zeros(0), **{**base, "rev": _profile_chords(e)})
    elif kind == "plane":
        out = _plane_target(pe) if plane_ok(pe) else None
    elif kind == "sphere" and full_sphere(pe):
        out = Target(SPHERE, fp=np.array([float(e.surface.radius)]), **base)
    elif kind == "torus" and untrimmed(pe) and e.effective_region.u_range is None \
            and e.effective_region.v_range is None:
        out = Target(TORUS, fp=np.array([float(e.surface.major_radius),
                                         float(e.surface.minor_radius)]), **base)
    elif kind == "cylinder" and ranged_cylinder(pe):
        out = Target(CYLINDER, fp=np.array([float(e.surface.radius), v0, v1]), **base)
    return out


def _piece_rows(pe: PosedEntity) -> tuple[np.ndarray, int] | None:
    """A plane's boundary pieces (:func:`plane_pieces`: its loops', holes'
    and range sides', a superset of its material's boundary) as rows."""
    P = plane_pieces(pe)
    F = pe.entity.frame
    M, o = F.matrix3, F.translation
    ns, na = len(P.sa), len(P.ca)
    if not ns + na:
        return None
    rows = np.zeros((ns + na, 13))
    rows[:ns, 1:4] = o + P.sa @ M[:, :2].T
    rows[:ns, 4:7] = (P.sb - P.sa) @ M[:, :2].T
    rows[:ns, 12] = np.linalg.norm(P.sb - P.sa, axis=1)
    rows[ns:, 0] = 1.0
    rows[ns:, 1:4] = o + P.cc @ M[:, :2].T
    rows[ns:, 4:7] = P.cr[:, None] * M[:, 0]
    rows[ns:, 7:10] = P.cr[:, None] * M[:, 1]
    rows[ns:, 10] = np.arctan2(P.ca[:, 1] - P.cc[:, 1], P.ca[:, 0] - P.cc[:, 0])
    rows[ns:, 11] = P.ct
    rows[ns:, 12] = np.abs(P.ct) * P.cr
    return rows, ns + na


def source_of(pe: PosedEntity, boundary: bool = False) -> Source | None:
    """How the entity is covered by cells (built once per entity and
    holes): a sphere by its centre (any sphere: its points lie ``R`` from
    it), a torus by its core circle (any torus: ``r``), a v-ranged cylinder
    by its axis segment (``r``), a plane by its finite rect (its own
    material dropping the cells without any) — or, with ``boundary``, a
    plane by its boundary pieces, 4 cells each. None for other entities."""
    if boundary:
        return per_entity(_BOUNDARY_SOURCES, pe, _boundary_source)
    return per_entity(_SOURCES, pe, _source)


def _boundary_source(pe: PosedEntity) -> Source | None:
    got = _piece_rows(pe) if pe.entity.surface.kind == "plane" else None
    if got is None:
        return None
    rows, k = got
    t = np.arange(k)[:, None] + np.linspace(0.0, 1.0, 5)[None]
    return Source(rows, t[:, :-1].reshape(-1, 1), t[:, 1:].reshape(-1, 1), 0.0, None)


def _source(pe: PosedEntity) -> Source | None:
    e = pe.entity
    kind = e.surface.kind
    F = e.frame
    u0, u1, v0, v1 = (float(x) for x in e.rect)
    out = None
    if kind == "sphere":
        rows = np.zeros((1, 13))
        rows[0, 1:4] = F.translation
        out = Source(rows, np.zeros((1, 1)), np.zeros((1, 1)), float(e.surface.radius), None)
    elif kind == "torus":
        rows = np.zeros((1, 13))
        R = float(e.surface.major_radius)
        rows[0, 0] = 1.0
        rows[0, 1:4] = F.translation
        rows[0, 4:7] = R * F.matrix3[:, 0]
        rows[0, 7:10] = R * F.matrix3[:, 1]
        rows[0, 11] = 2.0 * np.pi
        rows[0, 12] = 2.0 * np.pi * R
        t = np.linspace(0.0, 1.0, 9)
        out = Source(rows, t[:-1, None], t[1:, None], float(e.surface.minor_radius), None)
    elif kind == "cylinder" and np.isfinite(v0) and np.isfinite(v1):
        rows = np.zeros((1, 13))
        z = F.matrix3[:, 2]
        rows[0, 1:4] = F.translation + v0 * z
        rows[0, 4:7] = (v1 - v0) * z
        rows[0, 12] = v1 - v0
        t = np.linspace(0.0, 1.0, 9)
        out = Source(rows, t[:-1, None], t[1:, None], float(e.surface.radius), None)
    elif kind == "plane" and np.all(np.isfinite(e.rect)):
        rows = np.zeros((1, 13))
        rows[0, 0] = 2.0
        rows[0, 1:4] = F.translation
        rows[0, 4:7] = F.matrix3[:, 0]
        rows[0, 7:10] = F.matrix3[:, 1]
        gu, gv = np.meshgrid(np.linspace(u0, u1, 9), np.linspace(v0, v1, 9), indexing="ij")
        lo = np.column_stack([gu[:-1, :-1].ravel(), gv[:-1, :-1].ravel()])
        hi = np.column_stack([gu[1:, 1:].ravel(), gv[1:, 1:].ravel()])
        here = PosedEntity(e, type(pe.pose)(), pe.holes)
        out = Source(rows, lo, hi, 0.0, target_of(here) if plane_ok(here) else None)
    return out


# ---------------------------------------------------------------------------
# kernels (scalar arithmetic; numba-compiled below)
# ---------------------------------------------------------------------------
def _in_region(u, v, reg, r, ch, ra, tol):
    """:meth:`entities.Region.contains` of one point for region row ``r``
    (closed or open boundary as the row says), the same arithmetic."""
    closed = reg[r, 0] > 0.0
    has_u, has_v = reg[r, 1] > 0.0, reg[r, 4] > 0.0
    sd = -math.inf
    if has_u or has_v:
        out_sq, inner = 0.0, math.inf
        if has_u:
            below, above = reg[r, 2] - u, u - reg[r, 3]
            gap = max(max(below, above), 0.0)
            out_sq += gap * gap
            inner = min(inner, min(-below, -above))
        if has_v:
            below, above = reg[r, 5] - v, v - reg[r, 6]
            gap = max(max(below, above), 0.0)
            out_sq += gap * gap
            inner = min(inner, min(-below, -above))
        sd = math.sqrt(out_sq) if out_sq > 0.0 else -max(inner, 0.0)
    if not (sd <= tol if closed else sd < -tol):
        return False
    if reg[r, 7] <= 0.0:
        return True                                    # ranges only
    if u < reg[r, 8] - tol or u > reg[r, 9] + tol or v < reg[r, 10] - tol \
            or v > reg[r, 11] + tol:
        return False
    c0, c1, a0, a1 = int(reg[r, 12]), int(reg[r, 13]), int(reg[r, 14]), int(reg[r, 15])
    d = math.inf
    for i in range(c0, c1):
        if ch[i, 9] > 0.0:
            dx, dy = ch[i, 6], ch[i, 7]
            rx, ry = u - ch[i, 0], v - ch[i, 1]
            t = min(max((rx * dx + ry * dy) * ch[i, 8], 0.0), 1.0)
            ex, ey = rx - t * dx, ry - t * dy
            d = min(d, math.sqrt(ex * ex + ey * ey))
    for j in range(a0, a1):
        rx, ry = u - ra[j, 0], v - ra[j, 1]
        sx, sy = u - ra[j, 2], v - ra[j, 3]
        k = ra[j, 4] * ry - ra[j, 5] * rx
        power = (rx * sx + ry * sy + k * ra[j, 9]) / (math.hypot(u - ra[j, 10], v - ra[j, 11])
                                                       + ra[j, 12])
        if ra[j, 13] * k - ra[j, 14] * power < 0.0:
            d = min(d, abs(power))
        else:
            d = min(d, math.sqrt(min(rx * rx + ry * ry, sx * sx + sy * sy)))
    if d <= tol:
        return closed
    w = 0
    for i in range(c0, c1):
        ay = ch[i, 1]
        k = ch[i, 4] * (v - ay) - ch[i, 5] * (u - ch[i, 0])
        if k > 0.0:
            w += (1 if ay <= v else 0) - (1 if ch[i, 3] <= v else 0)
    for j in range(a0, a1):
        rx, ry = u - ra[j, 0], v - ra[j, 1]
        k = ra[j, 4] * ry - ra[j, 5] * rx
        side = ra[j, 7] > 0.0 if k == 0.0 else (k < 0.0) == (ra[j, 6] > 0.0)
        power = rx * (u - ra[j, 2]) + ry * (v - ra[j, 3]) + k * ra[j, 9]
        if side and power < 0.0:
            w += int(ra[j, 8])
    return (w & 1) == 1


def _segment(u, v, rows, i):
    """The distance of ``(u, v)`` to the segment of row ``i`` (its first
    four columns: the ends)."""
    dx, dy = rows[i, 2] - rows[i, 0], rows[i, 3] - rows[i, 1]
    dd = dx * dx + dy * dy
    t = ((u - rows[i, 0]) * dx + (v - rows[i, 1]) * dy) / (dd if dd > 0.0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(u - rows[i, 0] - t * dx, v - rows[i, 1] - t * dy)


def _plane_lower(u, v, h, seg, arc, reg, ch, ra, tol):
    """A plane entity's distance from the point ``(u, v, h)`` of its frame:
    ``|h|`` over its material (closed, with the holes' bands), else the
    height with the in-plane distance to the nearest boundary piece."""
    inside = _in_region(u, v, reg, 0, ch, ra, tol)
    if inside:
        for r in range(1, reg.shape[0]):
            if _in_region(u, v, reg, r, ch, ra, tol):
                inside = False
                break
    if inside:
        return abs(h)
    best = math.inf
    for i in range(seg.shape[0]):
        best = min(best, _segment(u, v, seg, i))
    for j in range(arc.shape[0]):
        gx, gy = u - arc[j, 4], v - arc[j, 5]
        n = math.hypot(gx, gy)
        if n > 0.0:
            ox, oy = arc[j, 4] + arc[j, 6] * gx / n, arc[j, 5] + arc[j, 6] * gy / n
        else:
            ox, oy = arc[j, 0], arc[j, 1]
        if (ox - arc[j, 0]) * arc[j, 7] + (oy - arc[j, 1]) * arc[j, 8] < 0.0:
            da = math.hypot(u - arc[j, 0], v - arc[j, 1])
            db = math.hypot(u - arc[j, 2], v - arc[j, 3])
            ox, oy = (arc[j, 0], arc[j, 1]) if da <= db else (arc[j, 2], arc[j, 3])
        best = min(best, math.hypot(u - ox, v - oy))
    return math.hypot(h, best)


def _distance(kind, x, y, z, fp, seg, arc, reg, ch, ra, rev, tol):
    """The target's point distance (a lower bound for a revolution) of a
    point of its entity frame."""
    if kind == PLANE:
        return _plane_lower(x, y, z, seg, arc, reg, ch, ra, tol)
    if kind == REVOLUTION:
        q0, q1 = math.hypot(x, y), z
        best = math.inf
        for i in range(rev.shape[0]):
            best = min(best, _segment(q0, q1, rev, i) - rev[i, 4])
        return max(best, 0.0)
    if kind == SPHERE:
        n = math.sqrt(x * x + y * y + z * z)
        if n > 0.0:
            fx, fy, fz = fp[0] * x / n, fp[0] * y / n, fp[0] * z / n
        else:
            fx, fy, fz = fp[0], 0.0, 0.0
        return math.sqrt((x - fx) ** 2 + (y - fy) ** 2 + (z - fz) ** 2)
    n = math.hypot(x, y)
    if n > 0.0:
        cx, cy = x / n, y / n
    else:
        cx, cy = 1.0, 0.0
    if kind == TORUS:
        qx, qy = fp[0] * cx, fp[0] * cy
        gx, gy, gz = x - qx, y - qy, z
        m = math.sqrt(gx * gx + gy * gy + gz * gz)
        if m > 0.0:
            fx, fy, fz = qx + fp[1] * gx / m, qy + fp[1] * gy / m, fp[1] * gz / m
        else:
            fx, fy, fz = qx + fp[1], qy, 0.0
        return math.sqrt((x - fx) ** 2 + (y - fy) ** 2 + (z - fz) ** 2)
    fz = min(max(z, fp[1]), fp[2])                        # a cylinder
    return math.sqrt((x - fp[0] * cx) ** 2 + (y - fp[0] * cy) ** 2 + (z - fz) ** 2)


def _distances_kernel(p, kind, fp, seg, arc, reg, ch, ra, rev, tol, out):
    for i in range(p.shape[0]):
        out[i] = _distance(kind, p[i, 0], p[i, 1], p[i, 2], fp, seg, arc, reg, ch, ra, rev, tol)


def _cell(rows, lo, hi, i, dim):
    """The centre ``(x, y, z)`` of cell ``i`` and the cell's radius."""
    if dim == 2:
        u, v = 0.5 * (lo[i, 0] + hi[i, 0]), 0.5 * (lo[i, 1] + hi[i, 1])
        du, dv = hi[i, 0] - lo[i, 0], hi[i, 1] - lo[i, 1]
        ex = du * rows[0, 4] + dv * rows[0, 7]
        ey = du * rows[0, 5] + dv * rows[0, 8]
        ez = du * rows[0, 6] + dv * rows[0, 9]
        return (rows[0, 1] + u * rows[0, 4] + v * rows[0, 7],
                rows[0, 2] + u * rows[0, 5] + v * rows[0, 8],
                rows[0, 3] + u * rows[0, 6] + v * rows[0, 9],
                0.5 * math.sqrt(ex * ex + ey * ey + ez * ez))
    s = 0.5 * (lo[i, 0] + hi[i, 0])
    k = min(int(s), rows.shape[0] - 1)          # s >= 0: int() floors
    f = s - k
    half = 0.5 * (hi[i, 0] - lo[i, 0]) * rows[k, 12]
    if rows[k, 0] == 0.0:
        return (rows[k, 1] + f * rows[k, 4], rows[k, 2] + f * rows[k, 5],
                rows[k, 3] + f * rows[k, 6], half)
    a = rows[k, 10] + f * rows[k, 11]
    ca, sa = math.cos(a), math.sin(a)
    return (rows[k, 1] + ca * rows[k, 4] + sa * rows[k, 7],
            rows[k, 2] + ca * rows[k, 5] + sa * rows[k, 8],
            rows[k, 3] + ca * rows[k, 6] + sa * rows[k, 9], half)


def _bound_kernel(rows, lo, hi, own, oseg, oarc, oreg, och, ora,
                  kind, fp, seg, arc, reg, ch, ra, rev, tol,
                  rho, target, best, short, levels, max_cells, aim):
    """:func:`order_bound` on tables (``rows`` already in the target's
    entity frame): ``(bound, settled, levels run)``."""
    dim = lo.shape[1]
    dropped, ceiling, left_min = math.inf, math.inf, math.inf
    for level in range(levels):
        n = lo.shape[0]
        val = np.empty(n)
        rad = np.empty(n)
        keep = np.zeros(n, dtype=np.bool_)
        for i in range(n):
            x, y, z, h = _cell(rows, lo, hi, i, dim)
            covered = True
            if own:
                u, v = 0.5 * (lo[i, 0] + hi[i, 0]), 0.5 * (lo[i, 1] + hi[i, 1])
                off = _plane_lower(u, v, 0.0, oseg, oarc, oreg, och, ora, tol)
                if not off <= h * (1.0 + 1e-9):
                    continue
                covered = off <= 0.0
            keep[i] = True
            val[i] = _distance(kind, x, y, z, fp, seg, arc, reg, ch, ra, rev, tol) - rho
            rad[i] = h
            if covered:
                ceiling = min(ceiling, val[i])
        if not keep.any():
            return dropped, False, level + 1             # no cell holds material
        if ceiling <= best or (not short and ceiling < target):
            return -math.inf, False, level + 1        # this order cannot help
        goal = min(target, aim * ceiling)
        left_min = math.inf
        nleft = 0
        spread = False
        for i in range(n):
            if keep[i]:
                lower = val[i] - rad[i]
                if lower < goal:
                    left_min = min(left_min, lower)
                    nleft += 1
                    spread = spread or rad[i] > 0.0
                else:
                    dropped = min(dropped, lower)
                    keep[i] = False
        if nleft == 0:
            return min(dropped, left_min), goal < target, level + 1
        if level == levels - 1 or (1 << dim) * nleft > max_cells or not spread:
            return min(dropped, left_min), False, level + 1
        nlo = np.empty(((1 << dim) * nleft, dim))
        nhi = np.empty(((1 << dim) * nleft, dim))
        m = 0
        for i in range(n):
            if not keep[i]:
                continue
            if dim == 1:
                mid = 0.5 * (lo[i, 0] + hi[i, 0])
                nlo[m, 0], nhi[m, 0] = lo[i, 0], mid
                nlo[m + 1, 0], nhi[m + 1, 0] = mid, hi[i, 0]
                m += 2
            else:
                mu, mv = 0.5 * (lo[i, 0] + hi[i, 0]), 0.5 * (lo[i, 1] + hi[i, 1])
                for a in range(2):
                    for b in range(2):
                        nlo[m, 0] = lo[i, 0] if a == 0 else mu
                        nhi[m, 0] = mu if a == 0 else hi[i, 0]
                        nlo[m, 1] = lo[i, 1] if b == 0 else mv
                        nhi[m, 1] = mv if b == 0 else hi[i, 1]
                        m += 1
        lo, hi = nlo, nhi
    return min(dropped, left_min), False, levels


if numba is not None:
    _jit = numba.njit(cache=True, nogil=True)
    _in_region = _jit(_in_region)
    _segment = _jit(_segment)
    _plane_lower = _jit(_plane_lower)
    _distance = _jit(_distance)
    _distances_kernel = _jit(_distances_kernel)
    _cell = _jit(_cell)
    _bound_kernel = _jit(_bound_kernel)


def _tables(t: Target) -> tuple:
    return (t.kind, t.fp, t.seg, t.arc, t.reg, t.ch, t.ra, t.rev, float(TOL.param))


def lower_distances(pe: PosedEntity, p: np.ndarray) -> np.ndarray | None:
    """Certified lower bounds ``(m,)`` on the distances of points ``p (m,
    3)`` of the entity's solid frame to its material (the distances
    themselves but for a revolution's, :class:`Target`), or None when the
    entity has no closed form."""
    t = target_of(pe)
    if t is None:
        return None
    p = np.asarray(p, float).reshape(-1, 3)
    x = np.ascontiguousarray((p - t.frame[:, 3]) @ t.frame[:, :3])
    out = np.empty(len(x))
    _distances_kernel(x, *_tables(t), out)
    return out


_NO_OWN = (_empty(4), _empty(9), _empty(16), _empty(10), _empty(15))


def order_bound(s: PosedEntity, o: PosedEntity, target: float, best: float, short: bool,
                boundary: bool = False, aim: float = 0.98) -> tuple[float, bool, int]:
    """One order of a sampled bound: the cells of ``s`` (:func:`source_of`,
    its boundary pieces with ``boundary``) against ``o``'s point distance
    (:func:`target_of`; both must exist), in the world at their poses.
    Cells proven ``target`` away (or holding no material) drop out, the
    rest are halved; once the order's ceiling (its least value at a covered
    centre) falls below ``target`` it aims at ``aim`` of it. Returns the
    least bound of the cells (-inf where the ceiling cannot beat ``best``,
    or without ``short`` falls below ``target``), whether it settled at its
    ceiling's aim, and the levels it ran."""
    src, tgt = source_of(s, boundary), target_of(o)
    Ms, Mo, F = s.pose.matrix3, o.pose.matrix3, tgt.frame[:, :3]
    # the source's solid frame -> the target's entity frame
    Gm = F.T @ Mo.T @ Ms
    Gt = F.T @ (Mo.T @ (s.pose.translation - o.pose.translation) - tgt.frame[:, 3])
    rows = src.rows.copy()
    rows[:, 1:4] = rows[:, 1:4] @ Gm.T + Gt
    rows[:, 4:7] = rows[:, 4:7] @ Gm.T
    rows[:, 7:10] = rows[:, 7:10] @ Gm.T
    own = src.own
    otab = _NO_OWN if own is None else (own.seg, own.arc, own.reg, own.ch, own.ra)
    bound, settled, levels = _bound_kernel(
        rows, src.lo, src.hi, own is not None, *otab, *_tables(tgt), float(src.rho),
        float(target), float(best), bool(short), LEVELS, MAX_CELLS, float(aim))
    return float(bound), bool(settled), int(levels)
