"""Mesh solids in the detector: box hierarchies traversed pairwise, batched triangle geometry.

A shell made of a triangle mesh (:attr:`entities.Solid.meshes`) is decided on
its triangles, never on its merged planar faces (which generic code builds
only when it asks for them):

- :func:`tree_pairs` traverses two hierarchies (:class:`entities.Bvh`, exact
  triangle extents in each mesh's frame) level by level over arrays of node
  pairs, with a conservative box test: each box's extents in the other's
  frame, both ways — the six face axes of the separating axis theorem —
  padded by the tolerance. :func:`tree_box` does the same against one box
  in another frame (an analytic entity's world box).
- :func:`triangle_distance` is the exact distance of triangle pairs
  ``(n, 3, 3)``, batched: 0 when an edge of one crosses the other, else the
  least of the 6 vertex–face and 9 edge–edge distances (the closest points
  of two disjoint triangles are always one of those).
  :func:`triangle_contacts` classifies pairs within a tolerance: colliding
  when the distance is at most ``tol``; *crossing* (penetrating) when an
  edge of one has its ends more than ``tol`` on either side of the other's
  plane and meets that plane more than ``tol`` inside the other triangle;
  else *touching* (they meet only within the tolerance).
- :func:`points_in_mesh` is the generalized winding number of a closed
  mesh (the sum of the triangles' solid angles over 4π: 1 inside, 0
  outside, exact up to rounding away from the surface).
- :func:`mesh_verdict` is the surface part of the solid-level verdict for two
  meshes; :func:`mesh_distance` the certified branch and bound on the
  distance of two meshes (box lower bounds per node pair, exact triangle
  distances at the leaves); :func:`self_intersections` the properly
  crossing triangle pairs of one mesh.

Triangles of a mesh shell are named ``f"{solid}/tri{index}"`` in results
(:func:`triangle_name`): the index of the triangle in the cleaned mesh, offset
by the triangles of the solid's earlier mesh shells.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

try:
    import numba
except ImportError:                     # pragma: no cover - numpy traversal instead
    numba = None

from cadlink.entities import Bvh, Entity, Loop, Plane, Region, Transform, TriangleMesh

from .triangles import closest_on_triangles, dot

__all__ = [
    "MeshDistance",
    "MeshHits",
    "closest_on_segments",
    "mesh_candidates",
    "mesh_contacts",
    "mesh_distance",
    "mesh_probes",
    "mesh_shells",
    "mesh_triangle_entity",
    "mesh_verdict",
    "points_in_mesh",
    "relative_pose",
    "self_intersections",
    "tree_box",
    "tree_pairs",
    "triangle_contacts",
    "triangle_distance",
    "triangle_name",
]

#: Half-size of an empty (padding) node: it overlaps nothing and is never near.
_EMPTY = -1e150
#: Triangle pairs tested exactly at once (bounds the memory of a batch).
_BATCH = 1 << 16
#: Node pairs whose representative triangles give the branch and bound its
#: upper bounds, per level.
_PROBES = 4

_NODES: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}


def _nodes(bvh: Bvh) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Centres and half-sizes of every level's boxes (empty nodes: centre 0,
    half-size -1e150), computed once per hierarchy."""
    key = id(bvh)
    if key not in _NODES:
        cs, hs = [], []
        for lo, hi in zip(bvh.lo, bvh.hi, strict=True):
            empty = ~np.all(hi >= lo, axis=1)
            with np.errstate(invalid="ignore"):
                c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
            c[empty], h[empty] = 0.0, _EMPTY
            cs.append(c)
            hs.append(h)
        _NODES[key] = (cs, hs)
        weakref.finalize(bvh, _NODES.pop, key, None)
    return _NODES[key]


