"""GJK on the exact support mappings of convex solids.

For two convex solids (``Solid.convex``) the Gilbert–Johnson–Keerthi
iteration on their Minkowski difference gives certified bounds on their
distance: the current simplex's closest point ``v`` gives the upper bound
``|v|``, and the support point ``w`` in direction ``-v`` the lower bound
``v . w / |v|`` (every point of A - B lies beyond that plane). The detector
uses it as a solid-level closed form: a lower bound above the tolerance
proves the pair free, an upper bound within it proves contact — with no
entity-level work. Near the tolerance it defers to the exact algorithms.
:func:`clearance` narrows the bounds to a relative accuracy (distances of
convex pairs, closest calls).
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np

from cadlink.entities import Solid, Transform

__all__ = ["BOX", "CONE", "CYLINDER", "POINT", "SEGMENT", "clearance", "gjk_batch", "gjk_bounds",
           "gjk_verdict"]


def _subset_tables(k: int):
    """Every non-empty subset of k simplex vertices as padded index rows, masks
    and the constant parts of their KKT systems."""
    subsets = [c for m in range(1, k + 1) for c in combinations(range(k), m)]
    sel = np.zeros((len(subsets), 4), dtype=int)
    mask = np.zeros((len(subsets), 4), dtype=bool)
    for i, c in enumerate(subsets):
        sel[i, :len(c)] = c
        mask[i, :len(c)] = True
    both = mask[:, :, None] & mask[:, None, :]
    base = np.zeros((len(subsets), 5, 5))
    base[:, :4, :4] = np.eye(4) * ~mask[:, :, None]      # unused slots: identity
    base[:, :4, 4] = mask
    base[:, 4, :4] = mask
    return sel, mask, both, base, mask.sum(1) == 1


_TABLES = {k: _subset_tables(k) for k in range(1, 5)}
_RHS = np.zeros((1, 5, 1))
_RHS[0, 4, 0] = 1.0


def _closest_triangle(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of triangle ``W (3, 3)`` to the origin, by Voronoi regions
    (Ericson, Real-Time Collision Detection, 5.1.5), with its weights."""
    a, b, c = W
    ab, ac = b - a, c - a
    d1, d2 = -(ab @ a), -(ac @ a)
    if d1 <= 0 and d2 <= 0:
        return np.array([1.0, 0.0, 0.0]), a
    d3, d4 = -(ab @ b), -(ac @ b)
    if d3 >= 0 and d4 <= d3:
        return np.array([0.0, 1.0, 0.0]), b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        t = d1 / (d1 - d3)
        return np.array([1.0 - t, t, 0.0]), a + t * ab
    d5, d6 = -(ab @ c), -(ac @ c)
    if d6 >= 0 and d5 <= d6:
        return np.array([0.0, 0.0, 1.0]), c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        t = d2 / (d2 - d6)
        return np.array([1.0 - t, 0.0, t]), a + t * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return np.array([0.0, 1.0 - t, t]), b + t * (c - b)
    den = va + vb + vc
    if den == 0:                                   # degenerate triangle
        return np.array([1.0, 0.0, 0.0]), a
    v, w = vb / den, vc / den
    return np.array([1.0 - v - w, v, w]), a + v * ab + w * ac


