"""Triangle meshes coming in: USD polygons triangulated, mesh files read.

A triangle mesh is a polyhedron, checked exactly as the geometry it is
(:func:`entities.mesh_solid`). This module turns what scenes and files
author into the triangles of such a solid, and describes each mesh solid's
shapes for the reports:

- :func:`triangulate` — a USD ``Mesh``'s ``faceVertexCounts`` /
  ``faceVertexIndices`` as triangles, validated (finite points, counts
  >= 3 summing to the indices, indices in range): convex polygons
  fan-triangulated, non-convex ones ear-clipped in their plane (a polygon
  is one planar face, never a fan folded over itself), ``leftHanded``
  winding flipped to the right-handed outward convention;
- :func:`read_mesh_file` — STL, OBJ, PLY, OFF, GLB/GLTF through trimesh
  (``process=False``: the solid welds exact duplicates itself; DAE needs
  the ``pycollada`` package);
- :func:`load_mesh` — a mesh file as a :class:`entities.Solid`
  (``cadlink.load_mesh``);
- :class:`MeshShape` — what a report says of one mesh shape (triangles,
  degenerate ones dropped, closed or why not, the physics approximation
  authored, self-intersections).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from cadlink.entities import SceneError, Solid, Transform, mesh_solid

__all__ = ["MESH_SUFFIXES", "MeshShape", "load_mesh", "read_mesh_file", "solid_triangles",
           "surface_text", "triangulate"]

#: Mesh file suffixes trimesh reads here (DAE only with ``pycollada`` installed).
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".dae")


# ---------------------------------------------------------------------------
# polygons -> triangles
# ---------------------------------------------------------------------------
def triangulate(points: np.ndarray, counts: np.ndarray, indices: np.ndarray,
                left_handed: bool = False, *, file: str | None = None,
                prim: str | None = None) -> np.ndarray:
    """The triangles ``(m, 3)`` (indices into ``points``) of a USD mesh's
    polygons, each polygon's triangles in its order, right-handed.

    Parameters
    ----------
    points : (n, 3) float
    counts : (f,) int
        ``faceVertexCounts``: vertices per polygon, each >= 3.
    indices : (sum(counts),) int
        ``faceVertexIndices``.
    left_handed : bool
        ``orientation = "leftHanded"``: the polygons wind clockwise seen from
        outside; their triangles are flipped.
    file, prim : str, optional
        Named in the errors.

    Raises
    ------
    SceneError
        Naming the attribute at fault: ``points`` (a non-finite point),
        ``faceVertexCounts`` (a count < 3, or counts not summing to the
        number of indices), ``faceVertexIndices`` (an index out of range, a
        polygon that is not simple).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if len(bad):
        raise SceneError(f"point {bad[0]} is not finite ({points[bad[0]].tolist()}); "
                         f"{len(bad)} non-finite point{'s' if len(bad) > 1 else ''}",
                         file, prim, "points")
    small = np.flatnonzero(counts < 3)
    if len(small):
        raise SceneError(f"face {small[0]} has {counts[small[0]]} vertices (a face needs "
                         "at least 3)", file, prim, "faceVertexCounts")
    if counts.sum() != len(indices):
        raise SceneError(f"the counts sum to {int(counts.sum())}, but there are "
                         f"{len(indices)} face vertex indices", file, prim, "faceVertexCounts")
    out_of_range = np.flatnonzero((indices < 0) | (indices >= len(points)))
    if len(out_of_range):
        k = out_of_range[0]
        raise SceneError(f"index {indices[k]} (entry {k}) is out of range of the "
                         f"{len(points)} points", file, prim, "faceVertexIndices")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    pieces: list[tuple[np.ndarray, np.ndarray]] = []       # (polygon ids, (p, c-2, 3))
    for c in np.unique(counts).tolist():                   # one pass per polygon size
        ids = np.flatnonzero(counts == c)
        poly = indices[starts[ids][:, None] + np.arange(c)]           # (p, c)
        if c == 3:
            pieces.append((ids, poly[:, None, :]))
            continue
        fan = np.stack([np.repeat(poly[:, :1], c - 2, axis=1), poly[:, 1:-1], poly[:, 2:]],
                       axis=2)                                          # (p, c-2, 3)
        concave = ~_convex(points[poly])
        for j in np.flatnonzero(concave).tolist():        # rare: non-convex polygons only
            local = _ear_clip(points[poly[j]])
            if local is None:
                raise SceneError(f"face {ids[j]} ({c} vertices) is not a simple polygon (its "
                                 "edges cross, or it folds over itself)", file, prim,
                                 "faceVertexIndices")
            fan[j] = poly[j][local]
        pieces.append((ids, fan))
    if not pieces:
        return np.zeros((0, 3), dtype=np.int64)
    tris = np.concatenate([f.reshape(-1, 3) for _, f in pieces]).astype(np.int64)
    poly_of = np.concatenate([np.repeat(ids, f.shape[1]) for ids, f in pieces])
    tris = tris[np.argsort(poly_of, kind="stable")]        # polygon order, fan order within
    return tris[:, [0, 2, 1]] if left_handed else tris


