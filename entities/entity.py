"""Entities: a surface restricted to a region, positive or negative.

A *positive* entity is part of a solid's skin. A *negative* entity is a
hole or window cut in a positive one (its *host*): it lies on the host's
surface, in the host's frame, and only adds a region. On a point of an
entity, material is present where the paper's combined indicator is 1:
inside the entity's region and outside the regions of all its holes
(Eq. 11–14, :func:`entities.regions.combined_indicator`).
"""

from __future__ import annotations

from enum import StrEnum
from functools import cached_property

import numpy as np

from .errors import GeometryError, entity_context
from .hull import Hull, hull_of
from .regions import Region, combined_indicator
from .surface import Surface, SurfaceEval, as_rects
from .tolerance import TOL
from .transform import Transform

__all__ = ["Entity", "Sign"]


class Sign(StrEnum):
    """Whether an entity adds skin (positive) or cuts it (negative)."""

    POSITIVE = "positive"
    NEGATIVE = "negative"


def _sign(value) -> Sign:
    try:
        return Sign(value)
    except ValueError:
        raise GeometryError(f"must be 'positive' or 'negative' (got {value!r})", "sign") from None


class Entity:
    """A surface restricted to a region of its (u, v) plane.

    Parameters
    ----------
    surface : Surface
        The surface, in the entity's frame. A negative entity may omit it
        (it uses its host's); if given it must equal the host's.
    region : Region, optional
        Ranges and/or loops. Directions with neither take the surface's
        default range; a direction with no default (the plane's u and v, a
        cylinder's v) must be bounded by a range or by loops.
    sign : "positive" or "negative"
    host : Entity, optional
        Required for negative entities: the positive entity they cut.
    name : str, optional
        Prim path or label, used in every error and report.
    frame : Transform, optional
        Placement of the entity frame in its solid (a negative entity
        uses its host's).

    Attributes
    ----------
    rect : (4,) ndarray
        ``[u0, u1, v0, v1]``, the bounding rectangle of the region; all
        bounds and solvers work inside it.
    kind : str
        ``"I"`` (ranges only) or ``"II"`` (loops), the paper's entity types.
    """

    def __init__(
        self,
        surface: Surface | None = None,
        region: Region | None = None,
        *,
        sign: str | Sign = Sign.POSITIVE,
        host: Entity | None = None,
        name: str | None = None,
        frame: Transform | None = None,
    ):
        self.name = name
        with entity_context(name):
            self.sign = _sign(sign)
            if self.sign is Sign.NEGATIVE:
                surface, frame = self._check_host(host, surface, frame)
            elif host is not None:
                raise GeometryError("only negative entities have a host", "host")
            if not isinstance(surface, Surface):
                raise GeometryError(f"must be a Surface (got {type(surface).__name__})",
                                    "surface")
            self.surface = surface
            self.host = host
            self.frame = Transform() if frame is None else frame
            self.region = Region() if region is None else region
            self.rect = self._resolve_rect()
            surface.check_rect(self.rect)
            #: The region actually tested (see :meth:`_containment_region`).
            self.effective_region = self._containment_region()

    # construction helpers ------------------------------------------------------
    @staticmethod
    def _check_host(host, surface, frame):
        if host is None:
            raise GeometryError("a negative entity needs a host (rel cadlink:host)", "host")
        if not isinstance(host, Entity) or host.sign is not Sign.POSITIVE:
            raise GeometryError("the host of a negative entity must be a positive entity",
                                "host")
        if surface is not None and surface is not host.surface and surface != host.surface:
            raise GeometryError(
                f"a negative entity must lie on its host's surface ({host.surface!r}, "
                f"host {host.name!r}); got {surface!r}", "host")
        if frame is not None and not frame.isclose(host.frame):
            raise GeometryError("a negative entity uses its host's frame", "host")
        return host.surface, host.frame

    def _resolve_rect(self) -> np.ndarray:
        reg, srf = self.region, self.surface
        box = np.array(reg.bbox(), dtype=float)
        if self.sign is Sign.NEGATIVE and not reg.has_loops and reg.u_range is None \
                and reg.v_range is None:
            raise GeometryError("a negative entity needs loops or ranges", "loops:points")
        defaults = (srf.default_u_range, srf.default_v_range)
        for axis, name in ((0, "uRange"), (1, "vRange")):
            lo, hi = box[2 * axis: 2 * axis + 2]
            if np.isfinite(lo) and np.isfinite(hi):
                continue
            if defaults[axis] is None:
                raise GeometryError(
                    f"the {srf.kind} is unbounded in {'uv'[axis]}: give {name} or loops", name)
            dlo, dhi = defaults[axis]
            box[2 * axis] = max(lo, dlo)
            box[2 * axis + 1] = min(hi, dhi)
            if box[2 * axis] >= box[2 * axis + 1]:
                raise GeometryError(f"region lies outside the default range {defaults[axis]}",
                                    name)
        return box

    def _containment_region(self) -> Region:
        """The region actually tested: ranges of the rect, loops as given.

        Along a periodic direction a range covering a whole period is not a
        boundary (the seam is interior), so it is dropped from the test.
        """
        r, reg = self.rect, self.region
        ranges = []
        for axis, given in ((0, reg.u_range), (1, reg.v_range)):
            period = self.surface.periods[axis]
            lo, hi = r[2 * axis], r[2 * axis + 1]
            full = period is not None and hi - lo >= period * (1 - 1e-12)
            # Loops bound a direction no range was given for; the loops'
            # bounding box is no boundary of the region.
            implied = given is None and reg.has_loops
            ranges.append(None if full or implied else (lo, hi))
        return Region(ranges[0], ranges[1], reg.loops)

    # properties -------------------------------------------------------------------
    @property
    def kind(self) -> str:
        """``"II"`` when the region has loops (planar faces), else ``"I"``."""
        return "II" if self.region.has_loops else "I"

    @property
    def is_negative(self) -> bool:
        """True for holes and windows."""
        return self.sign is Sign.NEGATIVE

    # evaluation ---------------------------------------------------------------------
    def evaluate(self, u, v, order: int = 1, transform: Transform | None = None) -> SurfaceEval:
        """Points and derivatives in the solid frame (or through ``transform``,
        typically the solid's world pose)."""
        ev = self.surface.evaluate(u, v, order)
        return ev.map(self._to(transform))

    def points(self, u, v, transform: Transform | None = None) -> np.ndarray:
        """Points ``(..., 3)`` in the solid frame (or through ``transform``)."""
        return self._to(transform).apply(self.surface.points(u, v))

    def normals(self, u, v, transform: Transform | None = None) -> np.ndarray:
        """Unit normals ``(..., 3)`` in the solid frame (or through ``transform``)."""
        return self._to(transform).apply_vector(self.surface.normals(u, v))

    def _to(self, transform: Transform | None) -> Transform:
        return self.frame if transform is None else transform @ self.frame

    # regions --------------------------------------------------------------------------
    def wrap(self, uv) -> np.ndarray:
        """Parameters ``(n, 2)`` moved by whole periods to start at the rect's
        lower corner (periodic directions only)."""
        uv = np.array(uv, dtype=float, copy=True).reshape(-1, 2)
        for axis in (0, 1):
            period = self.surface.periods[axis]
            if period is not None:
                lo = self.rect[2 * axis]
                uv[:, axis] = lo + np.mod(uv[:, axis] - lo, period)
        return uv

    def contains(self, uv, boundary: str | None = None, tol: float = TOL.param) -> np.ndarray:
        """Whether parameter points ``(n, 2)`` lie in the entity's region.

        Periodic parameters are taken modulo their period. ``boundary``
        defaults to ``"closed"`` for positive entities and ``"open"`` for
        negative ones, so that every boundary counts as material (see
        :mod:`entities.regions`).
        """
        if boundary is None:
            boundary = "open" if self.is_negative else "closed"
        uv = self.wrap(uv)
        inside = self.effective_region.contains(uv, boundary=boundary, tol=tol)
        # A point just below the lower seam wraps to just below the upper end:
        # test that image one period down as well.
        for axis in (0, 1):
            period = self.surface.periods[axis]
            if period is not None and self.effective_region.bbox()[2 * axis] > -np.inf:
                shifted = uv.copy()
                shifted[:, axis] -= period
                near = shifted[:, axis] >= self.rect[2 * axis] - 2 * tol
                if near.any():
                    inside[near] |= self.effective_region.contains(shifted[near], boundary, tol)
        return inside

    def indicator(self, uv, tol: float = TOL.param) -> np.ndarray:
        """The paper's ζ: 1 where ``uv`` is in the region, else 0 (ints)."""
        return self.contains(uv, tol=tol).astype(np.int8)

    def material(self, uv, holes=(), tol: float = TOL.param) -> np.ndarray:
        """Combined indicator Π on this (positive) entity with its ``holes``."""
        return combined_indicator([self.indicator(uv, tol)],
                                  [h.indicator(uv, tol) for h in holes])

    # bounds -------------------------------------------------------------------------
    def bounds(self, transform: Transform | None = None, rects=None):
        """Axis-aligned boxes guaranteed to contain the trimmed surface.

        Parameters
        ----------
        transform : Transform, optional
            Pose of the solid; boxes are in its parent (world) frame.
        rects : (n, 4) array_like, optional
            Parameter sub-rectangles; default the entity's own rect.

        Returns
        -------
        lo, hi : (3,) ndarrays for the whole entity, (n, 3) for ``rects``.
        """
        single = rects is None
        r = self.rect[None, :] if single else as_rects(rects)
        lo, hi = self.surface.box(r, self._to(transform))
        return (lo[0], hi[0]) if single else (lo, hi)

    def placed(self, frame: Transform, host: Entity | None = None) -> Entity:
        """The same entity with its frame moved by ``frame`` (a shape placed
        in a compound solid, :meth:`entities.Solid.union`); a negative entity
        takes ``host``, its host's placed copy."""
        if self.is_negative and host is None:
            raise GeometryError("a placed negative entity needs its placed host", "host")
        other = object.__new__(Entity)
        other.__dict__.update({k: v for k, v in self.__dict__.items() if k != "hull"})
        other.frame = frame @ self.frame
        other.host = host if self.is_negative else None
        return other

    @cached_property
    def hull(self) -> Hull:
        """A k-DOP containing the entity's rect, in the solid frame (built once;
        see :mod:`entities.hull`)."""
        return hull_of([self])

    def __repr__(self) -> str:
        neg = ", negative" if self.is_negative else ""
        return f"Entity({self.name!r}, {self.surface!r}, type {self.kind}{neg})"