def _closest(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point to the origin of the simplex ``W (k, 3)``: the barycentric
    weights (zero outside the supporting face) and the point.

    Every sub-simplex's affine closest point is solved at once (a batch of
    padded KKT systems ``[G 1; 1 0] [λ; μ] = [0; 1]``); the nearest one with
    positive weights is the answer.
    """
    if len(W) == 1:
        return np.ones(1), W[0]
    if len(W) == 2:                                    # segment: direct formula
        e = W[1] - W[0]
        t = min(max(-(W[0] @ e) / max(e @ e, 1e-300), 0.0), 1.0)
        if t <= 0.0:
            return np.array([1.0, 0.0]), W[0]
        if t >= 1.0:
            return np.array([0.0, 1.0]), W[1]
        return np.array([1.0 - t, t]), W[0] + t * e
    if len(W) == 3:
        return _closest_triangle(W)
    sel, mask, both, base, single = _TABLES[len(W)]
    G = W @ W.T
    A = base.copy()
    A[:, :4, :4] += G[sel[:, :, None], sel[:, None, :]] * both
    ok = np.ones(len(A), dtype=bool)
    try:
        lam = np.linalg.solve(A, np.broadcast_to(_RHS, (len(A), 5, 1)))[:, :4, 0] * mask
    except np.linalg.LinAlgError:
        # a degenerate sub-simplex (repeated or collinear support points):
        # its affine hull has no unique closest point, so it is no candidate
        lam = np.zeros((len(A), 4))
        for n, An in enumerate(A):
            x, _, rank, _ = np.linalg.lstsq(An, _RHS[0], rcond=None)
            ok[n] = rank == 5
            lam[n] = x[:4, 0] * mask[n]
    valid = single | (ok & np.all((lam > 0) | ~mask, axis=1))
    pts = np.einsum("nk,nkd->nd", lam, W[sel])
    d = np.where(valid, np.einsum("nd,nd->n", pts, pts), np.inf)
    i = int(np.argmin(d))
    weights = np.zeros(len(W))
    np.add.at(weights, sel[i][mask[i]], lam[i][mask[i]])
    return weights, pts[i]


def _world_support(solid: Solid, pose: Transform, shrink: float = 0.0):
    R, t = pose.matrix3, pose.translation
    cvx = solid.convex
    c = cvx.centre

    def support(d: np.ndarray) -> np.ndarray:
        x = cvx.support(R.T @ d)
        if shrink:
            x = c + (1.0 - shrink) * (x - c)
        return R @ x + t

    return support


def gjk_bounds(a: Solid, pose_a: Transform, b: Solid, pose_b: Transform, tol: float,
               shrink: float = 0.0, iterations: int = 64):
    """Certified bounds ``(lower, upper)`` on the distance of two convex solids,
    a witness point (closest point on a, or a common point when they meet)
    and the final simplex of the Minkowski difference.

    The iteration stops as soon as the bounds decide the verdict at ``tol``
    (``lower > tol`` or ``upper <= tol``) or meet.
    """
    sa, sb = _world_support(a, pose_a, shrink), _world_support(b, pose_b, shrink)
    d = pose_a.apply(a.convex.centre) - pose_b.apply(b.convex.centre)
    if not np.any(d):
        d = np.array([1.0, 0.0, 0.0])
    pa, pb = sa(-d), sb(d)
    W, PA = [pa - pb], [pa]
    lower, upper = 0.0, np.inf
    for _ in range(iterations):
        lam, v = _closest(np.array(W))
        keep = lam > 0
        W = [w for w, k in zip(W, keep, strict=True) if k]
        PA = [p for p, k in zip(PA, keep, strict=True) if k]
        lam = lam[keep]
        upper = math.sqrt(float(v @ v))
        witness = lam @ np.array(PA)
        if upper <= tol or len(W) == 4:
            return lower, upper, witness, np.array(W)
        pa, pb = sa(-v), sb(v)
        w = pa - pb
        lower = max(lower, float(v @ w) / upper)
        if lower > tol or upper - lower <= 1e-12 * max(upper, 1.0):
            return lower, upper, witness, np.array(W)
        atol = 1e-15 * max(upper, 1.0)
        if any(abs(w[0] - x[0]) <= atol and abs(w[1] - x[1]) <= atol
               and abs(w[2] - x[2]) <= atol for x in W):
            return lower, upper, witness, np.array(W)   # no progress: converged
        W.append(w)
        PA.append(pa)
    return lower, upper, witness, np.array(W)


def gjk_verdict(a: Solid, pose_a: Transform, b: Solid, pose_b: Transform, tol: float,
                size: float):
    """``(colliding, touching, witness)`` for two convex solids, or None when
    the distance is too close to the tolerance for GJK to decide.

    The solids are first shrunk about their centres by ``4 tol / size``
    (``size``: the larger box edge of the pair), which moves each boundary
    inwards by at most 4 tol: if the shrunk solids still meet, the originals
    penetrate; if they are more than 9 tol apart, the originals are free.
    Only in between is the unshrunk pair run, and a contact found there is a
    touch (within the tolerance, no penetration).
    """
    shrink = 4.0 * tol / max(size, 1e-300)
    lo_s, up_s, wit_s, _ = gjk_bounds(a, pose_a, b, pose_b, tol, shrink=shrink)
    if up_s <= tol:
        return True, False, wit_s
    if lo_s > 9.0 * tol:
        return False, False, wit_s
    lower, upper, witness, _ = gjk_bounds(a, pose_a, b, pose_b, tol)
    if lower > tol:
        return False, False, witness
    if upper > tol:
        return None
    return True, True, witness


def clearance(a: Solid, b: Solid, pose_a: Transform | None = None,
              pose_b: Transform | None = None, rel: float = 1e-6,
              rounds: int = 40) -> tuple[float, float] | None:
    """Certified bounds ``(lower, upper)`` on the distance between two convex
    solids (their exact support mappings), or None when either is not
    convex. The bounds are narrowed by bisecting GJK's stopping tolerance
    until ``upper - lower <= rel * max(upper, size)``; ``lower = 0`` when the
    solids meet.
    """
    if a.convex is None or b.convex is None:
        return None
    pose_a = a.pose if pose_a is None else pose_a
    pose_b = b.pose if pose_b is None else pose_b
    la, ha = a.bounds(pose_a)
    lb, hb = b.bounds(pose_b)
    size = float(max(np.max(ha - la), np.max(hb - lb), 1e-300))
    lower, upper, _, _ = gjk_bounds(a, pose_a, b, pose_b, 0.0)
    for _ in range(rounds):
        if upper - lower <= rel * max(upper, size):
            break
        mid = 0.5 * (lower + upper)
        lo, up, _, _ = gjk_bounds(a, pose_a, b, pose_b, mid)
        nl, nu = max(lower, lo), min(upper, up)
        if nl <= lower and nu >= upper:
            break                        # no progress
        lower, upper = nl, nu
    return float(lower), float(upper)


# ---------------------------------------------------------------------------
# batched GJK over poses (a compiled kernel; one pose pair per loop turn)
# ---------------------------------------------------------------------------
#: Core kinds of :func:`gjk_batch`; every shape is its core swept by a ball
#: of radius ``rho`` (0 for boxes, cylinders and cones).
POINT, SEGMENT, BOX, CYLINDER, CONE = 0, 1, 2, 3, 4


def _support_local(kind, p, d0, d1, d2):
    """Support point ``(x, y, z)`` of a core in its own frame along ``d``;
    ``p = [hx, hy, hz, r, h, ax, ay, az]`` (box half-extents; radius,
    half-height and unit axis)."""
    if kind == POINT:
        return 0.0, 0.0, 0.0
    if kind == BOX:
        return (p[0] if d0 >= 0.0 else -p[0], p[1] if d1 >= 0.0 else -p[1],
                p[2] if d2 >= 0.0 else -p[2])
    ax0, ax1, ax2 = p[5], p[6], p[7]
    along = d0 * ax0 + d1 * ax1 + d2 * ax2
    h = p[4]
    if kind == SEGMENT:
        s = h if along >= 0.0 else -h
        return s * ax0, s * ax1, s * ax2
    r = p[3]
    q0, q1, q2 = d0 - along * ax0, d1 - along * ax1, d2 - along * ax2
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    if n > 1e-300:
        q0, q1, q2 = q0 * (r / n), q1 * (r / n), q2 * (r / n)
    else:
        q0, q1, q2 = 0.0, 0.0, 0.0
    if kind == CYLINDER:
        s = h if along >= 0.0 else -h
        return q0 + s * ax0, q1 + s * ax1, q2 + s * ax2
    # cone: apex at +h axis, base rim at -h axis
    if h * along >= q0 * d0 + q1 * d1 + q2 * d2 - h * along:
        return h * ax0, h * ax1, h * ax2
    return q0 - h * ax0, q1 - h * ax1, q2 - h * ax2


def _support_world(kind, p, R, t, d0, d1, d2, out):
    """World support point of a core at ``(R, t)`` along ``d``, into ``out``."""
    x, y, z = _support_local(kind, p, R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2,
                             R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2,
                             R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2)
    for i in range(3):
        out[i] = R[i, 0] * x + R[i, 1] * y + R[i, 2] * z + t[i]


def _simplex_closest(W, m, lam, scratch):
    """Closest point to the origin of the simplex ``W[:m]``: writes its
    barycentric weights into ``lam`` (zero off the supporting face) and
    returns the squared distance; brute force over the sub-simplices (the
    nearest affine minimizer with positive weights; degenerate ones are
    skipped, single vertices always count). ``scratch``: (6, 4) work array."""
    best = np.inf
    blam = scratch[0]
    L = scratch[1]
    idx = scratch[2]
    e = scratch[3:6, :3]
    for i in range(4):
        blam[i] = 0.0
    for mask in range(1, 1 << m):
        k = 0
        for i in range(m):
            if mask & (1 << i):
                idx[k] = i
                k += 1
        for i in range(4):
            L[i] = 0.0
        if k == 1:
            L[0] = 1.0
        else:
            i0 = int(idx[0])
            n = k - 1
            # (E^T E) mu = -E^T w0 with E = [w_i - w0]
            g00 = g01 = g02 = g11 = g12 = g22 = 0.0
            r0 = r1 = r2 = 0.0
            for j in range(n):
                ij = int(idx[j + 1])
                for c in range(3):
                    e[j, c] = W[ij, c] - W[i0, c]
            for c in range(3):
                w0c = W[i0, c]
                g00 += e[0, c] * e[0, c]
                r0 -= e[0, c] * w0c
                if n > 1:
                    g01 += e[0, c] * e[1, c]
                    g11 += e[1, c] * e[1, c]
                    r1 -= e[1, c] * w0c
                if n > 2:
                    g02 += e[0, c] * e[2, c]
                    g12 += e[1, c] * e[2, c]
                    g22 += e[2, c] * e[2, c]
                    r2 -= e[2, c] * w0c
            sc = max(g00, g11, g22)
            if n == 1:
                if g00 <= 0.0:
                    continue
                L[1] = r0 / g00
            elif n == 2:
                det = g00 * g11 - g01 * g01
                if abs(det) <= 1e-24 * sc * sc:
                    continue
                L[1] = (r0 * g11 - g01 * r1) / det
                L[2] = (g00 * r1 - g01 * r0) / det
            else:
                det = (g00 * (g11 * g22 - g12 * g12) - g01 * (g01 * g22 - g12 * g02)
                       + g02 * (g01 * g12 - g11 * g02))
                if abs(det) <= 1e-36 * sc * sc * sc:
                    continue
                L[1] = (r0 * (g11 * g22 - g12 * g12) - g01 * (r1 * g22 - g12 * r2)
                        + g02 * (r1 * g12 - g11 * r2)) / det
                L[2] = (g00 * (r1 * g22 - g12 * r2) - r0 * (g01 * g22 - g12 * g02)
                        + g02 * (g01 * r2 - r1 * g02)) / det
                L[3] = (g00 * (g11 * r2 - r1 * g12) - g01 * (g01 * r2 - r1 * g02)
                        + r0 * (g01 * g12 - g11 * g02)) / det
            s = 0.0
            for j in range(1, k):
                s += L[j]
            L[0] = 1.0 - s
            ok = True
            for j in range(k):
                if L[j] <= 0.0:
                    ok = False
            if not ok:
                continue
        x0 = x1 = x2 = 0.0
        for j in range(k):
            ij = int(idx[j])
            x0 += L[j] * W[ij, 0]
            x1 += L[j] * W[ij, 1]
            x2 += L[j] * W[ij, 2]
        dd = x0 * x0 + x1 * x1 + x2 * x2
        if dd < best:
            best = dd
            for i in range(4):
                blam[i] = 0.0
            for j in range(k):
                blam[int(idx[j])] = L[j]
    for i in range(m):
        lam[i] = blam[i]
    return best


def _gjk_kernel(kind_a, pa, Ra, ta, kind_b, pb, Rb, tb, stop, rel, size, iterations,
                lower, upper, xa, xb):
    """GJK per pose pair ``k`` on two cores (see :func:`gjk_batch`)."""
    n = Ra.shape[0]
    W = np.zeros((4, 3))
    A = np.zeros((4, 3))
    B = np.zeros((4, 3))
    lam = np.zeros(4)
    scratch = np.zeros((6, 4))
    s1 = np.zeros(3)
    s2 = np.zeros(3)
    v = np.zeros(3)
    tiny = 1e-15 * size
    for k in range(n):
        R1, t1, R2, t2 = Ra[k], ta[k], Rb[k], tb[k]
        for c in range(3):
            v[c] = t1[c] - t2[c]
        if v[0] == 0.0 and v[1] == 0.0 and v[2] == 0.0:
            v[0] = 1.0
        _support_world(kind_a, pa, R1, t1, -v[0], -v[1], -v[2], s1)
        _support_world(kind_b, pb, R2, t2, v[0], v[1], v[2], s2)
        for c in range(3):
            A[0, c], B[0, c] = s1[c], s2[c]
            W[0, c] = s1[c] - s2[c]
            v[c] = W[0, c]
        m = 1
        lam[0] = 1.0
        lo = 0.0
        up = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        thr = stop[k]
        for _ in range(iterations):
            if up <= 1e-300:
                lo = 0.0
                break
            _support_world(kind_a, pa, R1, t1, -v[0], -v[1], -v[2], s1)
            _support_world(kind_b, pb, R2, t2, v[0], v[1], v[2], s2)
            w0, w1, w2 = s1[0] - s2[0], s1[1] - s2[1], s1[2] - s2[2]
            lo = max(lo, (v[0] * w0 + v[1] * w1 + v[2] * w2) / up)
            if up - lo <= rel * max(up, size) or lo > thr or up <= thr:
                break
            dup = False
            for i in range(m):
                if (abs(W[i, 0] - w0) <= tiny and abs(W[i, 1] - w1) <= tiny
                        and abs(W[i, 2] - w2) <= tiny):
                    dup = True
            if dup:
                break
            W[m, 0], W[m, 1], W[m, 2] = w0, w1, w2
            for c in range(3):
                A[m, c], B[m, c] = s1[c], s2[c]
            m += 1
            dd = _simplex_closest(W, m, lam, scratch)
            if not np.isfinite(dd):
                m -= 1
                break
            j = 0
            for i in range(m):
                if lam[i] > 0.0:
                    for c in range(3):
                        W[j, c], A[j, c], B[j, c] = W[i, c], A[i, c], B[i, c]
                    lam[j] = lam[i]
                    j += 1
            m = j
            n0 = n1 = n2 = 0.0
            for i in range(m):
                n0 += lam[i] * W[i, 0]
                n1 += lam[i] * W[i, 1]
                n2 += lam[i] * W[i, 2]
            nup = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            progress = nup < up
            v[0], v[1], v[2], up = n0, n1, n2, nup
            if not progress:            # no progress (rounding): converged
                break
            if m == 4:                  # the origin is inside the simplex
                lo, up = 0.0, 0.0
                break
        for c in range(3):
            xa[k, c] = 0.0
            xb[k, c] = 0.0
            for i in range(m):
                xa[k, c] += lam[i] * A[i, c]
                xb[k, c] += lam[i] * B[i, c]
        if up > 0.0:
            g0, g1, g2 = xa[k, 0] - xb[k, 0], xa[k, 1] - xb[k, 1], xa[k, 2] - xb[k, 2]
            up = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        lower[k], upper[k] = min(max(lo, 0.0), up), up


try:
    import numba
except ImportError:                          # pragma: no cover - plain Python kernels
    numba = None
if numba is not None:
    _support_local = numba.njit(cache=True, nogil=True)(_support_local)
    _support_world = numba.njit(cache=True, nogil=True)(_support_world)
    _simplex_closest = numba.njit(cache=True, nogil=True)(_simplex_closest)
    _gjk_kernel = numba.njit(cache=True, nogil=True)(_gjk_kernel)


def gjk_batch(kind_a: int, params_a: np.ndarray, Ra: np.ndarray, ta: np.ndarray,
              kind_b: int, params_b: np.ndarray, Rb: np.ndarray, tb: np.ndarray,
              stop: np.ndarray | None = None, rel: float = 1e-13, size: float = 1.0,
              iterations: int = 128):
    """GJK on two convex cores for ``n`` pose pairs at once: core ``a`` of
    kind ``kind_a`` (:data:`POINT` ... :data:`CONE`, parameters ``[hx, hy,
    hz, r, h, ax, ay, az]`` in its frame) at rotations ``Ra (n, 3, 3)`` and
    translations ``ta (n, 3)``, the same for ``b``.

    Returns ``(lower, upper, xa, xb)``: certified bounds on the cores'
    distance (``upper = |xa - xb|``, ``lower = v . w / |v|`` of the last
    support point) and the witness points, convex combinations of support
    points (points of the cores). A row stops once ``upper - lower <= rel *
    max(upper, size)``, or when its bounds decide ``stop[k]`` (``lower >
    stop`` or ``upper <= stop``; NaN: never), or no longer progress
    (polytope cores end exactly); both bounds are 0 when the cores meet."""
    n = len(Ra)
    Ra = np.ascontiguousarray(Ra, dtype=float).reshape(n, 3, 3)
    Rb = np.ascontiguousarray(Rb, dtype=float).reshape(n, 3, 3)
    ta = np.ascontiguousarray(ta, dtype=float).reshape(n, 3)
    tb = np.ascontiguousarray(tb, dtype=float).reshape(n, 3)
    stop = np.full(n, np.nan) if stop is None else np.ascontiguousarray(stop, dtype=float)
    lower, upper = np.zeros(n), np.zeros(n)
    xa, xb = np.zeros((n, 3)), np.zeros((n, 3))
    _gjk_kernel(int(kind_a), np.ascontiguousarray(params_a, dtype=float), Ra, ta,
                int(kind_b), np.ascontiguousarray(params_b, dtype=float), Rb, tb,
                stop, float(rel), float(size), int(iterations), lower, upper, xa, xb)
    return lower, upper, xa, xb