def _newell(P: np.ndarray) -> np.ndarray:
    """Newell's normals ``(p, 3)`` of polygons ``P`` (p, c, 3): twice the
    vector area, robust for non-planar and non-convex polygons."""
    Q = np.roll(P, -1, axis=1)
    return np.cross(P, Q).sum(axis=1)


def _convex(P: np.ndarray) -> np.ndarray:
    """Whether each polygon ``P`` (p, c, 3) is strictly convex: every corner
    turns the way of its normal (a collinear or reflex corner is not)."""
    n = _newell(P)
    e = np.roll(P, -1, axis=1) - P                         # edge i: P[i] -> P[i+1]
    turn = np.cross(np.roll(e, 1, axis=1), e)              # at corner i
    return (np.einsum("pcj,pj->pc", turn, n) > 0).all(axis=1)


def _ear_clip(P: np.ndarray) -> np.ndarray | None:
    """Triangles ``(c-2, 3)`` of local vertex indices of one simple polygon
    ``P`` (c, 3), ear by ear in its plane; None when no ear is left before
    the end (the polygon is not simple)."""
    n = _newell(P[None])[0]
    norm = np.linalg.norm(n)
    if not norm > 0:
        return None                                        # no area: no plane to clip in
    n = n / norm
    u = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    q = np.stack([P @ u, P @ v], axis=1)                   # counter-clockwise in (u, v)
    left = list(range(len(P)))
    out = []

    def side(a: int, b: int, x: np.ndarray) -> np.ndarray:
        """Twice the signed area of (q[a], q[b], x): > 0 when x is left of a -> b."""
        return ((q[b, 0] - q[a, 0]) * (x[..., 1] - q[a, 1])
                - (q[b, 1] - q[a, 1]) * (x[..., 0] - q[a, 0]))

    while len(left) > 3:
        for i in range(len(left)):
            a, b, c = left[i - 1], left[i], left[(i + 1) % len(left)]
            if not side(a, b, q[c]) > 0:
                continue                                   # reflex or straight corner
            x = q[[k for k in left if k not in (a, b, c)]]
            # a vertex inside or on the candidate ear blocks it, unless it
            # coincides with a corner (a polygon touching itself there)
            on = (side(a, b, x) >= 0) & (side(b, c, x) >= 0) & (side(c, a, x) >= 0)
            same = (x[:, None, :] == q[[a, b, c]][None]).all(axis=2).any(axis=1)
            if np.any(on & ~same):
                continue
            out.append((a, b, c))
            del left[i]
            break
        else:
            return None
    out.append(tuple(left))
    tris = np.array(out, dtype=np.int64)
    # a simple polygon is tiled by its ears: their areas sum to its own
    # (the ears of a polygon whose edges cross overlap or leave gaps)
    area = 0.5 * abs(_shoelace(q))
    e1, e2 = q[tris[:, 1]] - q[tris[:, 0]], q[tris[:, 2]] - q[tris[:, 0]]
    ears = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    if not abs(ears.sum() - area) <= 1e-9 * max(area, np.ptp(q, axis=0).max() ** 2):
        return None
    return tris


def _shoelace(q: np.ndarray) -> float:
    """Twice the signed area of a 2D polygon ``q`` (c, 2)."""
    r = np.roll(q, -1, axis=0)
    return float((q[:, 0] * r[:, 1] - q[:, 1] * r[:, 0]).sum())


