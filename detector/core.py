"""Shared types of the detector: requests, results and the query context.

The public queries (:mod:`detector.queries`) take a request and answer with
a result, as coal's ``CollisionRequest``/``CollisionResult`` and
``DistanceRequest``/``DistanceResult`` do:

- :class:`CollisionRequest` (tolerance, resolution, curves, first_only,
  margin) -> :class:`CollisionResult` per pair of solids;
- :class:`DistanceRequest` (threshold, rel, witness, tolerance) ->
  :class:`DistanceResult`, a certified interval ``[lower, upper]`` on the
  distance together with the threshold it was asked to decide (a safety
  margin, a motion bound, or None for the exact value).

Internally a request is resolved into a :class:`Context` (its relative
tolerance scaled to the size of the solids): every pair algorithm takes two
posed entities (with the negative entities cut in each) and a Context, and
returns an :class:`EntityPairResult`. Results carry world-space witness
points and intersection polylines so that reports and annotated layers can
show *where* two solids interfere.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from cadlink.entities import TOL, Entity, GeometryError, Solid, Tolerance, Transform

__all__ = ["CollisionRequest", "CollisionResult", "Context", "DistanceRequest",
           "DistanceResult", "EntityPairResult", "PosedEntity"]


def _number(value, name: str) -> float:
    """A request's setting as a float: a real number (not a bool, not a
    string), else GeometryError naming the setting."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise GeometryError(f"must be a number (got {value!r})", name)
    return float(value)


def _absolute(tolerance_abs: float | None) -> float | None:
    """The absolute geometric tolerance of a request, or None (relative)."""
    if tolerance_abs is None:
        return None
    x = _number(tolerance_abs, "tolerance_abs")
    if not np.isfinite(x) or x <= 0:
        raise GeometryError(f"must be a finite number > 0 (got {tolerance_abs})",
                            "tolerance_abs")
    return x


def _relative(tolerance: float | None) -> float:
    """The relative geometric tolerance of a request (default ``TOL.geometric``)."""
    rel = TOL.geometric if tolerance is None else _number(tolerance, "tolerance")
    if not np.isfinite(rel) or not 0 < rel < 1:
        raise GeometryError(f"must be a finite number in (0, 1) (got {tolerance})", "tolerance")
    return rel


@dataclass(frozen=True)
class CollisionRequest:
    """What a collision query is asked (the settings of :func:`check_solids`,
    :func:`check_scene`, ``cadlink check`` and ``cadlink plan``).

    Attributes
    ----------
    tolerance : float or None
        Relative geometric tolerance (default 1e-9): the geometric tolerance
        of a pair is it times the larger of the two solids' own sizes
        (:attr:`entities.Solid.size`); surfaces closer than that touch.
    tolerance_abs : float or None
        An absolute geometric tolerance (stage units) for every pair instead.
    resolution : float
        Parameter-space size of the smallest sub-patch the subdivision
        search examines, relative to each entity's rectangle (the guarantee
        of the README).
    curves : bool
        Trace intersection polylines (reports) instead of stopping at the
        first witness point of each entity pair.
    first_only : bool
        Stop at the first interfering entity pair (a verdict only).
    margin : float or None
        Safety margin in stage units: pairs are culled only when farther
        apart than it, and each pair decided gets a :class:`DistanceResult`
        deciding whether it is closer than the margin (``near``).
    """

    tolerance: float | None = None
    resolution: float = 2.0**-14
    curves: bool = True
    first_only: bool = False
    margin: float | None = None
    tolerance_abs: float | None = None

    def __post_init__(self):
        _relative(self.tolerance)
        _absolute(self.tolerance_abs)
        if self.margin is not None and not (np.isfinite(_number(self.margin, "margin"))
                                            and self.margin > 0):
            raise GeometryError(f"must be a finite number > 0 (got {self.margin})", "margin")
        if not 0 < _number(self.resolution, "resolution") <= 1:
            raise GeometryError(f"must be in (0, 1] (got {self.resolution})", "resolution")

    @property
    def relative(self) -> float:
        """The relative geometric tolerance (the default filled in)."""
        return _relative(self.tolerance)

    def context(self, scale: float) -> Context:
        """The settings for solids of sizes up to ``scale`` (stage units):
        ``tol`` scaled by ``scale`` bounds every pair's tolerance (broad
        phases pad by it), and :meth:`Context.pair` gives each pair its own."""
        return _context(self.relative, self.tolerance_abs, scale, resolution=self.resolution,
                        curves=self.curves)


