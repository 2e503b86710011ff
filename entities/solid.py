"""Solids: named sets of entities that envelop a rigid body, with a pose."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import partial
from itertools import pairwise

import numpy as np

from .convex import ConvexSupport, PlacedSupport, VertexSupport
from .entity import Entity
from .errors import GeometryError
from .hull import Hull, PosedHull, hull_of, hull_of_points
from .mesh import TriangleMesh
from .tessellate import tessellate_solid
from .transform import Transform

__all__ = ["Solid"]


@dataclass(frozen=True)
class _Parts:
    """A solid's entities, their shells (positive entities of each) and
    shell sizes, and the negative entities cut in each host (by its id)."""

    entities: tuple[Entity, ...]
    shells: tuple[tuple[Entity, ...], ...]
    counts: tuple[int, ...]
    holes: dict[int, tuple[Entity, ...]]


def _parts(name: str, entities: tuple[Entity, ...], shells: Sequence[int] | None) -> _Parts:
    counts = [len(entities)] if shells is None else [int(n) for n in shells]
    if sum(counts) != len(entities) or min(counts, default=0) < 1:
        raise GeometryError(f"shells {counts} do not partition the {len(entities)} "
                            f"entities of solid {name!r}", "shells")
    if not entities:
        raise GeometryError(f"solid {name!r} has no entities", "entities")
    ends = np.cumsum([0, *counts])
    shell_tuple = tuple(tuple(e for e in entities[a:b] if not e.is_negative)
                        for a, b in pairwise(ends))
    ids = {id(e) for e in entities}
    holes: dict[int, list[Entity]] = {}
    for e in entities:
        if e.is_negative:
            if id(e.host) not in ids:
                raise GeometryError(f"host {e.host.name!r} is not an entity of solid {name!r}",
                                    "host", e.name)
            holes.setdefault(id(e.host), []).append(e)
    return _Parts(entities, shell_tuple, tuple(counts), {k: tuple(v) for k, v in holes.items()})


def _mesh_faces(name: str, mesh: TriangleMesh) -> Solid:
    """The solid of a mesh's planar faces (what a mesh solid builds)."""
    return Solid(name, mesh.entities(name), closed=mesh.closed)


def _eager_union(cls, name: str, parts: Sequence[tuple[Solid, Transform]],
                 pose: Transform | None = None) -> Solid:
    """:meth:`Solid.union` with every part's entities placed now."""
    entities: list[Entity] = []
    counts: list[int] = []
    for part, frame in parts:
        placed: dict[int, Entity] = {}
        for e in sorted(part.entities, key=lambda e: e.is_negative):  # hosts first
            placed[id(e)] = e.placed(frame, placed.get(id(e.host)))
        entities.extend(placed[id(e)] for e in part.entities)
        counts.extend(part._parts().counts)
    return cls(name, entities, pose, closed=all(p.closed for p, _ in parts),
               convex=_union_convex(parts), shells=counts)


def _union_convex(parts: Sequence[tuple[Solid, Transform]]) -> ConvexSupport | None:
    """A single convex part's support mapping, placed (a union of several
    parts is not known to be convex)."""
    if len(parts) != 1 or parts[0][0].convex is None:
        return None
    frame = parts[0][1]
    return PlacedSupport(parts[0][0].convex, frame.matrix3, frame.translation)


