"""Tessellation of entities and solids at a requested chordal tolerance.

Meshes are never the truth in cadlink: they serve the mesh cross-check and
the pictures. Still, they honour the exact model: the parameter region of
an entity (ranges, loops with arcs, holes cut by negative entities) is
triangulated in the (u, v) plane by a constrained Delaunay triangulation
(scipy's Delaunay; the boundary segments it misses are recovered by edge
flips, so the triangulator adds no point of its own), refined until every
triangle deviates from the surface by at most the tolerance at its centroid
and edge midpoints, and mapped to space. A solid's entity meshes are then
made conforming — every boundary vertex of one entity that lies on a
boundary edge of another is inserted into that edge — and welded, so that
entities which close up give a watertight mesh.
"""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
import trimesh
from scipy.spatial import Delaunay, QhullError, cKDTree

from .entity import Entity
from .errors import GeometryError
from .nurbs import NurbsCurve
from .transform import Transform

__all__ = ["EntityMesh", "constrained_delaunay", "tessellate_entity", "tessellate_solid"]

_MAX_REFINE = 8
_SAMPLE = 17
# Initial edge length, in the scaled (u, v) metric, as a multiple of
# sqrt(tolerance); the a-posteriori refinement fixes the triangles it misses.
_STEP = 2.0
# Barycentric points at which a triangle is compared with the surface.
_BARY = np.array([[1 / 3, 1 / 3, 1 / 3], [0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5],
                  [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3],
                  [1 / 6, 5 / 12, 5 / 12], [5 / 12, 1 / 6, 5 / 12], [5 / 12, 5 / 12, 1 / 6]])


class EntityMesh:
    """An entity's triangulation: parameters ``uv (m, 2)``, points
    ``vertices (m, 3)`` and ``faces (f, 3)`` (counter-clockwise in (u, v))."""

    __slots__ = ("faces", "uv", "vertices")

    def __init__(self, uv: np.ndarray, vertices: np.ndarray, faces: np.ndarray):
        self.uv, self.vertices, self.faces = uv, vertices, faces

    def to_trimesh(self) -> trimesh.Trimesh:
        """As a :class:`trimesh.Trimesh` (no processing)."""
        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def _metric(entity: Entity) -> tuple[np.ndarray, np.ndarray]:
    """Scales making the (u, v) plane roughly isotropic, and first-derivative norms.

    Returns ``scale (2,)`` with ``|D²x[h, h]| <~ 2 |diag(scale) h|²`` and
    ``jac (2,)`` the largest ``|x_u|``, ``|x_v|`` over the rect.
    """
    u0, u1, v0, v1 = entity.rect
    uu, vv = np.meshgrid(np.linspace(u0, u1, _SAMPLE), np.linspace(v0, v1, _SAMPLE))
    ev = entity.surface.evaluate(uu, vv, 2)
    muu, muv, mvv = (1.25 * np.linalg.norm(d, axis=-1).max() for d in (ev.duu, ev.duv, ev.dvv))
    jac = np.array([np.linalg.norm(ev.du, axis=-1).max(), np.linalg.norm(ev.dv, axis=-1).max()])
    scale = np.sqrt(np.array([max(muu, muv), max(mvv, muv)]))
    # A flat direction (a cylinder's v) gets a quarter of the other's scale:
    # long triangles along the rulings, but not slivers.
    if scale.max() > 0:
        scale = np.maximum(scale, 0.25 * scale.max())
    return scale, jac


def _split_segment(p: np.ndarray, q: np.ndarray, step: np.ndarray, h: float) -> np.ndarray:
    """Points from p (included) to q (excluded) at most ``h`` apart in scaled units."""
    n = max(1, int(np.ceil(np.linalg.norm((q - p) * step) / h)))
    t = np.arange(n)[:, None] / n
    return p + t * (q - p)