@dataclass(frozen=True)
class DistanceRequest:
    """What a distance query is asked (:func:`detector.queries.distance`).

    Attributes
    ----------
    threshold : float or None
        None: the exact distance, certified to ``rel`` of the size. A number
        (a safety margin, a motion bound): only whether the distance is
        below it (``upper < threshold``) or not (``lower >= threshold``)
        needs deciding, and the search stops as soon as it is decided.
    rel : float
        Relative accuracy (of the solids' size) of a certified value.
    witness : bool
        Compute the distance's value and witness points (an upper bound
        attained by two material points). False: a certified lower bound
        only (``upper`` is ``inf`` unless a cheap bound gives it), the
        cheapest proof that a pair is at least ``threshold`` apart.
    tolerance, tolerance_abs : float or None
        Relative or absolute geometric tolerance, as in
        :class:`CollisionRequest`.
    """

    threshold: float | None = None
    rel: float = 1e-6
    witness: bool = True
    tolerance: float | None = None
    tolerance_abs: float | None = None

    def __post_init__(self):
        _relative(self.tolerance)
        _absolute(self.tolerance_abs)
        if self.threshold is not None and not (np.isfinite(_number(self.threshold, "threshold"))
                                               and self.threshold >= 0):
            raise GeometryError(f"must be a finite number >= 0 (got {self.threshold})",
                                "threshold")
        if self.threshold is None and not self.witness:
            raise GeometryError("a lower bound only (witness=False) needs a threshold",
                                "threshold")


@dataclass
class DistanceResult:
    """The answer of a distance query: a certified interval on the distance.

    Attributes
    ----------
    a, b : str
        The solids' names.
    lower, upper : float
        ``lower <= true distance <= upper``; ``upper`` is the distance of
        the witness points (``inf`` when no witness was asked for).
    threshold : float or None
        The threshold the query was asked to decide (None: the exact value).
    points : (2, 3) ndarray
        Witness points on a and on b (NaN without witnesses; one point twice
        when colliding).
    colliding, touching : bool
        As :class:`CollisionResult` (both bounds are 0 then).
    entities : (str, str) or None
        The entity pair of the witness points.
    certified : bool
        ``upper - lower`` is within ``rel`` of the size, or the threshold is
        decided.
    """

    a: str
    b: str
    lower: float
    upper: float
    threshold: float | None = None
    points: np.ndarray = field(default_factory=lambda: np.full((2, 3), np.nan))
    colliding: bool = False
    touching: bool = False
    entities: tuple[str, str] | None = None
    certified: bool = False

    @classmethod
    def contact(cls, hit: CollisionResult, threshold: float | None) -> DistanceResult:
        """The distance of a colliding pair: 0, its first witness point twice."""
        p = np.asarray(hit.points, float).reshape(-1, 3)[:1]
        return cls(hit.a, hit.b, 0.0, 0.0, threshold, np.vstack([p, p]), True, hit.touching,
                   hit.entities[0] if hit.entities else None, True)

    @property
    def distance(self) -> float:
        """The distance found (``upper``: attained by the witness points)."""
        return self.upper

    @property
    def below(self) -> bool:
        """Proven closer than the threshold (``upper < threshold``)."""
        return self.threshold is not None and self.upper < self.threshold

    @property
    def decided(self) -> bool:
        """Whether the threshold is decided: proven below it or at least it
        (``lower >= threshold``)."""
        return self.threshold is not None and (self.below or self.lower >= self.threshold)


@dataclass
class CollisionResult:
    """The verdict of a collision query for one pair of solids.

    Attributes
    ----------
    a, b : str
        The solids' names.
    colliding : bool
    kind : str or None
        ``"surface"`` (entities interfere), ``"containment"`` (one solid lies
        wholly inside the other) or None when free.
    touching : bool
        Colliding only by contact within tolerance: no volume is shared.
    entities : list of (str, str)
        Interfering entity pairs (names of a's and b's entity).
    points : (k, 3) ndarray
        World witness points.
    polylines : list of (m, 3) ndarrays
        World intersection polylines.
    culled : bool
        Separated by the solids' hulls (:mod:`entities.hull`: world boxes
        or k-DOP planes, padded by the margin), so no exact work was done.
    inside : str or None
        For containment, the name of the inner solid.
    clearance : DistanceResult or None
        With a safety margin (:attr:`CollisionRequest.margin`): the distance
        query deciding the margin, answered with the verdict.
    """

    a: str
    b: str
    colliding: bool
    kind: str | None = None
    touching: bool = False
    entities: list[tuple[str, str]] = field(default_factory=list)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polylines: list[np.ndarray] = field(default_factory=list)
    culled: bool = False
    inside: str | None = None
    clearance: DistanceResult | None = None

    @property
    def distance(self) -> float | None:
        """The distance found with a margin (0 when colliding), else None."""
        return None if self.clearance is None else self.clearance.distance

    @property
    def witness(self) -> np.ndarray | None:
        """The distance's witness points ``(2, 3)`` with a margin, else None."""
        return None if self.clearance is None else self.clearance.points

    @property
    def near(self) -> bool:
        """Free but closer than the margin."""
        return not self.colliding and self.clearance is not None and self.clearance.below

    def swapped(self) -> CollisionResult:
        """The same verdict with a and b exchanged."""
        c = self.clearance
        if c is not None:
            c = replace(c, a=c.b, b=c.a, points=c.points[::-1],
                        entities=None if c.entities is None else c.entities[::-1])
        return replace(self, a=self.b, b=self.a, entities=[(y, x) for x, y in self.entities],
                       clearance=c)