class Solid:
    """A rigid body enveloped by positive entities and their negative ones.

    Parameters
    ----------
    name : str
        Prim path or label.
    entities : iterable of Entity
        Every negative entity's host must be among them.
    pose : Transform, optional
        World pose (solid frame -> world); identity when omitted.
    closed : bool
        Whether the entities close up into a shell (the contract's
        ``cadlink:closed``); only closed solids enclose a volume.
    convex : ConvexSupport, optional
        The support mapping of the solid (solid frame) when it is known to
        be convex; the detector then decides it by GJK first.
    shells : sequence of int, optional
        The number of entities of each closed shell, in entity order, for a
        rigid body made of several shapes (:meth:`union`): the solid is the
        union of the shells (a point is inside when it is inside any one);
        one shell of every entity when omitted.
    """

    def __init__(self, name: str, entities: Iterable[Entity], pose: Transform | None = None,
                 closed: bool = True, convex: ConvexSupport | None = None,
                 shells: Sequence[int] | None = None):
        self.name = name
        self.convex = convex
        self.pose = Transform.identity() if pose is None else pose
        self.closed = bool(closed)
        # shared by every posed copy (entities, hull), and this copy's pose only
        parts = _parts(name, tuple(entities), shells)
        self._cache: dict = {"parts": parts, "meshes": (None,) * len(parts.counts)}
        self._at_pose: dict = {}

    @classmethod
    def deferred(cls, name: str, build: Callable[[], Solid], convex: ConvexSupport | None,
                 hull: Hull, pose: Transform | None = None, closed: bool = True,
                 meshes: tuple[TriangleMesh | None, ...] = (None,)) -> Solid:
        """A solid whose entities ``build()`` makes (a solid of them in the
        same frame) when they are first used, given its ``hull`` (that of
        those entities) and the mesh of each shell: the hull, boxes, GJK and
        the mesh algorithms need no entities, so a scene of many primitives
        or of large meshes builds them only where generic code asks."""
        solid = object.__new__(cls)
        solid.name, solid.convex, solid.closed = name, convex, bool(closed)
        solid.pose = Transform.identity() if pose is None else pose
        solid._cache = {"build": build, "hull": hull, "meshes": tuple(meshes)}
        solid._at_pose = {}
        return solid

    @classmethod
    def of_mesh(cls, name: str, mesh: TriangleMesh, pose: Transform | None = None) -> Solid:
        """The solid of one triangle mesh (solid frame): closed when the mesh
        is, its entities the mesh's planar faces (built on first use), a
        convex mesh decided by GJK on its vertices."""
        convex = VertexSupport(mesh.support_points) if mesh.convex else None
        return cls.deferred(name, partial(_mesh_faces, name, mesh), convex,
                            hull_of_points(mesh.vertices), pose, mesh.closed, (mesh,))

    @property
    def meshes(self) -> tuple[TriangleMesh | None, ...]:
        """The triangle mesh each shell is made of (solid frame), None for a
        shell of analytic entities (known without building entities)."""
        return self._cache["meshes"]

    @property
    def mesh_only(self) -> bool:
        """Whether every shell is a triangle mesh."""
        return all(m is not None for m in self.meshes)

    @property
    def analytic_positives(self) -> tuple[Entity, ...]:
        """The positive entities of the shells that are not meshes (none,
        and nothing built, for a mesh-only solid)."""
        if self.mesh_only:
            return ()
        return tuple(e for shell, m in zip(self.shells, self.meshes, strict=True) if m is None
                     for e in shell)

    def _mesh_box(self, meshes, pose: Transform) -> tuple[np.ndarray, np.ndarray]:
        """The exact world box of some of the solid's meshes (their convex
        hulls' vertices) at a pose."""
        P = pose.apply(np.vstack([m.support_points for m in meshes]))
        return P.min(axis=0), P.max(axis=0)

    def _parts(self) -> _Parts:
        parts = self._cache.get("parts")
        if parts is None:
            parts = self._cache["parts"] = self._cache.pop("build")()._parts()
        return parts

    @property
    def entities(self) -> tuple[Entity, ...]:
        """Every entity, positive and negative."""
        return self._parts().entities

    @property
    def shells(self) -> tuple[tuple[Entity, ...], ...]:
        """The positive entities of each shell (one shell unless a union)."""
        return self._parts().shells

    @classmethod
    def union(cls, name: str, parts: Sequence[tuple[Solid, Transform]],
              pose: Transform | None = None) -> Solid:
        """One rigid body of several shapes (the collision shapes of a
        UsdPhysics rigid body): each part's entities placed by its frame (part
        frame -> body frame), each part one shell. The union is closed when
        every part is; a single convex part keeps its support mapping."""
        if not parts:
            raise GeometryError(f"solid {name!r} has no shapes", "entities")
        meshes = tuple(None if m is None else m.placed(frame)
                       for part, frame in parts for m in part.meshes)
        if all(m is not None for m in meshes):
            # meshes only: the faces are built on first use, as for one mesh
            return cls.deferred(name, partial(_eager_union, cls, name, parts), _union_convex(parts),
                                hull_of_points(np.vstack([m.vertices for m in meshes])), pose,
                                all(p.closed for p, _ in parts), meshes)
        solid = _eager_union(cls, name, parts, pose)
        solid._cache["meshes"] = meshes
        return solid

    def shell_bounds(self, shell: int, pose: Transform | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned box of one shell's entities (the solid's box
        when it has one shell)."""
        pose = self.pose if pose is None else pose
        if self.meshes[shell] is not None:
            return self._mesh_box([self.meshes[shell]], pose)
        if len(self.shells) == 1:
            return self.bounds(pose)
        boxes = [e.bounds(pose) for e in self.shells[shell]]
        return (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))

    @property
    def hull(self) -> Hull:
        """A k-DOP containing the positive entities, in the solid frame (built
        once for the solid and all its posed copies)."""
        if "hull" not in self._cache:
            meshes = [m for m in self.meshes if m is not None]
            hull = hull_of(self.analytic_positives) if len(meshes) < len(self.meshes) else None
            if meshes:   # the mesh shells' 26-DOP, widened to the analytic shells'
                points = [m.support_points for m in meshes] + ([] if hull is None else
                                                               [hull.vertices])
                hull = hull_of_points(np.vstack(points))
            self._cache["hull"] = hull
        return self._cache["hull"]

    @property
    def size(self) -> float:
        """The solid's own size: the largest edge of its box in its own frame
        (pose-independent; what relative tolerances are scaled by)."""
        if "size" not in self._cache:
            lo, hi = self.bounds(Transform())
            self._cache["size"] = float(np.max(hi - lo))
        return self._cache["size"]

    @property
    def positives(self) -> tuple[Entity, ...]:
        """The positive entities (the skin)."""
        return tuple(e for e in self.entities if not e.is_negative)

    @property
    def negatives(self) -> tuple[Entity, ...]:
        """The negative entities (holes and windows)."""
        return tuple(e for e in self.entities if e.is_negative)

    def holes(self, entity: Entity) -> tuple[Entity, ...]:
        """The negative entities cut in ``entity``."""
        return self._parts().holes.get(id(entity), ())

    def posed(self, pose: Transform) -> Solid:
        """The same solid at another world pose (entities are shared)."""
        other = object.__new__(Solid)
        other.__dict__.update(self.__dict__)
        other.pose = pose
        other._at_pose = {}
        return other

    def world_hull(self) -> PosedHull:
        """The :attr:`hull` at the solid's pose (computed once per posed copy)."""
        if "hull" not in self._at_pose:
            self._at_pose["hull"] = self.hull.posed(self.pose)
        return self._at_pose["hull"]

    def entity_hulls(self) -> tuple[PosedHull, ...]:
        """The hulls of the :attr:`positives` at the solid's pose, in their
        order (computed once per posed copy)."""
        if "entities" not in self._at_pose:
            self._at_pose["entities"] = tuple(e.hull.posed(self.pose) for e in self.positives)
        return self._at_pose["entities"]

    def entity_hull_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          np.ndarray]:
        """:meth:`entity_hulls` stacked, for batched gaps: directions ``(k,
        3)`` and offsets ``(k,)`` of every hull, the first row of each hull
        ``(n + 1,)``, vertices ``(m, 3)`` and the first vertex of each hull
        ``(n + 1,)`` (the same arithmetic as :meth:`Hull.posed`; once per
        posed copy, the solid-frame stack once per solid)."""
        if "entity_arrays" not in self._at_pose:
            if "hull_stack" not in self._cache:
                hulls = [e.hull for e in self.positives]
                first = [np.cumsum([0] + [len(getattr(h, k)) for h in hulls])
                         for k in ("directions", "vertices")]
                self._cache["hull_stack"] = (
                    np.concatenate([h.directions for h in hulls] + [np.zeros((0, 3))]),
                    np.concatenate([h.offsets for h in hulls] + [np.zeros(0)]), first[0],
                    np.concatenate([h.vertices for h in hulls] + [np.zeros((0, 3))]), first[1])
            D, h, ds, V, vs = self._cache["hull_stack"]
            R, t = self.pose.matrix3, self.pose.translation
            Dw = D @ R.T
            self._at_pose["entity_arrays"] = (Dw, h + Dw @ t, ds, V @ R.T + t, vs)
        return self._at_pose["entity_arrays"]

    def bounds(self, pose: Transform | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned box ``(lo, hi)`` of the positive entities."""
        pose = self.pose if pose is None else pose
        if self.convex is not None:
            # exact and cheaper: the support points along the world axes
            R, t, cvx = pose.matrix3, pose.translation, self.convex
            hi = cvx.extents(R) + t
            if cvx.symmetric:
                return 2.0 * pose.apply(cvx.centre) - hi, hi
            return t - cvx.extents(-R), hi
        meshes = [m for m in self.meshes if m is not None]
        boxes = [e.bounds(pose) for e in self.analytic_positives]
        if meshes:
            boxes.append(self._mesh_box(meshes, pose))
        return (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))

    def tessellate(self, tolerance: float, pose: Transform | None = None):
        """A trimesh of the solid at chordal ``tolerance`` in world coordinates
        (see :func:`entities.tessellate.tessellate_solid`)."""
        return tessellate_solid(self, tolerance, pose)

    def __repr__(self) -> str:
        if self.mesh_only:
            n = sum(len(m.triangles) for m in self.meshes)
            return f"Solid({self.name!r}, a mesh of {n:,} triangles)"
        return (f"Solid({self.name!r}, {len(self.positives)} positive, "
                f"{len(self.negatives)} negative entities)")