def _boundary_pslg(entity: Entity, holes, scale, jac, tolerance):
    """Segments of every boundary relevant to the entity, in parameter units.

    Returns ``points (m, 2)`` and ``segments (s, 2)``.
    """
    u0, u1, v0, v1 = entity.rect
    # Straight pieces at most sqrt(tolerance) long in the scaled metric, where
    # the linear-interpolation error of a triangle is below the tolerance.
    h = _STEP * np.sqrt(tolerance)
    step = scale + 1e-300
    rings: list[tuple[np.ndarray, bool]] = []

    def add_polyline(poly: np.ndarray, closed: bool) -> None:
        pts = []
        n = len(poly)
        for i in range(n if closed else n - 1):
            pts.append(_split_segment(poly[i], poly[(i + 1) % n], step, h))
        ring = np.vstack(pts)
        rings.append((ring, True) if closed else (np.vstack([ring, poly[-1:]]), False))

    # The rect's sides are boundaries where a range bounds the region; where
    # loops alone do, extra sides (tangent to a loop, say) would only spoil
    # the triangles.
    reg = entity.region
    for axis, given in ((0, reg.u_range), (1, reg.v_range)):
        if given is None and reg.has_loops:
            continue
        for val in entity.rect[2 * axis: 2 * axis + 2]:
            o0, o1 = entity.rect[2 - 2 * axis: 4 - 2 * axis]
            seg = [[val, o0], [val, o1]] if axis == 0 else [[o0, val], [o1, val]]
            add_polyline(np.array(seg), False)

    def loop_polylines(ent: Entity):
        for loop in ent.region.loops:
            # Arc sagitta in 3D ~ jac * rho * (1 - cos(phi / 2)) <= tolerance / 2.
            rho = np.max(loop.edge_arrays().radius, initial=0.0)
            j = max(jac.max(), 1e-300)
            if rho > 0:
                c = 1.0 - tolerance / (2.0 * j * rho)
                max_angle = 2.0 * np.arccos(np.clip(c, -1.0, 1.0)) if c > -1 else np.pi / 2
            else:
                max_angle = np.pi / 2
            max_length = None
            if loop.has_curves:
                # curve edges: pieces short enough that their sagitta
                # L^2 kappa / 8 (kappa the largest sampled curvature) stays
                # below tolerance / 2 in 3D
                kappa = max(_max_curvature(c) for c in loop.curves if c is not None)
                if kappa > 0:
                    max_length = float(np.sqrt(4.0 * tolerance / (j * kappa)))
            yield loop.polyline(min(max_angle, np.pi / 8), max_length)

    for poly in loop_polylines(entity):
        add_polyline(poly, True)
    # A hole may be authored a period away from its host's rect: add every
    # periodic image that meets the rect.
    images = [(0.0,) if p is None else (-p, 0.0, p) for p in entity.surface.periods]
    for hole in holes:
        hu0, hu1, hv0, hv1 = hole.rect
        for du, dv in itertools.product(*images):
            if hu1 + du < u0 or hu0 + du > u1 or hv1 + dv < v0 or hv0 + dv > v1:
                continue
            off = np.array([du, dv])
            for poly in loop_polylines(hole):
                add_polyline(poly + off, True)
            reg = hole.effective_region
            for axis, rng in ((0, reg.u_range), (1, reg.v_range)):
                for val in () if rng is None else rng:
                    if axis == 0:
                        seg = [[val + du, max(v0, hv0 + dv)], [val + du, min(v1, hv1 + dv)]]
                    else:
                        seg = [[max(u0, hu0 + du), val + dv], [min(u1, hu1 + du), val + dv]]
                    add_polyline(np.array(seg), False)
    points, segments, start = [], [], 0
    for ring, closed in rings:
        n = len(ring)
        idx = np.arange(n) + start
        points.append(ring)
        if closed:
            segments.append(np.column_stack([idx, np.roll(idx, -1)]))
        else:
            segments.append(np.column_stack([idx[:-1], idx[1:]]))
        start += n
    # Corners shared by two polylines appear twice: keep each point once.
    points, inv = np.unique(np.vstack(points), axis=0, return_inverse=True)
    segments = inv.ravel()[np.vstack(segments)]
    segments = segments[segments[:, 0] != segments[:, 1]]
    return points, np.unique(np.sort(segments, axis=1), axis=0)