def relative_pose(pose_a: Transform, pose_b: Transform) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` placing b's frame in a's: ``x_a = R x_b + t``."""
    rel = pose_a.inverse() @ pose_b
    return rel.matrix3, rel.translation


def _split(NA: np.ndarray, NB: np.ndarray, la: int, lb: int, da: int, db: int):
    """The children of node pairs: both sides split while both have levels
    left, then the deeper one alone."""
    if la < da and lb < db:
        return ((2 * NA[:, None] + np.array([0, 0, 1, 1])).ravel(),
                (2 * NB[:, None] + np.array([0, 1, 0, 1])).ravel(), la + 1, lb + 1)
    if la < da:
        return (2 * NA[:, None] + np.array([0, 1])).ravel(), np.repeat(NB, 2), la + 1, lb
    return np.repeat(NA, 2), (2 * NB[:, None] + np.array([0, 1])).ravel(), la, lb + 1


def _gaps(ca, ha, cb, hb, R, Ra, t):
    """Per node pair, the gaps along a's axes and along b's axes ``(k, 3)``
    each: ``|centre offset| - both half extents`` (positive: separated by it
    along that axis)."""
    d = cb @ R.T + t - ca                       # b's centre in a's frame, from a's
    ga = np.abs(d) - ha - hb @ Ra.T
    gb = np.abs(d @ R) - hb - ha @ Ra
    return ga, gb


def tree_pairs(a: Bvh, b: Bvh, R: np.ndarray, t: np.ndarray,
               pad: float) -> tuple[np.ndarray, np.ndarray]:
    """Candidate triangle pairs ``(ia, ib)`` of two hierarchies whose leaf
    boxes are within ``pad`` of each other, b's frame placed in a's by
    ``x_a = R x_b + t``: every pair of triangles closer than ``pad`` is
    among them (the box test is conservative)."""
    return _tree_pairs_numpy(a, b, R, t, pad)


def _tree_pairs_numpy(a: Bvh, b: Bvh, R: np.ndarray, t: np.ndarray,
                      pad: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`tree_pairs` level by level over arrays of node pairs."""
    (ca, ha), (cb, hb) = _nodes(a), _nodes(b)
    R, t = np.asarray(R, float), np.asarray(t, float)
    Ra = np.abs(R)
    NA = NB = np.zeros(1, dtype=np.int64)
    la = lb = 0
    while True:
        ga, gb = _gaps(ca[la][NA], ha[la][NA], cb[lb][NB], hb[lb][NB], R, Ra, t)
        keep = np.all(ga <= pad, axis=1) & np.all(gb <= pad, axis=1)
        NA, NB = NA[keep], NB[keep]
        if not len(NA) or (la == a.depth and lb == b.depth):
            break
        NA, NB, la, lb = _split(NA, NB, la, lb, a.depth, b.depth)
    return _leaf_pairs(a, b, NA, NB)


_FLAT: dict[int, tuple] = {}
_FLAT_NODES: dict[int, tuple] = {}


def _flat(mesh: TriangleMesh) -> tuple:
    """The hierarchy of a mesh flattened for the compiled traversal:
    node centres and half-sizes of every level in one array with the
    levels' offsets, the leaves' triangles ``(leaves, leaf)``, the corners
    and the triangles' planes (computed once per mesh)."""
    key = id(mesh)
    if key not in _FLAT:
        bvh = mesh.bvh
        (c, h), off, leaves = _flat_nodes(bvh)
        n = mesh.normals
        _FLAT[key] = (c, h, off, bvh.depth, leaves,
                      np.ascontiguousarray(mesh.corners), np.ascontiguousarray(n),
                      np.ascontiguousarray(dot(n, mesh.corners[:, 0])))
        weakref.finalize(mesh, _FLAT.pop, key, None)
    return _FLAT[key]


def _flat_nodes(bvh: Bvh) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
    """Every level's node centres and half-sizes in one array each, the
    levels' offsets into them, and the leaves' triangles ``(leaves, leaf)``
    (computed once per hierarchy)."""
    key = id(bvh)
    if key not in _FLAT_NODES:
        cs, hs = _nodes(bvh)
        off = np.cumsum([0] + [len(c) for c in cs]).astype(np.int64)
        leaves = bvh.leaf_triangles(np.arange(len(bvh.lo[-1])))
        _FLAT_NODES[key] = ((np.ascontiguousarray(np.vstack(cs)),
                             np.ascontiguousarray(np.vstack(hs))), off,
                            np.ascontiguousarray(leaves))
        weakref.finalize(bvh, _FLAT_NODES.pop, key, None)
    return _FLAT_NODES[key]


def _apart(ca, ha, na, cb, hb, nb, R, Ra, t, pad, d) -> bool:
    """Whether box ``na`` of ``(ca, ha)`` (centres, half-sizes) and box
    ``nb`` of ``(cb, hb)``, b's frame placed in a's by ``(R, t)``, are more
    than ``pad`` apart along one of the 15 separating axes (``Ra = |R|``
    slightly widened; ``d`` scratch space for the centre offset)."""
    apart = False
    for k in range(3):
        d[k] = R[k, 0] * cb[nb, 0] + R[k, 1] * cb[nb, 1] + R[k, 2] * cb[nb, 2] + t[k] \
            - ca[na, k]
        ext = ha[na, k] + Ra[k, 0] * hb[nb, 0] + Ra[k, 1] * hb[nb, 1] + Ra[k, 2] * hb[nb, 2]
        if abs(d[k]) - ext > pad:
            apart = True
            break
    if not apart:
        for k in range(3):
            e = R[0, k] * d[0] + R[1, k] * d[1] + R[2, k] * d[2]
            ext = hb[nb, k] + Ra[0, k] * ha[na, 0] + Ra[1, k] * ha[na, 1] \
                + Ra[2, k] * ha[na, 2]
            if abs(e) - ext > pad:
                apart = True
                break
    if not apart:
        # the 9 edge-edge axes a_k x b_m (pad not divided by |a_k x b_m| <= 1:
        # conservative)
        for k in range(3):
            k1, k2 = (k + 1) % 3, (k + 2) % 3
            for m in range(3):
                m1, m2 = (m + 1) % 3, (m + 2) % 3
                ra = ha[na, k1] * Ra[k2, m] + ha[na, k2] * Ra[k1, m]
                rb = hb[nb, m1] * Ra[k, m2] + hb[nb, m2] * Ra[k, m1]
                if abs(d[k2] * R[k1, m] - d[k1] * R[k2, m]) - ra - rb > pad:
                    apart = True
                    break
            if apart:
                break
    return apart


def _near_pairs_kernel(ca, ha, offa, da, leaves_a, Ca, Na, Da,
                       cb, hb, offb, db, leaves_b, Cb, Nb, Db, R, t, pad, cap):
    """Depth-first traversal of two flattened hierarchies (see
    :func:`mesh_candidates`); returns ``(ia, ib, count)``, ``count > cap``
    when the output arrays were too small."""
    Ra = np.abs(R) + 1e-12          # parallel axes: no zero cross products
    stack = np.empty((8 * (da + db + 2), 4), dtype=np.int64)
    stack[0, 0] = 0
    stack[0, 1] = 0
    stack[0, 2] = 0
    stack[0, 3] = 0
    sp = 1
    out_a = np.empty(cap, dtype=np.int64)
    out_b = np.empty(cap, dtype=np.int64)
    count = 0
    q = np.empty((3, 3))
    d = np.empty(3)
    while sp > 0:
        sp -= 1
        i, la, j, lb = stack[sp, 0], stack[sp, 1], stack[sp, 2], stack[sp, 3]
        na, nb = offa[la] + i, offb[lb] + j
        if _apart(ca, ha, na, cb, hb, nb, R, Ra, t, pad, d):
            continue
        if la < da and lb < db:
            for u in range(2):
                for v in range(2):
                    stack[sp, 0] = 2 * i + u
                    stack[sp, 1] = la + 1
                    stack[sp, 2] = 2 * j + v
                    stack[sp, 3] = lb + 1
                    sp += 1
            continue
        if la < da:
            for u in range(2):
                stack[sp, 0] = 2 * i + u
                stack[sp, 1] = la + 1
                stack[sp, 2] = j
                stack[sp, 3] = lb
                sp += 1
            continue
        if lb < db:
            for v in range(2):
                stack[sp, 0] = i
                stack[sp, 1] = la
                stack[sp, 2] = 2 * j + v
                stack[sp, 3] = lb + 1
                sp += 1
            continue
        # a leaf pair: every triangle pair not separated by a plane or a box
        for x in range(leaves_a.shape[1]):
            ta = leaves_a[i, x]
            if ta < 0:
                continue
            for y in range(leaves_b.shape[1]):
                tb = leaves_b[j, y]
                if tb < 0:
                    continue
                for v in range(3):
                    for k in range(3):
                        q[v, k] = R[k, 0] * Cb[tb, v, 0] + R[k, 1] * Cb[tb, v, 1] \
                            + R[k, 2] * Cb[tb, v, 2] + t[k]
                # boxes in a's frame
                sep = False
                for k in range(3):
                    qlo = min(q[0, k], q[1, k], q[2, k])
                    qhi = max(q[0, k], q[1, k], q[2, k])
                    alo = min(Ca[ta, 0, k], Ca[ta, 1, k], Ca[ta, 2, k])
                    ahi = max(Ca[ta, 0, k], Ca[ta, 1, k], Ca[ta, 2, k])
                    if qlo > ahi + pad or alo > qhi + pad:
                        sep = True
                        break
                if sep:
                    continue
                # b's corners against a's plane
                above = 0
                below = 0
                for v in range(3):
                    h = Na[ta, 0] * q[v, 0] + Na[ta, 1] * q[v, 1] + Na[ta, 2] * q[v, 2] - Da[ta]
                    if h > pad:
                        above += 1
                    elif h < -pad:
                        below += 1
                if above == 3 or below == 3:
                    continue
                # a's corners against b's plane (b's normal turned into a's frame)
                n0 = R[0, 0] * Nb[tb, 0] + R[0, 1] * Nb[tb, 1] + R[0, 2] * Nb[tb, 2]
                n1 = R[1, 0] * Nb[tb, 0] + R[1, 1] * Nb[tb, 1] + R[1, 2] * Nb[tb, 2]
                n2 = R[2, 0] * Nb[tb, 0] + R[2, 1] * Nb[tb, 1] + R[2, 2] * Nb[tb, 2]
                off = n0 * q[0, 0] + n1 * q[0, 1] + n2 * q[0, 2]
                above = 0
                below = 0
                for v in range(3):
                    h = n0 * Ca[ta, v, 0] + n1 * Ca[ta, v, 1] + n2 * Ca[ta, v, 2] - off
                    if h > pad:
                        above += 1
                    elif h < -pad:
                        below += 1
                if above == 3 or below == 3:
                    continue
                if count < cap:
                    out_a[count] = ta
                    out_b[count] = tb
                count += 1
    return out_a, out_b, count


def _box_kernel(cs, hs, off, depth, leaves, cb, hb, R, t, pad):
    """Depth-first traversal of a flattened hierarchy against one box
    (centre ``cb``, half-sizes ``hb``, ``(1, 3)``; its frame placed in the
    mesh's by ``(R, t)``): the triangles of the leaves within ``pad``."""
    Ra = np.abs(R) + 1e-12
    stack = np.empty((2 * (depth + 2), 2), dtype=np.int64)
    stack[0, 0] = 0
    stack[0, 1] = 0
    sp = 1
    out = np.empty(leaves.shape[0] * leaves.shape[1], dtype=np.int64)
    count = 0
    d = np.empty(3)
    while sp > 0:
        sp -= 1
        i, level = stack[sp, 0], stack[sp, 1]
        if _apart(cs, hs, off[level] + i, cb, hb, 0, R, Ra, t, pad, d):
            continue
        if level < depth:
            for u in range(2):
                stack[sp, 0] = 2 * i + u
                stack[sp, 1] = level + 1
                sp += 1
            continue
        for x in range(leaves.shape[1]):
            if leaves[i, x] >= 0:
                out[count] = leaves[i, x]
                count += 1
    return out[:count]


if numba is not None:
    _apart = numba.njit(cache=True, nogil=True)(_apart)
    _near_pairs_kernel = numba.njit(cache=True, nogil=True)(_near_pairs_kernel)
    _box_kernel = numba.njit(cache=True, nogil=True)(_box_kernel)


def _closest_point_triangle(p, a, b, c, out):
    """Scalar :func:`detector.triangles.closest_on_triangles` (compiled): the closest point of
    triangle ``a b c`` to ``p`` into ``out``."""
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0 and d2 <= 0:
        out[:] = a
        return
    bp0, bp1, bp2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    if d3 >= 0 and d4 <= d3:
        out[:] = b
        return
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        v = d1 / (d1 - d3)
        out[0], out[1], out[2] = a[0] + v * ab0, a[1] + v * ab1, a[2] + v * ab2
        return
    cp0, cp1, cp2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    if d6 >= 0 and d5 <= d6:
        out[:] = c
        return
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        w = d2 / (d2 - d6)
        out[0], out[1], out[2] = a[0] + w * ac0, a[1] + w * ac1, a[2] + w * ac2
        return
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        for k in range(3):
            out[k] = b[k] + w * (c[k] - b[k])
        return
    s = 1.0 / (va + vb + vc)
    v, w = vb * s, vc * s
    out[0], out[1], out[2] = a[0] + ab0 * v + ac0 * w, a[1] + ab1 * v + ac1 * w, \
        a[2] + ab2 * v + ac2 * w


def _segments(p1, q1, p2, q2, x1, x2):
    """Scalar :func:`closest_on_segments` (compiled) into ``x1, x2``."""
    a = e = f = c = b = 0.0
    for k in range(3):
        d1, d2, r = q1[k] - p1[k], q2[k] - p2[k], p1[k] - p2[k]
        a += d1 * d1
        e += d2 * d2
        f += d2 * r
        c += d1 * r
        b += d1 * d2
    denom = a * e - b * b
    s = 0.0
    if denom > 1e-14 * a * e:
        s = min(max((b * f - c * e) / denom, 0.0), 1.0)
    tt = (b * s + f) / e
    if tt < 0:
        tt, s = 0.0, min(max(-c / a, 0.0), 1.0)
    elif tt > 1:
        tt, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    for k in range(3):
        x1[k] = p1[k] + s * (q1[k] - p1[k])
        x2[k] = p2[k] + tt * (q2[k] - p2[k])


def _crossings(X, Y, tol, acc, first):
    """Scalar :func:`_edge_crossings` of X's edges through Y (compiled):
    adds the crossing points to ``acc[0:3]`` and their count to ``acc[3]``;
    the first proper crossing into ``first`` (``first[3] = 1``)."""
    u0, u1, u2 = Y[1, 0] - Y[0, 0], Y[1, 1] - Y[0, 1], Y[1, 2] - Y[0, 2]
    v0, v1, v2 = Y[2, 0] - Y[0, 0], Y[2, 1] - Y[0, 1], Y[2, 2] - Y[0, 2]
    n0, n1, n2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
    area2 = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    n0, n1, n2 = n0 / area2, n1 / area2, n2 / area2
    h = np.empty(3)
    for v in range(3):
        h[v] = (X[v, 0] - Y[0, 0]) * n0 + (X[v, 1] - Y[0, 1]) * n1 + (X[v, 2] - Y[0, 2]) * n2
    x = np.empty(3)
    for k in range(3):
        i, j = k, (k + 1) % 3
        sp, sq = h[i], h[j]
        if sp == sq or not ((sp <= 0 <= sq) or (sq <= 0 <= sp)):
            continue
        lam = sp / (sp - sq)
        for m in range(3):
            x[m] = X[i, m] + lam * (X[j, m] - X[i, m])
        margin = np.inf
        for m in range(3):
            e0, e1, e2 = (Y[(m + 1) % 3, 0] - Y[m, 0], Y[(m + 1) % 3, 1] - Y[m, 1],
                          Y[(m + 1) % 3, 2] - Y[m, 2])
            w0, w1, w2 = n1 * e2 - n2 * e1, n2 * e0 - n0 * e2, n0 * e1 - n1 * e0
            wn = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            g = ((x[0] - Y[m, 0]) * w0 + (x[1] - Y[m, 1]) * w1 + (x[2] - Y[m, 2]) * w2) / wn
            margin = min(margin, g)
        if margin >= -1e-12 * np.sqrt(area2):
            acc[0] += x[0]
            acc[1] += x[1]
            acc[2] += x[2]
            acc[3] += 1.0
            if first[3] == 0 and min(-min(sp, sq), max(sp, sq)) > tol and margin > tol:
                first[0], first[1], first[2], first[3] = x[0], x[1], x[2], 1.0


def _contacts_kernel(ia, ib, Ca, Cb, R, t, tol):
    """Scalar :func:`triangle_contacts` over candidate pairs (compiled): b's
    triangles placed in a's frame by ``R, t``; points in a's frame."""
    n = len(ia)
    colliding = np.zeros(n, dtype=np.bool_)
    crossing = np.zeros(n, dtype=np.bool_)
    points = np.empty((n, 3))
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    y = np.empty(3)
    z = np.empty(3)
    acc = np.empty(4)
    first = np.empty(4)
    tol2 = tol * tol
    for r in range(n):
        for v in range(3):
            for k in range(3):
                A[v, k] = Ca[ia[r], v, k]
                B[v, k] = R[k, 0] * Cb[ib[r], v, 0] + R[k, 1] * Cb[ib[r], v, 1] \
                    + R[k, 2] * Cb[ib[r], v, 2] + t[k]
        acc[:] = 0.0
        first[:] = 0.0
        best = np.inf
        mid0 = mid1 = mid2 = 0.0
        for side in range(2):
            X, Y = (A, B) if side == 0 else (B, A)
            for v in range(3):
                _closest_point_triangle(X[v], Y[0], Y[1], Y[2], y)
                d2 = (X[v, 0] - y[0]) ** 2 + (X[v, 1] - y[1]) ** 2 + (X[v, 2] - y[2]) ** 2
                if d2 < best:
                    best = d2
                    mid0, mid1, mid2 = (0.5 * (X[v, 0] + y[0]), 0.5 * (X[v, 1] + y[1]),
                                        0.5 * (X[v, 2] + y[2]))
                if d2 <= tol2:
                    acc[0] += 0.5 * (X[v, 0] + y[0])
                    acc[1] += 0.5 * (X[v, 1] + y[1])
                    acc[2] += 0.5 * (X[v, 2] + y[2])
                    acc[3] += 1.0
        for i in range(3):
            for j in range(3):
                _segments(A[i], A[(i + 1) % 3], B[j], B[(j + 1) % 3], y, z)
                d2 = (y[0] - z[0]) ** 2 + (y[1] - z[1]) ** 2 + (y[2] - z[2]) ** 2
                if d2 < best:
                    best = d2
                    mid0, mid1, mid2 = 0.5 * (y[0] + z[0]), 0.5 * (y[1] + z[1]), \
                        0.5 * (y[2] + z[2])
                if d2 <= tol2:
                    acc[0] += 0.5 * (y[0] + z[0])
                    acc[1] += 0.5 * (y[1] + z[1])
                    acc[2] += 0.5 * (y[2] + z[2])
                    acc[3] += 1.0
        before = acc[3]
        _crossings(A, B, tol, acc, first)
        _crossings(B, A, tol, acc, first)
        meet = acc[3] > before
        colliding[r] = meet or best <= tol2
        crossing[r] = first[3] > 0
        if crossing[r]:
            points[r, 0], points[r, 1], points[r, 2] = first[0], first[1], first[2]
        elif acc[3] > 0:
            points[r, 0], points[r, 1], points[r, 2] = acc[0] / acc[3], acc[1] / acc[3], \
                acc[2] / acc[3]
        else:
            points[r, 0], points[r, 1], points[r, 2] = mid0, mid1, mid2
    return colliding, crossing, points


if numba is not None:
    _closest_point_triangle = numba.njit(cache=True, nogil=True)(_closest_point_triangle)
    _segments = numba.njit(cache=True, nogil=True)(_segments)
    _crossings = numba.njit(cache=True, nogil=True)(_crossings)
    _contacts_kernel = numba.njit(cache=True, nogil=True)(_contacts_kernel)


def mesh_contacts(ma: TriangleMesh, mb: TriangleMesh, ia: np.ndarray, ib: np.ndarray,
                  R: np.ndarray, t: np.ndarray, tol: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`triangle_contacts` of the triangle pairs ``(ia, ib)`` of two
    meshes, b placed in a's frame by ``R, t`` (points in a's frame):
    compiled when numba is installed, else batched numpy."""
    if numba is None or not len(ia):
        return triangle_contacts(ma.corners[ia], mb.corners[ib] @ R.T + t, tol)
    return _contacts_kernel(np.ascontiguousarray(ia, dtype=np.int64),
                            np.ascontiguousarray(ib, dtype=np.int64), _flat(ma)[5],
                            _flat(mb)[5], np.ascontiguousarray(R, dtype=float),
                            np.ascontiguousarray(t, dtype=float), float(tol))


def mesh_candidates(ma: TriangleMesh, mb: TriangleMesh, R: np.ndarray, t: np.ndarray,
                    pad: float) -> tuple[np.ndarray, np.ndarray]:
    """The triangle pairs of two meshes (b placed in a's frame by ``R, t``)
    that can be within ``pad``: the pairs of :func:`tree_pairs` whose
    triangles' boxes (in a's frame) and planes do not separate them by more
    than ``pad``. Compiled by numba when it is installed (a depth-first
    traversal, one pass), else numpy level by level."""
    R = np.ascontiguousarray(R, dtype=float)
    t = np.ascontiguousarray(t, dtype=float)
    if numba is None:
        ia, ib = tree_pairs(ma.bvh, mb.bvh, R, t, pad)
        B = mb.corners[ib] @ R.T + t
        A = ma.corners[ia]
        keep = ~_plane_separated(A, B, pad) & np.all(
            (A.min(axis=1) <= B.max(axis=1) + pad) & (B.min(axis=1) <= A.max(axis=1) + pad),
            axis=1)
        return ia[keep], ib[keep]
    fa, fb = _flat(ma), _flat(mb)
    cap = 4096
    while True:
        ia, ib, count = _near_pairs_kernel(*fa, *fb, R, t, float(pad), cap)
        if count <= cap:
            return ia[:count], ib[:count]
        cap = count


def _leaf_pairs(a: Bvh, b: Bvh, NA: np.ndarray, NB: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle pair of the leaf pairs ``(NA, NB)`` (padding dropped)."""
    ta, tb = a.leaf_triangles(NA), b.leaf_triangles(NB)
    ia = np.repeat(ta, tb.shape[1], axis=1).ravel()
    ib = np.tile(tb, (1, ta.shape[1])).ravel()
    ok = (ia >= 0) & (ib >= 0)
    return ia[ok], ib[ok]


def tree_box(bvh: Bvh, lo: np.ndarray, hi: np.ndarray, R: np.ndarray, t: np.ndarray,
             pad: float) -> np.ndarray:
    """The triangles (sorted indices) of leaves within ``pad`` of the box
    ``[lo, hi]`` given in another frame, placed in the mesh's frame by
    ``x_mesh = R x_box + t``: every triangle closer than ``pad`` to the box
    is among them (compiled when numba is installed)."""
    cs, hs = _nodes(bvh)
    R, t = np.asarray(R, float), np.asarray(t, float)
    lo, hi = np.asarray(lo, float).reshape(1, 3), np.asarray(hi, float).reshape(1, 3)
    cb, hb = 0.5 * (lo + hi), 0.5 * (hi - lo)
    if numba is not None:
        flat, off, leaves = _flat_nodes(bvh)
        return np.sort(_box_kernel(flat[0], flat[1], off, bvh.depth, leaves, cb, hb,
                                   np.ascontiguousarray(R), np.ascontiguousarray(t),
                                   float(pad)))
    Ra = np.abs(R)
    NA = np.zeros(1, dtype=np.int64)
    for level in range(bvh.depth + 1):
        ga, gb = _gaps(cs[level][NA], hs[level][NA], cb, hb, R, Ra, t)
        NA = NA[np.all(ga <= pad, axis=1) & np.all(gb <= pad, axis=1)]
        if not len(NA):
            return np.zeros(0, dtype=np.int64)
        if level < bvh.depth:
            NA = (2 * NA[:, None] + np.array([0, 1])).ravel()
    tri = bvh.leaf_triangles(NA).ravel()
    return np.sort(tri[tri >= 0])


# ---------------------------------------------------------------------------
# batched triangle geometry
# ---------------------------------------------------------------------------
def closest_on_segments(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray]:
    """The closest points ``(x1, x2)`` of segment pairs ``p1 q1`` and
    ``p2 q2`` (``(n, 3)`` each; Ericson's clamped form, segments of
    positive length)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = dot(d1, d1), dot(d2, d2), dot(d2, r)
    c, b = dot(d1, r), dot(d1, d2)
    denom = a * e - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        # parallel segments (denom ~ 0): any s; start from p1
        s = np.where(denom > 1e-14 * a * e, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        tt = (b * s + f) / e
        s = np.where(tt < 0, np.clip(-c / a, 0.0, 1.0), np.where(tt > 1, np.clip((b - c) / a,
                                                                                 0.0, 1.0), s))
    tt = np.clip(tt, 0.0, 1.0)
    return p1 + s[:, None] * d1, p2 + tt[:, None] * d2


_EDGES = np.array([[0, 1], [1, 2], [2, 0]])


def _edge_crossings(A: np.ndarray, B: np.ndarray, tol: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the edges of triangles ``A`` cross triangles ``B`` (``(n, 3, 3)``
    each). Returns ``(hit, proper, x)``, ``(n, 3)``, ``(n, 3)`` and
    ``(n, 3, 3)``: edge ``k`` of ``A[i]`` meets ``B[i]`` at ``x[i, k]``
    (``hit``: ends on opposite sides of B's plane, or one on it, and the
    crossing point in the closed triangle); ``proper``: its ends more than
    ``tol`` on either side and the crossing point more than ``tol`` inside
    the triangle."""
    nb = np.cross(B[:, 1] - B[:, 0], B[:, 2] - B[:, 0])
    area2 = np.linalg.norm(nb, axis=1)
    nb = nb / area2[:, None]
    s = dot(A - B[:, :1], nb[:, None, :])                       # (n, 3) heights of A's corners
    sp, sq = s[:, _EDGES[:, 0]], s[:, _EDGES[:, 1]]
    P, Q = A[:, _EDGES[:, 0]], A[:, _EDGES[:, 1]]
    straddle = ((sp <= 0) & (sq >= 0) | (sp >= 0) & (sq <= 0)) & (sp != sq)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(straddle, sp / (sp - sq), 0.0)
    x = P + lam[..., None] * (Q - P)
    # in-plane signed distances of x to B's three edge lines (inside: > 0)
    e = B[:, _EDGES[:, 1]] - B[:, _EDGES[:, 0]]                 # (n, 3, 3) B's edges
    inward = np.cross(nb[:, None, :], e)                        # (n, 3, 3)
    inward /= np.linalg.norm(inward, axis=2, keepdims=True)
    rel = x[:, :, None, :] - B[:, None, _EDGES[:, 0], :]        # (n, 3 edges of A, 3 of B, 3)
    margin = np.min(dot(rel, inward[:, None, :, :]), axis=2)   # (n, 3)
    scale = np.sqrt(area2)[:, None]
    hit = straddle & (margin >= -1e-12 * scale)
    proper = straddle & (np.minimum(-np.minimum(sp, sq), np.maximum(sp, sq)) > tol) & \
        (margin > tol)
    return hit, proper, x


def _candidates(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 15 candidate closest-point pairs of triangle pairs ``(n, 15, 3)``
    each: A's corners on B, B's corners on A, the 9 edge–edge pairs."""
    n = len(A)
    VA = closest_on_triangles(np.repeat(B, 3, axis=0), A.reshape(-1, 3)).reshape(n, 3, 3)
    VB = closest_on_triangles(np.repeat(A, 3, axis=0), B.reshape(-1, 3)).reshape(n, 3, 3)
    ia, ib = np.repeat(np.arange(3), 3), np.tile(np.arange(3), 3)
    ea0, ea1 = A[:, _EDGES[ia, 0]].reshape(-1, 3), A[:, _EDGES[ia, 1]].reshape(-1, 3)
    eb0, eb1 = B[:, _EDGES[ib, 0]].reshape(-1, 3), B[:, _EDGES[ib, 1]].reshape(-1, 3)
    xa, xb = closest_on_segments(ea0, ea1, eb0, eb1)
    return (np.concatenate([A, VB, xa.reshape(n, 9, 3)], axis=1),
            np.concatenate([VA, B, xb.reshape(n, 9, 3)], axis=1))


def triangle_distance(A: np.ndarray, B: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact distance of triangle pairs ``A, B (n, 3, 3)`` with the
    closest points ``(d (n,), pa (n, 3), pb (n, 3))``: 0 (one crossing point
    twice) when an edge of one meets the other, else the least of the 6
    vertex–face and 9 edge–edge distances."""
    A, B = np.asarray(A, float).reshape(-1, 3, 3), np.asarray(B, float).reshape(-1, 3, 3)
    d, pa, pb, _ = _distance(A, B)
    return d, pa, pb


def _distance(A: np.ndarray, B: np.ndarray, tol: float = 0.0):
    """:func:`triangle_distance`, and a contact point per pair: the mean
    of the candidate pairs' midpoints within ``tol`` (and of the crossing
    points), which lies inside the contact region of two flush triangles
    rather than on its boundary."""
    n = len(A)
    if not n:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))
    cand_a, cand_b = _candidates(A, B)
    d2 = dot(cand_a - cand_b, cand_a - cand_b)
    k = np.argmin(d2, axis=1)
    rows = np.arange(n)
    pa, pb = cand_a[rows, k], cand_b[rows, k]
    d = np.sqrt(d2[rows, k])
    w = (d2 <= tol * tol).astype(float)
    total, count = np.einsum("nk,nkj->nj", w, 0.5 * (cand_a + cand_b)), w.sum(axis=1)
    # an edge of one crossing the other: they meet
    for X, Y in ((A, B), (B, A)):
        hit, _, x = _edge_crossings(X, Y, 0.0)
        any_hit = hit.any(axis=1)
        if any_hit.any():
            first = np.argmax(hit, axis=1)
            p = x[rows, first]
            d = np.where(any_hit, 0.0, d)
            pa = np.where(any_hit[:, None], p, pa)
            pb = np.where(any_hit[:, None], p, pb)
            total += np.einsum("nk,nkj->nj", hit.astype(float), x)
            count += hit.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        contact = np.where(count[:, None] > 0, total / count[:, None], 0.5 * (pa + pb))
    return d, pa, pb, contact


def _plane_separated(A: np.ndarray, B: np.ndarray, pad: float) -> np.ndarray:
    """Pairs whose corners of one lie all more than ``pad`` on one side of
    the other's plane (a sufficient test for a distance above ``pad``)."""
    out = np.zeros(len(A), dtype=bool)
    for X, Y in ((A, B), (B, A)):
        n = np.cross(Y[:, 1] - Y[:, 0], Y[:, 2] - Y[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        s = dot(X - Y[:, :1], n[:, None, :])
        out |= np.all(s > pad, axis=1) | np.all(s < -pad, axis=1)
    return out


def triangle_contacts(A: np.ndarray, B: np.ndarray, tol: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Classify triangle pairs ``A, B (n, 3, 3)`` within ``tol``: returns
    ``(colliding, crossing, points)`` — distance at most ``tol``; crossing
    properly (see the module docs: penetration beyond the tolerance); a
    witness point per pair (a crossing point, or the mean of the contact
    points found, inside the contact of two flush triangles)."""
    A, B = np.asarray(A, float).reshape(-1, 3, 3), np.asarray(B, float).reshape(-1, 3, 3)
    n = len(A)
    colliding, crossing = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    points = np.full((n, 3), np.nan)
    near = np.flatnonzero(~_plane_separated(A, B, tol))
    if not len(near):
        return colliding, crossing, points
    a, b = A[near], B[near]
    d, _, _, contact = _distance(a, b, tol)
    colliding[near] = d <= tol
    points[near] = contact
    for X, Y in ((a, b), (b, a)):
        _, proper, x = _edge_crossings(X, Y, tol)
        hit = proper.any(axis=1)
        rows = np.flatnonzero(hit & ~crossing[near])
        crossing[near[rows]] = True
        points[near[rows]] = x[rows, np.argmax(proper[rows], axis=1)]
    return colliding, crossing, points


# ---------------------------------------------------------------------------
# point in mesh
# ---------------------------------------------------------------------------
def points_in_mesh(points: np.ndarray, mesh: TriangleMesh, chunk: int = 1 << 21) -> np.ndarray:
    """Whether points ``(k, 3)`` (the mesh's frame) lie inside a closed mesh:
    its generalized winding number ``Σ Ω / 4π`` over the triangles' solid
    angles (Van Oosterom and Strackee's formula) is above 1/2.

    The winding number is 1 inside and 0 outside up to rounding, however the
    mesh is triangulated (no ray can graze an edge). A point on the surface
    has 1/2 and is an edge case: within rounding of the surface either
    answer may come (callers probe off the surface, or a material point of
    a surface that does not meet the mesh's)."""
    P = np.asarray(points, float).reshape(-1, 3)
    C = mesh.corners
    out = np.zeros(len(P), dtype=bool)
    step = max(1, chunk // max(len(C), 1))
    for s in range(0, len(P), step):
        V = C[None, :, :, :] - P[s:s + step, None, None, :]       # (p, m, 3, 3)
        L = np.linalg.norm(V, axis=3)
        a, b, c = V[:, :, 0], V[:, :, 1], V[:, :, 2]
        num = dot(a, np.cross(b, c))
        den = (L[..., 0] * L[..., 1] * L[..., 2] + dot(a, b) * L[..., 2]
               + dot(a, c) * L[..., 1] + dot(b, c) * L[..., 0])
        w = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
        out[s:s + step] = w > 0.5
    return out


# ---------------------------------------------------------------------------
# solids
# ---------------------------------------------------------------------------
def triangle_name(solid: str, offset: int, index: np.ndarray) -> list[str]:
    """Result names of mesh triangles: ``f"{solid}/tri{offset + index}"``."""
    return [f"{solid}/tri{offset + int(i)}" for i in np.asarray(index).ravel()]


def mesh_shells(solid) -> list[tuple[int, TriangleMesh, int]]:
    """The solid's mesh shells as ``(shell, mesh, offset)``: ``offset`` is
    the number of triangles of its earlier mesh shells (result names)."""
    out, offset = [], 0
    for k, m in enumerate(solid.meshes):
        if m is not None:
            out.append((k, m, offset))
            offset += len(m.triangles)
    return out


_TRIANGLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def mesh_triangle_entity(mesh: TriangleMesh, index: int, name: str) -> Entity:
    """Triangle ``index`` of a mesh as a planar entity (solid frame), for the
    generic entity algorithms (built once per triangle)."""
    cache = _TRIANGLES.setdefault(mesh, {})
    if index not in cache:
        c = mesh.corners[index]
        n = np.cross(c[1] - c[0], c[2] - c[0])
        frame = Transform.from_frame(c[0], n / np.linalg.norm(n), c[1] - c[0])
        loop = Loop(frame.inverse().apply(c)[:, :2])
        cache[index] = Entity(Plane(), Region(loops=[loop]), name=name, frame=frame)
    return cache[index]


def mesh_probes(mesh: TriangleMesh, pose: Transform, points: np.ndarray, tol: float,
                band: float, depth: float, most: int = 64) -> np.ndarray:
    """Probe points for shared volume at contact witnesses (see
    :mod:`detector.contact`): each world point within ``2 tol`` of a
    triangle's plane and more than ``band`` inside the triangle is moved
    ``depth`` along the triangle's normal, both ways (at most ``most``
    points looked at); ``(k, 3)``."""
    pts = np.asarray(points, float).reshape(-1, 3)[:most]
    if not len(pts):
        return np.zeros((0, 3))
    local = pose.inverse().apply(pts)
    R = pose.matrix3
    out = []
    eye = np.eye(3)
    for p in local:
        tri = tree_box(mesh.bvh, p, p, eye, np.zeros(3), 2.0 * tol)
        if not len(tri):
            continue
        C, n = mesh.corners[tri], mesh.normals[tri]
        h = np.abs(dot(p - C[:, 0], n))
        e = C[:, _EDGES[:, 1]] - C[:, _EDGES[:, 0]]
        inward = np.cross(n[:, None, :], e)
        inward /= np.linalg.norm(inward, axis=2, keepdims=True)
        margin = np.min(dot(p - C[:, _EDGES[:, 0]], inward), axis=1)
        ok = (h <= 2.0 * tol) & (margin > band)
        if ok.any():
            w = n[ok] @ R.T
            q = pose.apply(p[None])[0]
            out += [q + depth * w, q - depth * w]
    return np.vstack(out) if out else np.zeros((0, 3))


@dataclass
class MeshHits:
    """Interfering triangle pairs of two mesh shells (world witness points).

    Attributes
    ----------
    ia, ib : (k,) ndarray
        Triangle indices in each mesh.
    crossing : (k,) ndarray of bool
        Penetrating beyond the tolerance (the others only touch).
    points : (k, 3) ndarray
        World witness points.
    """

    ia: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    ib: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    crossing: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __len__(self) -> int:
        return len(self.ia)


def mesh_verdict(ma: TriangleMesh, pose_a: Transform, mb: TriangleMesh, pose_b: Transform,
                 tol: float, first_only: bool = False) -> MeshHits:
    """The interfering triangle pairs of two posed meshes (within ``tol``):
    candidates from :func:`tree_pairs`, classified by
    :func:`triangle_contacts`. With ``first_only`` a proper crossing found
    is returned alone (the verdict needs no more)."""
    R, t = relative_pose(pose_a, pose_b)
    ia, ib = mesh_candidates(ma, mb, R, t, tol)
    out = []
    for s in range(0, len(ia), _BATCH):
        ja, jb = ia[s:s + _BATCH], ib[s:s + _BATCH]
        col, cross, pts = mesh_contacts(ma, mb, ja, jb, R, t, tol)
        if first_only and cross.any():
            k = int(np.argmax(cross))
            return MeshHits(ja[k:k + 1], jb[k:k + 1], cross[k:k + 1],
                            pose_a.apply(pts[k:k + 1]))
        out.append((ja[col], jb[col], cross[col], pts[col]))
    if not out:
        return MeshHits()
    ja, jb, cross, pts = (np.concatenate(x) for x in zip(*out, strict=True))
    return MeshHits(ja, jb, cross, pose_a.apply(pts) if len(pts) else pts)


def self_intersections(mesh: TriangleMesh, tol: float = 0.0) -> np.ndarray:
    """The pairs ``(k, 2)`` of triangles of one mesh that cross properly
    (an edge of one through the inside of the other, beyond ``tol``),
    ``i < j``; triangles sharing a vertex are left out (they meet by
    construction)."""
    ia, ib = mesh_candidates(mesh, mesh, np.eye(3), np.zeros(3), tol)
    keep = ia < ib
    ia, ib = ia[keep], ib[keep]
    T = mesh.triangles
    shared = np.any(T[ia][:, :, None] == T[ib][:, None, :], axis=(1, 2))
    ia, ib = ia[~shared], ib[~shared]
    found = []
    for s in range(0, len(ia), _BATCH):
        ja, jb = ia[s:s + _BATCH], ib[s:s + _BATCH]
        A, B = mesh.corners[ja], mesh.corners[jb]
        near = ~_plane_separated(A, B, tol)
        ja, jb, A, B = ja[near], jb[near], A[near], B[near]
        cross = _edge_crossings(A, B, tol)[1].any(axis=1) | \
            _edge_crossings(B, A, tol)[1].any(axis=1)
        found.append(np.column_stack([ja[cross], jb[cross]]))
    return np.vstack(found) if found else np.zeros((0, 2), dtype=np.int64)


# ---------------------------------------------------------------------------
# distance
# ---------------------------------------------------------------------------
def _first_triangles(bvh: Bvh, nodes: np.ndarray, level: int) -> np.ndarray:
    """A triangle of each (non-empty) node of a level: its first leaf's first."""
    leaves = nodes << (bvh.depth - level)
    return bvh.leaf_triangles(leaves)[:, 0]


@dataclass
class MeshDistance:
    """The certified bounds of :func:`mesh_distance` (world witness points)."""

    lower: float
    upper: float
    points: np.ndarray
    ia: int = -1
    ib: int = -1


def mesh_distance(ma: TriangleMesh, pose_a: Transform, mb: TriangleMesh, pose_b: Transform,
                  eps: float = 0.0, threshold: float | None = None) -> MeshDistance:
    """Certified bounds ``lower <= d <= upper`` on the distance of two posed
    meshes (their triangles), by branch and bound over node pairs: a pair's
    lower bound is the distance of one box to the other's box in its frame
    (the larger of the two ways); representative triangles of the nearest
    pairs give exact upper bounds; pairs whose bound reaches the best
    distance (less ``eps``) are dropped; surviving leaf pairs are measured
    exactly (:func:`triangle_distance`). With a ``threshold``, pairs are
    also dropped once their bound reaches it, and the search stops as soon
    as a distance below it is found: only ``upper < threshold`` or
    ``lower >= threshold`` is decided."""
    A, B = ma.bvh, mb.bvh
    (ca, ha), (cb, hb) = _nodes(A), _nodes(B)
    R, t = relative_pose(pose_a, pose_b)
    Ra = np.abs(R)
    cap = np.inf if threshold is None else float(threshold)
    NA = NB = np.zeros(1, dtype=np.int64)
    la = lb = 0
    best, pa, pb, wa, wb = np.inf, np.full(3, np.nan), np.full(3, np.nan), -1, -1
    floor = np.inf

    def measure(ta: np.ndarray, tb: np.ndarray):
        nonlocal best, pa, pb, wa, wb
        ok = (ta >= 0) & (tb >= 0)
        ta, tb = ta[ok], tb[ok]
        for s in range(0, len(ta), _BATCH):
            xa, xb = ta[s:s + _BATCH], tb[s:s + _BATCH]
            d, p, q = triangle_distance(ma.corners[xa], mb.corners[xb] @ R.T + t)
            k = int(np.argmin(d)) if len(d) else -1
            if k >= 0 and d[k] < best:
                best, pa, pb, wa, wb = float(d[k]), p[k], q[k], int(xa[k]), int(xb[k])

    while True:
        ga, gb = _gaps(ca[la][NA], ha[la][NA], cb[lb][NB], hb[lb][NB], R, Ra, t)
        bound = np.maximum(np.linalg.norm(np.maximum(ga, 0.0), axis=1),
                           np.linalg.norm(np.maximum(gb, 0.0), axis=1))
        near = np.argsort(bound)[:_PROBES] if len(bound) > _PROBES else np.arange(len(bound))
        measure(_first_triangles(A, NA[near], la), _first_triangles(B, NB[near], lb))
        if threshold is not None and best < cap:      # below the threshold: decided
            floor = min(floor, float(bound.min()))
            break
        cut = min(best - eps, cap)
        keep = bound < cut
        dropped = bound[~keep]
        dropped = dropped[dropped < best]
        if len(dropped):
            floor = min(floor, float(dropped.min()))
        NA, NB = NA[keep], NB[keep]
        if not len(NA):
            break
        if la == A.depth and lb == B.depth:
            measure(*_leaf_pairs(A, B, NA, NB))
            break
        NA, NB, la, lb = _split(NA, NB, la, lb, A.depth, B.depth)
    lower = max(0.0, min(best, floor))
    pts = np.vstack([pose_a.apply(pa[None])[0], pose_a.apply(pb[None])[0]]) \
        if np.isfinite(best) else np.full((2, 3), np.nan)
    return MeshDistance(lower, best, pts, wa, wb)