# ---------------------------------------------------------------------------
# mesh files
# ---------------------------------------------------------------------------
def read_mesh_file(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """A mesh file's vertices ``(n, 3)`` and triangles ``(m, 3)``, as
    authored (trimesh ``process=False``: no merging, no repair; a scene of
    several meshes, GLB/GLTF, concatenated with its node transforms).

    Raises
    ------
    SceneError
        Naming the file: missing, of an unknown format, unreadable, or with
        no triangle.
    """
    file = os.fspath(path)
    if not os.path.isfile(file):
        raise SceneError("no such mesh file", file)
    suffix = Path(file).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise SceneError(f"not a mesh file cadlink reads (suffix {suffix or 'none'!r}; "
                         f"expected one of {list(MESH_SUFFIXES)})", file)
    try:
        mesh = trimesh.load(file, force="mesh", process=False)
    except Exception as exc:   # trimesh's loaders raise anything
        text = " ".join(str(exc).split()) or type(exc).__name__
        extra = (" (DAE files need the pycollada package: pip install \"cadlink[dae]\")"
                 if suffix == ".dae" else "")
        raise SceneError(f"cannot read the mesh file{extra}: {text}", file) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneError("the mesh file has no triangles", file)
    V = np.asarray(mesh.vertices, dtype=float)
    F = np.asarray(mesh.faces, dtype=np.int64)
    if not np.isfinite(V).all():
        raise SceneError("the mesh file has non-finite vertices", file)
    return V, F


def load_mesh(path: str | os.PathLike, name: str | None = None,
              pose: Transform | None = None) -> Solid:
    """A mesh file as a mesh solid (:func:`entities.mesh_solid`): closed
    when the mesh is watertight, edge-manifold and consistently oriented,
    else a surface solid (no containment). ``name`` defaults to the file's
    path; the vertices are taken in the file's own units."""
    file = os.fspath(path)
    V, F = read_mesh_file(file)
    return mesh_solid(file if name is None else name, V, F, pose)


# ---------------------------------------------------------------------------
# what reports say of mesh shapes
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MeshShape:
    """One mesh shape of a solid, as reports give it (``meshes`` in
    docs/report.md).

    Attributes
    ----------
    solid : str
        The solid (rigid body or the shape itself) it belongs to.
    shape : str
        The prim: the collision ``Mesh``, or the solid prim with
        ``cadlink:meshFile``.
    source : str
        ``"prim"`` (a USD Mesh) or ``"file"`` (``cadlink:meshFile``).
    file : str or None
        The mesh file, resolved.
    polygons : int
        Faces as authored (polygons of a Mesh, triangles of a file).
    triangles : int
        Triangles checked (degenerate ones dropped).
    dropped : int
        Degenerate triangles dropped.
    closed : bool
        Encloses a volume (watertight, edge-manifold, consistently
        oriented): checked as a solid, containment included; else checked
        as a surface.
    problem : str or None
        Why it is not closed ("3 open edges").
    approximation : str or None
        ``physics:approximation`` of ``PhysicsMeshCollisionAPI`` (what a
        physics engine would use instead: ``convexHull``, ...); None when
        not authored. cadlink checks the triangles as authored.
    self_intersections : int or None
        Pairs of triangles that cross each other; None when not computed.
    """

    solid: str
    shape: str
    source: str
    file: str | None
    polygons: int
    triangles: int
    dropped: int
    closed: bool
    problem: str | None
    approximation: str | None = None
    self_intersections: int | None = None

    @property
    def checked_as(self) -> str:
        """``"solid"`` for a closed mesh, else ``"surface"``."""
        return "solid" if self.closed else "surface"

    def as_dict(self) -> dict:
        """The report's record (every attribute and ``checked_as``)."""
        return {**asdict(self), "checked_as": self.checked_as}


def surface_text(shape: MeshShape) -> str:
    """One line on a mesh shape for the CLI summaries ("checked as a
    surface: 3 open edges — no containment")."""
    how = ("checked as a solid" if shape.closed else
           f"checked as a surface: {shape.problem or 'not closed'} — no containment")
    bits = [f"{shape.triangles} triangles"]
    if shape.dropped:
        bits.append(f"{shape.dropped} degenerate dropped")
    if shape.self_intersections:
        bits.append(f"{shape.self_intersections} self-intersecting triangle pairs")
    if shape.approximation not in (None, "none"):
        bits.append(f"physics:approximation {shape.approximation}")
    src = f" ({shape.file})" if shape.file else ""
    return f"{shape.shape}{src}: {', '.join(bits)}; {how}"


def solid_triangles(solid: Solid) -> tuple[np.ndarray, np.ndarray]:
    """A mesh solid's own triangles in its frame: the vertices ``(n, 3)``
    and triangles ``(m, 3)`` of its shells' meshes, concatenated (what
    crossval compares and layers draw for it: no re-tessellation).

    Raises
    ------
    ValueError
        When a shell of the solid is not a mesh (:attr:`Solid.mesh_only`).
    """
    if not solid.mesh_only:
        raise ValueError(f"{solid.name}: not every shell is a mesh")
    meshes = solid.meshes
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    return (np.vstack([m.vertices for m in meshes]),
            np.vstack([m.triangles + o for m, o in zip(meshes, offsets[:-1], strict=True)]))