def _deviation(entity: Entity, uv: np.ndarray, xyz: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Largest distance, per face, between the flat triangle and the surface
    at the same barycentric points: centroid, edge midpoints and six more."""
    bary = _BARY
    tuv = uv[faces]                      # (f, 3, 2)
    txyz = xyz[faces]                    # (f, 3, 3)
    puv = np.einsum("bk,fkd->fbd", bary, tuv)
    flat = np.einsum("bk,fkd->fbd", bary, txyz)
    exact = entity.surface.points(puv[..., 0], puv[..., 1])
    return np.linalg.norm(exact - flat, axis=-1).max(axis=1)


def _max_curvature(curve: NurbsCurve, per_span: int = 32) -> float:
    """The largest curvature of a planar NURBS curve at ``per_span`` samples a span."""
    brk = curve.basis.breaks
    g = np.arange(per_span + 1) / per_span
    t = (brk[:-1, None] + (brk[1:] - brk[:-1])[:, None] * g[None, :]).reshape(-1)
    _, d1, d2 = curve.derivatives(t, 2)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(speed > 0, cross / speed**3, 0.0)
    return float(np.max(k, initial=0.0))


def tessellate_entity(entity: Entity, tolerance: float, holes=(),
                      transform: Transform | None = None) -> EntityMesh:
    """Triangulate one positive entity minus its ``holes`` within ``tolerance``.

    Parameters
    ----------
    entity : Entity
    tolerance : float
        Chordal tolerance (stage units): every triangle is within it of the
        surface at ten barycentric points (centroid, edge midpoints and six
        more), a check that bounds the true deviation closely.
    holes : sequence of Entity
        Negative entities cut in ``entity``.
    transform : Transform, optional
        Pose applied to the vertices (default: the entity in its solid frame).

    Returns
    -------
    EntityMesh
    """
    if not np.isfinite(tolerance) or tolerance <= 0:
        raise GeometryError(f"must be > 0 (got {tolerance!r})", "tolerance", entity.name)
    scale, jac = _metric(entity)
    points, segments = _boundary_pslg(entity, holes, scale, jac, tolerance)
    # Work in the scaled plane so that Delaunay's empty circles are round
    # in the surface's own metric.
    s = np.where(scale > 0, scale, 1.0)
    extent = (entity.rect[1::2] - entity.rect[::2]) * s
    s = s / max(extent.max(), 1e-300)          # scaled domain of unit size
    with np.errstate(divide="ignore"):
        spacing = np.where(scale > 0, _STEP * np.sqrt(tolerance) / scale, np.inf)
    grid = _interior_grid(entity, holes, spacing)
    # Grid points that encroach on a boundary segment would keep it from
    # being a Delaunay edge: leave them out rather than flip around them.
    steiner = grid[~_encroaching(points * s, segments, grid * s)[0]]
    for _ in range(_MAX_REFINE):
        # Keep first occurrences, in order, so that segment indices into
        # ``points`` stay valid.
        uv = np.vstack([points, steiner])
        uv = uv[np.sort(np.unique(uv, axis=0, return_index=True)[1])]
        triangles = constrained_delaunay(uv * s, segments, entity.name)
        faces = triangles[_keep_material(entity, holes, uv, triangles)]
        xyz = entity.surface.points(uv[:, 0], uv[:, 1])
        bad = faces[_deviation(entity, uv, xyz, faces) > 0.85 * tolerance]
        if not len(bad):
            break
        # Refine: a Steiner point at each bad triangle's centroid unless it
        # encroaches on a boundary segment, which is split instead (Ruppert's
        # rule); split as well the boundary segments that bad triangles lie on.
        centroids = uv[bad].mean(axis=1)
        near, encroached = _encroaching(points * s, segments, centroids * s)
        steiner = np.vstack([steiner, centroids[~near]])
        on_bad = np.zeros(len(uv), bool)
        on_bad[bad.ravel()] = True
        split = encroached | (on_bad[segments[:, 0]] & on_bad[segments[:, 1]])
        if split.any():
            mids = 0.5 * (points[segments[split, 0]] + points[segments[split, 1]])
            ids = len(points) + np.arange(len(mids))
            points = np.vstack([points, mids])
            segments = np.vstack([segments[~split],
                                  np.column_stack([segments[split, 0], ids]),
                                  np.column_stack([ids, segments[split, 1]])])
    used, faces = np.unique(faces, return_inverse=True)
    faces = faces.reshape(-1, 3)
    uv = uv[used]
    tf = entity.frame if transform is None else transform @ entity.frame
    xyz = tf.apply(entity.surface.points(uv[:, 0], uv[:, 1]))
    return EntityMesh(uv, xyz, faces)


def _encroaching(points: np.ndarray, segments: np.ndarray,
                 candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which ``candidates (k, 2)`` lie strictly inside the diametral circle of
    some segment, and which ``segments`` have one inside: a segment whose
    diametral circle is empty is an edge of every Delaunay triangulation."""
    near, encroached = np.zeros(len(candidates), bool), np.zeros(len(segments), bool)
    if not len(candidates) or not len(segments):
        return near, encroached
    a, b = points[segments[:, 0]], points[segments[:, 1]]
    mid, radius = 0.5 * (a + b), 0.5 * np.linalg.norm(b - a, axis=1)
    hits = cKDTree(candidates).query_ball_point(mid, radius * (1.0 - 1e-9))
    counts = np.fromiter(map(len, hits), int, len(hits))
    encroached = counts > 0
    if encroached.any():
        near[np.concatenate(hits[encroached]).astype(int)] = True
    return near, encroached


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles (a, b, c): > 0 when counter-clockwise."""
    return ((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
            - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))


def constrained_delaunay(points: np.ndarray, segments: np.ndarray,
                         name: str | None = None) -> np.ndarray:
    """Triangles ``(f, 3)`` (counter-clockwise) of the convex hull of ``points (m, 2)``
    having every segment ``(s, 2)`` as an edge, with no point added.

    scipy's Delaunay triangulation (Qhull) first; each segment it misses is
    then recovered by flipping the edges that cross it (Sloan 1993), which
    always succeeds in the plane. A point lying on a segment splits it; a
    segment that crosses another one cannot be an edge without a new point,
    and is left out (the caller's material test then decides its triangles).
    The result is Delaunay except next to the recovered segments.
    """
    try:
        tri = Delaunay(points)
    except QhullError as exc:
        raise GeometryError(f"cannot triangulate the parameter region ({exc})",
                            "region", name) from None
    T = tri.simplices.copy()
    cw = _orient(points[T[:, 0]], points[T[:, 1]], points[T[:, 2]]) < 0
    T[cw] = T[cw][:, [0, 2, 1]]
    n = len(points)
    edges = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    segs = np.sort(segments, axis=1)
    absent = ~np.isin(segs[:, 0] * n + segs[:, 1], edges[:, 0] * n + edges[:, 1])
    if not absent.any():
        return T
    missing = list(map(tuple, segs[absent].tolist()))
    if len(tri.coplanar):
        lost = set(tri.coplanar[:, 0].tolist()) & set(np.ravel(missing).tolist())
        if lost:
            raise GeometryError(f"boundary points {sorted(lost)[:5]} coincide with others "
                                "to round-off", "region", name)
    tris = T.tolist()
    owner = {(t[j], t[(j + 1) % 3]): k for k, t in enumerate(tris) for j in range(3)}
    constraints = set(map(tuple, segs.tolist()))
    work = deque(missing)
    while work:
        a, b = work.popleft()
        if (a, b) in owner or (b, a) in owner:
            continue
        pa, pb = points[a], points[b]
        E = np.array(list(owner), dtype=int)
        E = E[E[:, 0] < E[:, 1]]
        op, oq = _orient(pa, pb, points[E[:, 0]]), _orient(pa, pb, points[E[:, 1]])
        # A point on the segment (not an end) splits it in two.
        d = pb - pa
        span = 1e-12 * (d @ d)
        for v in (E[np.abs(op) <= span, 0], E[np.abs(oq) <= span, 1]):
            t = (points[v] - pa) @ d / (d @ d)
            on = v[(t > 1e-9) & (t < 1 - 1e-9) & (v != a) & (v != b)]
            if len(on):
                c = int(on[0])
                halves = [(min(a, c), max(a, c)), (min(c, b), max(c, b))]
                constraints.update(halves)
                work.extendleft(halves)
                break
        else:
            cross = (op * oq < 0) & (_orient(points[E[:, 0]], points[E[:, 1]], pa)
                                     * _orient(points[E[:, 0]], points[E[:, 1]], pb) < 0)
            crossing = list(map(tuple, E[cross].tolist()))
            if not constraints.intersection(crossing):
                _flip_out(points, tris, owner, (a, b), deque(crossing), name)
    return np.array(tris, dtype=T.dtype)


def _flip_out(points, tris, owner, seg, crossing: deque, name) -> None:
    """Flip the ``crossing`` edges of the triangulation ``tris``/``owner``
    (directed edge to triangle) until none crosses ``seg``."""
    a, b = seg
    pa, pb = points[a], points[b]
    budget = 50 * len(crossing) ** 2 + 100
    while crossing:
        budget -= 1
        if budget < 0:
            raise GeometryError(f"cannot recover boundary segment {seg}", "region", name)
        p, q = crossing.popleft()
        t1, t2 = owner[(p, q)], owner[(q, p)]
        r = next(v for v in tris[t1] if v != p and v != q)
        s = next(v for v in tris[t2] if v != p and v != q)
        P, Q, R, S = points[p], points[q], points[r], points[s]
        if _orient(R, P, S) <= 0 or _orient(S, Q, R) <= 0:
            crossing.append((p, q))            # not convex: its turn comes later
            continue
        tris[t1], tris[t2] = [r, p, s], [s, q, r]
        del owner[(p, q)], owner[(q, p)]
        owner.update({(r, p): t1, (p, s): t1, (s, r): t1,
                      (s, q): t2, (q, r): t2, (r, s): t2})
        if r not in seg and s not in seg and (
                _orient(pa, pb, R) * _orient(pa, pb, S) < 0
                and _orient(R, S, pa) * _orient(R, S, pb) < 0):
            crossing.append((r, s))


def _interior_grid(entity: Entity, holes, h: np.ndarray) -> np.ndarray:
    """Steiner points on a grid of spacing ``h`` (parameter units) inside the
    material, kept a quarter step away from the boundary."""
    u0, u1, v0, v1 = entity.rect
    nu = int(np.clip(np.ceil((u1 - u0) / h[0]), 1, 2000))
    nv = int(np.clip(np.ceil((v1 - v0) / h[1]), 1, 2000))
    if nu * nv > 2_000_000:
        raise GeometryError("tolerance too fine for this entity (over 2e6 grid points)",
                            "tolerance", entity.name)
    # Rows of points in the cells, every other row shifted by half a cell: a
    # flat direction (infinite spacing) still gets one row, and the
    # triangles are near-equilateral rather than halved squares (no four
    # points on a circle either, which Qhull is slow to resolve).
    iu, iv = np.meshgrid(np.arange(nu), np.arange(nv))
    gu = u0 + ((iu + 0.25 + 0.5 * (iv % 2)) / nu) * (u1 - u0)
    gv = v0 + ((iv + 0.5) / nv) * (v1 - v0)
    g = np.column_stack([gu.ravel(), gv.ravel()])
    keep = entity.material(g, holes).astype(bool)
    margin = 0.25 * min((u1 - u0) / nu, (v1 - v0) / nv)
    for ent in (entity, *holes):
        keep &= ent.effective_region.boundary_distance(ent.wrap(g)) > margin
    return g[keep]


def _keep_material(entity: Entity, holes, uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Indices of faces whose centroid is material of the entity (unwrapped rect)."""
    c = uv[faces].mean(axis=1)
    u0, u1, v0, v1 = entity.rect
    inrect = (c[:, 0] >= u0) & (c[:, 0] <= u1) & (c[:, 1] >= v0) & (c[:, 1] <= v1)
    idx = np.flatnonzero(inrect)
    return idx[entity.material(c[idx], holes, tol=0.0).astype(bool)]


def tessellate_solid(solid, tolerance: float, pose: Transform | None = None) -> trimesh.Trimesh:
    """A conforming, welded mesh of a solid in world coordinates.

    Entity meshes are made conforming along shared boundaries (boundary
    vertices within ``tolerance`` of another boundary edge are inserted in
    it), welded, cleared of degenerate faces and, when the result is
    watertight, oriented outward. Check ``mesh.is_watertight``: it is True
    exactly when the entities close up. The shells of a union
    (:meth:`entities.Solid.union`) are meshed each on its own and
    concatenated (they may overlap); a triangle-mesh shell
    (:mod:`entities.mesh`) is its own mesh, whatever the tolerance.
    """
    pose = solid.pose if pose is None else pose
    meshes = []
    for k, own in enumerate(solid.meshes):  # a union's shells are stitched each on its own
        if own is not None:   # a mesh shell is its own mesh at every tolerance
            meshes.append(trimesh.Trimesh(pose.apply(own.vertices), own.triangles,
                                          process=False))
            continue
        parts = [tessellate_entity(e, tolerance, solid.holes(e), pose) for e in solid.shells[k]]
        verts, faces = _stitch([p.vertices for p in parts], [p.faces for p in parts], tolerance)
        mesh = trimesh.Trimesh(verts, faces, process=False)
        if mesh.is_watertight:
            trimesh.repair.fix_normals(mesh)
        meshes.append(mesh)
    return meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)


def _boundary_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges used by one face only, as ``(e, 2)`` vertex pairs and their face."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    fid = np.tile(np.arange(len(faces)), 3)
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = cnt[inv.ravel()] == 1
    return e[once], fid[once]


def _stitch(vert_list, face_list, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert every boundary vertex lying on another boundary edge, then weld."""
    offsets = np.cumsum([0] + [len(v) for v in vert_list])
    V = np.vstack(vert_list)
    F = np.vstack([f + o for f, o in zip(face_list, offsets[:-1], strict=True)])
    scale = max(np.ptp(V, axis=0).max(), 1.0)
    snap = 1.05 * tolerance + 1e-9 * scale
    edges, efaces = _boundary_edges(F)
    bverts = np.unique(edges)
    tree = cKDTree(V[bverts])
    parent = np.arange(len(V))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    inserts: dict[int, list[tuple[int, int, float]]] = {}
    a, b = V[edges[:, 0]], V[edges[:, 1]]
    mid, half = 0.5 * (a + b), 0.5 * np.linalg.norm(b - a, axis=1)
    for k, cand in enumerate(tree.query_ball_point(mid, half + snap)):
        if not cand:
            continue
        ia, ib = edges[k]
        c = bverts[np.asarray(cand)]
        c = c[(c != ia) & (c != ib)]
        if not len(c):
            continue
        d = b[k] - a[k]
        L2 = d @ d
        if L2 <= (1e-12 * scale) ** 2:        # collapsed edge (pole, apex): welded below
            continue
        t = ((V[c] - a[k]) @ d) / L2
        dist = np.linalg.norm(V[c] - (a[k] + t[:, None] * d), axis=1)
        ok = (dist <= snap) & (t > -1e-12) & (t < 1 + 1e-12)
        for vi, ti in zip(c[ok], t[ok], strict=True):
            end = np.sqrt(L2)
            if ti * end <= snap:            # at the start vertex: weld, don't split
                parent[find(vi)] = find(ia)
            elif (1 - ti) * end <= snap:    # at the end vertex
                parent[find(vi)] = find(ib)
            else:
                inserts.setdefault(efaces[k], []).append((k, int(vi), float(ti)))
    new_faces = [F[np.setdiff1d(np.arange(len(F)), list(inserts))]]
    extra = []
    for f, items in inserts.items():
        tri = F[f]
        ring = []
        on_edges = {k for k, _, _ in items}
        for j in range(3):
            p, q = tri[j], tri[(j + 1) % 3]
            ring.append(p)
            for k in on_edges:
                if {edges[k][0], edges[k][1]} == {p, q}:
                    pts = sorted((ti if edges[k][0] == p else 1 - ti, vi)
                                 for kk, vi, ti in items if kk == k)
                    ring.extend(vi for _, vi in pts)
        ring = np.array(ring)
        if len(on_edges) == 1:
            # Fan from the vertex opposite the split edge.
            j0 = next(j for j in range(3)
                      if {tri[(j + 1) % 3], tri[(j + 2) % 3]} == set(edges[next(iter(on_edges))]))
            start = int(np.flatnonzero(ring == tri[j0])[0])
            ring = np.roll(ring, -start)
            new_faces.append(np.column_stack([np.full(len(ring) - 2, ring[0]),
                                              ring[1:-1], ring[2:]]))
        else:
            ci = len(V) + len(extra)
            extra.append(V[tri].mean(axis=0))
            new_faces.append(np.column_stack([np.full(len(ring), ci), ring,
                                              np.roll(ring, -1)]))
    if extra:
        V = np.vstack([V, extra])
        parent = np.concatenate([parent, np.arange(len(V) - len(parent)) + len(parent)])
    F = np.vstack(new_faces)
    # Weld coincident vertices (seams, poles, shared corners).
    pairs = cKDTree(V).query_pairs(1e-9 * scale, output_type="ndarray")
    for i, j in pairs:
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(len(V))])
    F = roots[F]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    used, inv = np.unique(F, return_inverse=True)
    return V[used], inv.reshape(-1, 3)