@dataclass(frozen=True)
class Context:
    """Settings of one detection query.

    Attributes
    ----------
    tol : Tolerance
        Already scaled (see :meth:`for_scale`): ``tol.geometric`` is the
        distance below which two surfaces touch — for a scene context the
        largest over its pairs, for a :meth:`pair` context that pair's own.
    resolution : float
        Parameter-space size of the smallest sub-patch the subdivision
        examines, relative to each entity's rect; intersection-curve
        components smaller than this may be missed (see the docs).
    curves : bool
        Whether to trace intersection polylines (reports) or stop at the first
        witness point (fast verdicts).
    relative : Tolerance or None
        The unscaled tolerance when each pair's is relative to the pair's
        own size (:meth:`pair`); None when ``tol`` is every pair's.
    """

    tol: Tolerance = TOL
    resolution: float = 2.0**-14
    curves: bool = True
    relative: Tolerance | None = None

    @classmethod
    def for_scale(cls, scale: float, tol: Tolerance = TOL, **kw) -> Context:
        """A context whose geometric tolerances are relative to ``scale``,
        so that verdicts do not change when the whole scene is scaled."""
        s = max(float(scale), 1e-300)
        return cls(tol.replace(geometric=tol.geometric * s, zero=tol.zero * s), **kw)

    def pair(self, a: Solid, b: Solid) -> Context:
        """The context of the pair ``a``, ``b``: the relative tolerance times
        the larger of their own sizes (the same context when the tolerance
        is absolute, or already a pair's). A far-away giant in the scene
        does not loosen the tolerance of two small solids."""
        if self.relative is None:
            return self
        return replace(Context.for_scale(max(a.size, b.size), self.relative),
                       resolution=self.resolution, curves=self.curves)


def _context(relative: float, absolute: float | None, scale: float, **kw) -> Context:
    """The context of a request's tolerances for solids of sizes up to
    ``scale``: an absolute tolerance is every pair's; a relative one is
    scaled by ``scale`` here and by each pair's size in :meth:`Context.pair`."""
    tol = TOL.replace(geometric=relative)
    ctx = Context.for_scale(scale, tol, **kw)      # numerical zero: of the solids' size
    if absolute is not None:
        return replace(ctx, tol=ctx.tol.replace(geometric=absolute))
    return replace(ctx, relative=tol)


@dataclass(frozen=True)
class PosedEntity:
    """An entity in a world pose, with the negative entities cut in it."""

    entity: Entity
    pose: Transform
    holes: tuple[Entity, ...] = ()

    @property
    def world(self) -> Transform:
        """World placement of the entity's own frame."""
        return self.pose @ self.entity.frame

    def material(self, uv) -> np.ndarray:
        """Combined indicator Π at parameter points ``(n, 2)``: 1 where the
        entity has material (in its region, outside its holes)."""
        return self.entity.material(uv, self.holes)


@dataclass
class EntityPairResult:
    """Interference of two posed entities.

    Attributes
    ----------
    colliding : bool
        A point of one entity's material lies on the other's (within
        tolerance).
    touching : bool
        Colliding, but only by contact within tolerance: no penetration
        (the surfaces meet without crossing, or only at boundaries).
    points : (k, 3) ndarray
        World witness points of the interference.
    polylines : list of (m, 3) ndarrays
        Traced pieces of the intersection curve inside both materials.
    method : str
        The pair algorithm that decided (for reports and tests).
    """

    colliding: bool
    touching: bool = False
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polylines: list[np.ndarray] = field(default_factory=list)
    method: str = ""

    @classmethod
    def free(cls, method: str) -> EntityPairResult:
        """No interference."""
        return cls(False, method=method)
