"""The off-line programming time loop: a robot's links along a trajectory.

:func:`plan_frames` is the paper's loop over the steps of a robot program.
Forward kinematics is evaluated for every step at once (one vectorized
:meth:`~detector.kinematics.Kinematics.fk` call); then, step by step, every
link (a body of the kinematics that is a solid) is posed by its world
matrix while the other solids (the obstacles of the cell) keep their scene
pose, and the unfiltered pairs are decided exactly:

- links against obstacles,
- links against links that are not jointed to each other (self-collision);
  jointed pairs are filtered per UsdPhysics (``Kinematics.adjacent_pairs``,
  i.e. unless ``physics:collisionEnabled``) together with the scene's own
  filters (``filtered``).

Static pairs. A pair of two solids whose world poses do not change along
the trajectory (two obstacles, an obstacle and the robot's fixed base, ...)
is decided ONCE, at the first step, and that same verdict is repeated in
every step (it cannot change: neither solid moves). So every step lists
every unfiltered pair the broad phase could not separate, as the JSON
contract asks, at the cost of one check.

Reuse across steps. The :class:`~entities.Solid` objects are built once by
the caller and re-posed with :meth:`~entities.Solid.posed` (entities,
regions, their hulls and cached edge data are shared by all steps); static
solids are posed once, so their world hulls are computed once; a moving
link's world hulls at most once per step, whatever the number of pairs it
is in, and only at the steps where it has a pair left to decide.

Culling across steps. The steps are taken a chunk (:data:`FK_CHUNK`) at
a time: the world boxes of every solid's hull at every step of the chunk
come from the fk matrices at once, and the box and k-DOP tests of every
(step, link pair) row are array operations
(:func:`entities.hull.posed_boxes`, :func:`entities.hull.hulls_separated`,
padded by round-off so that a row they separate is one the per-step test
of :func:`detector.solids.decide` separates too). A link is posed
(:meth:`~entities.Solid.posed`) only at the steps where one of its pairs
survives, and only those pairs are decided; a pair at world poses it was
already decided at (a program returning to a taught point) gets that
verdict again, as a copy. What is listed is exactly what the detector's
one pair pipeline (:func:`detector.queries.decide_pairs`) lists for each
step's pairs; static pairs go through it once. The continuous check
(:func:`certify_motion`) lists its pairs and proves them apart with the
same queries.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from cadlink.entities import GeometryError, Solid, Transform
from cadlink.entities.hull import hulls_separated, posed_boxes

from .core import CollisionRequest, CollisionResult, Context, DistanceRequest
from .kinematics import orthonormal
from .queries import decide_pairs, distances, unfiltered_pairs
from .solids import decide

__all__ = [
    "FK_CHUNK",
    "MAX_SAMPLES",
    "RESOLUTION",
    "REUSE",
    "FramePoses",
    "Segment",
    "certify_motion",
    "covered_gaps",
    "iter_plan_frames",
    "motion_rates",
    "moving_bodies",
    "moving_links",
    "plan_frames",
    "step_pose",
]

Progress = Callable[[Iterable[int]], Iterable[int]]


def step_pose(M: np.ndarray) -> Transform:
    """A :class:`Transform` from a rigid world matrix of :meth:`Kinematics.fk`
    (re-orthonormalized when round-off of a long chain needs it)."""
    try:
        return Transform(M[:3, :3], M[:3, 3])
    except GeometryError:
        return Transform.from_matrix(orthonormal(M))


def moving_bodies(world: Mapping[str, np.ndarray], atol: float = 0.0) -> list[str]:
    """The bodies whose world matrices ``(n, 4, 4)`` change along the steps."""
    return [b for b, W in world.items()
            if len(W) > 1 and np.max(np.abs(W - W[:1])) > atol]


#: steps whose forward kinematics is evaluated at once (vectorized) by
#: :func:`iter_plan_frames`: memory per chunk, not per program
FK_CHUNK = 4096


def moving_links(kin, q, bodies: Iterable[str], chunk: int = FK_CHUNK) -> list[str]:
    """The bodies among ``bodies`` whose world matrices change along the
    joint values ``q (n, dof)`` (:func:`moving_bodies` of every step), with
    forward kinematics evaluated ``chunk`` steps at a time."""
    Q = np.asarray(q, dtype=float).reshape(-1, kin.dof)
    keep = set(bodies)
    first = {b: W[0] for b, W in kin.fk(Q[:1]).items() if b in keep}
    moving: set[str] = set()
    for start in range(0, len(Q), chunk):
        for b, W in kin.fk(Q[start:start + chunk]).items():
            if b in first and b not in moving and np.max(np.abs(W - first[b])) > 0.0:
                moving.add(b)
    return [b for b in first if b in moving]


def _rigid_rotations(R: np.ndarray) -> np.ndarray:
    """``(f,)`` bools: rotations ``R (f, 3, 3)`` that :class:`Transform`
    surely accepts as they are (half its tolerances, so that round-off of
    this batched check cannot disagree with its own), i.e. for which
    :func:`step_pose` keeps the matrix unchanged."""
    if not len(R):
        return np.zeros(0, dtype=bool)
    err = np.abs(np.einsum("fij,fkj->fik", R, R) - np.eye(3))
    return (np.all(np.isfinite(R), axis=(1, 2))
            & np.all(err <= 0.5 * (1e-9 + 1e-5 * np.eye(3)), axis=(1, 2))
            & (np.linalg.det(R) > 0.5))


class _Chunk:
    """The frames of one chunk of steps: every moving link's world matrices
    (as :func:`step_pose` makes them), the (frame, live pair) rows that hull
    culling over all frames at once could not separate, and the solids and
    poses posed on demand for the rest."""

    def __init__(self, f: int, world: Mapping[str, np.ndarray], names: Sequence[str],
                 base: Sequence[Solid], live: np.ndarray, pad: float, slack: float,
                 first: bool):
        self.names, self.base = names, base
        R = np.array([s.pose.matrix3 for s in base])[None].repeat(f, axis=0)
        t = np.array([s.pose.translation for s in base])[None].repeat(f, axis=0)
        index = {name: k for k, name in enumerate(names)}
        for name, W in world.items():
            k = index[name]
            M = np.array(W, dtype=float)
            odd = np.flatnonzero(~_rigid_rotations(M[:, :3, :3]))
            for r in odd:               # re-orthonormalized matrices: as step_pose makes them
                pose = step_pose(M[r])
                M[r, :3, :3], M[r, :3, 3] = pose.matrix3, pose.translation
            R[:, k], t[:, k] = M[:, :3, :3], M[:, :3, 3]
        if first:       # the first step is decided on the base solids' poses
            R[0] = [s.pose.matrix3 for s in base]
            t[0] = [s.pose.translation for s in base]
        self.R, self.t, self.world = R, t, world
        lo, hi = posed_boxes([s.hull for s in base], R, t)
        i, j = live[:, 0], live[:, 1]
        near = ~np.any((lo[:, i] > hi[:, j] + pad + slack) | (lo[:, j] > hi[:, i] + pad + slack),
                       axis=2)                                      # (f, pairs)
        for p in np.flatnonzero(near.any(axis=0)):
            fr = np.flatnonzero(near[:, p])
            a, b = base[live[p, 0]], base[live[p, 1]]
            near[fr[hulls_separated(a.hull, b.hull, R[fr, live[p, 0]], t[fr, live[p, 0]],
                                    R[fr, live[p, 1]], t[fr, live[p, 1]], pad + slack)], p] = False
        self.near = near
        self._poses: dict[tuple[int, int], Transform] = {}
        self._solids: dict[tuple[int, int], Solid] = {}
        self._frame = -1

    def _at(self, f: int) -> None:
        # poses and posed solids are kept for one frame at a time (memory)
        if f != self._frame:
            self._frame = f
            self._poses.clear()
            self._solids.clear()

    def pose(self, f: int, k: int) -> Transform:
        """The world pose of solid ``k`` at frame ``f`` (:func:`step_pose`)."""
        name = self.names[k]
        if name not in self.world:
            return self.base[k].pose
        self._at(f)
        if (f, k) not in self._poses:
            self._poses[f, k] = step_pose(self.world[name][f])
        return self._poses[f, k]

    def solid(self, f: int, k: int, first: bool) -> Solid:
        """Solid ``k`` posed at frame ``f`` (the base solids at the first step)."""
        if first or self.names[k] not in self.world:
            return self.base[k]
        self._at(f)
        if (f, k) not in self._solids:
            self._solids[f, k] = self.base[k].posed(self.pose(f, k))
        return self._solids[f, k]

    def key(self, f: int, k: int) -> bytes:
        """Solid ``k``'s world matrix at frame ``f``, as bytes (verdict reuse)."""
        return self.R[f, k].tobytes() + self.t[f, k].tobytes()


class FramePoses(Mapping):
    """The world pose of every solid at one step, by name, each made
    (:func:`step_pose`) when first asked for."""

    def __init__(self, chunk: _Chunk, f: int, first: bool):
        self._chunk, self._f, self._first = chunk, f, first
        self._index = {name: k for k, name in enumerate(chunk.names)}

    def __getitem__(self, name: str) -> Transform:
        k = self._index[name]
        return self._chunk.base[k].pose if self._first else self._chunk.pose(self._f, k)

    def __iter__(self):
        return iter(self._chunk.names)

    def __len__(self) -> int:
        return len(self._chunk.names)


#: verdicts kept for reuse by :func:`iter_plan_frames` (a pair at world poses
#: it was already decided at, e.g. a program returning to a taught point)
REUSE = 4096


def iter_plan_frames(solids: Mapping[str, Solid], kin, times: Sequence[float], q,
                     filtered: Iterable[frozenset[str]], ctx: Context,
                     request: CollisionRequest | None = None,
                     progress: Progress | None = None, chunk: int = FK_CHUNK
                     ) -> Iterator[tuple[list[CollisionResult], Mapping[str, Transform]]]:
    """:func:`plan_frames` one step at a time: yields per step its listed
    pairs and the world pose of every solid at that step (a mapping by
    name). Forward kinematics runs ``chunk`` steps at a time, so memory does
    not grow with the steps.

    Per chunk, the hull culling of every (step, link pair) runs at once
    (world boxes of the hulls from the fk matrices, then the k-DOP planes:
    :func:`entities.hull.posed_boxes`, :func:`entities.hull.hulls_separated`,
    padded by a few round-offs so that they separate only what the per-step
    test separates too); only the pairs left are posed and decided
    (:func:`detector.solids.decide`), and a pair at world poses it was
    already decided at gets that verdict again (a copy). The listed pairs
    are the same as deciding every step through
    :func:`detector.queries.decide_pairs`."""
    n = len(times)
    if n == 0:
        return
    request = request or CollisionRequest()
    Q = np.asarray(q, dtype=float).reshape(n, kin.dof)
    names = sorted(solids)
    moving = set(moving_links(kin, Q, names, chunk))
    skip = {frozenset(p) for p in filtered} | set(kin.adjacent_pairs())
    pairs = unfiltered_pairs(names, skip)
    live = np.array([names[i] in moving or names[j] in moving for i, j in pairs], dtype=bool)
    first = {b: W[0] for b, W in kin.fk(Q[:1]).items() if b in solids}
    base = [solids[name].posed(step_pose(first[name])) if name in first else solids[name]
            for name in names]
    static_results = decide_pairs(base, ctx, request, pairs[~live])
    live_pairs = pairs[live]
    pad = ctx.tol.geometric + (request.margin or 0.0)
    reach = max([float(np.max(np.abs(s.pose.translation))) + s.size for s in base] or [0.0])
    slack = 1e-9 * reach            # far above the round-off of the batched culling
    steps: Iterable[int] = range(n)
    if progress is not None:
        steps = progress(steps)
    frames: _Chunk | None = None
    reuse: dict[tuple, CollisionResult] = {}
    for k in steps:
        if k % chunk == 0:
            world = {b: W for b, W in kin.fk(Q[k:k + chunk]).items() if b in moving}
            frames = _Chunk(len(Q[k:k + chunk]), world, names, base, live_pairs, pad, slack, k == 0)
        f = k % chunk
        decided = []
        for p in np.flatnonzero(frames.near[f]):
            i, j = live_pairs[p]
            key = (int(p), frames.key(f, i), frames.key(f, j))
            r = reuse.get(key)
            if r is None:
                r = decide(frames.solid(f, i, k == 0), frames.solid(f, j, k == 0), ctx,
                           request.first_only, request.margin)
                if len(reuse) >= REUSE:
                    reuse.clear()
                reuse[key] = r
            else:
                r = copy.copy(r)
            if not r.culled:
                decided.append(r)
        listed = static_results + decided
        listed.sort(key=lambda r: (r.a, r.b))
        yield listed, FramePoses(frames, f, k == 0)


def plan_frames(solids: Mapping[str, Solid], kin, times: Sequence[float], q,
                filtered: Iterable[frozenset[str]], ctx: Context,
                request: CollisionRequest | None = None,
                progress: Progress | None = None) -> list[list[CollisionResult]]:
    """Decide every unfiltered pair of solids at every step of a trajectory.

    Parameters
    ----------
    solids : dict of path -> Solid
        Every solid of the cell at its scene pose (obstacles keep it).
    kin : Kinematics
        The robot; its bodies that are in ``solids`` are posed by fk.
    times : sequence of float (n,)
        The step times (only their number is used here; for messages).
    q : array_like (n, dof)
        Joint values per step, in ``kin.joint_names`` order.
    filtered : iterable of frozenset
        Pairs never checked (the scene's filters); the kinematics' adjacent
        pairs are added here.
    ctx : Context
        One context for every step (tolerances scaled to the scene).
    request : CollisionRequest, optional
        ``first_only`` for verdicts only; a ``margin`` gives every listed
        pair its distance query deciding it.
    progress : callable, optional
        Wraps the iterable of step indices (e.g. ``tqdm``).

    Returns
    -------
    list (n,) of lists of CollisionResult
        Per step, the pairs the broad phase could not separate by bounds,
        colliding or not, ``a < b``, sorted by ``(a, b)``. Pairs of two
        static solids are checked at the first step only and the same result
        objects are repeated at every step (see the module docs).
    """
    return [listed for listed, _ in iter_plan_frames(solids, kin, times, q, filtered, ctx,
                                                     request, progress)]


#: the default time accuracy (seconds) of a first contact found by
#: :func:`certify_motion` (``cadlink plan --continuous --resolution``)
RESOLUTION = 1e-6

#: certified lower bounds evaluated per (pair, segment) before the rest of a
#: segment is given up as uncertified: the search always finishes
MAX_SAMPLES = 4000

_FIRST = 9      # samples of a segment's first pass (its ends included)
_GAP = 8        # samples inside a stretch the first bounds did not cover


@dataclass
class Segment:
    """The motion between two steps, certified by conservative advancement.

    Attributes
    ----------
    t0, t1 : float
        The steps' times.
    certified : bool
        Every unfiltered pair is proven apart over the whole segment (from
        certified lower bounds on the distance and bounds on the motion); with
        a margin, proven farther apart than the margin.
    first_collision : float or None
        The first contact inside the segment: a time at which a pair is
        proven colliding while the motion before it is certified free down to
        the resolution (the contact lies in ``(first_collision - resolution,
        first_collision]``).
    pairs : list of (str, str)
        The pairs that collide at ``first_collision``, or (no contact) those
        not proven apart over some stretch (``uncertified``).
    samples : int
        Configurations at which the search evaluated a certified bound.
    first_near : float or None
        With a margin: the first time a pair is proven within the margin (to
        the resolution, as ``first_collision``), the motion before it proven
        farther apart than the margin; ``first_collision`` is searched after it.
    near_pairs : list of (str, str)
        The pairs within the margin at ``first_near``.
    uncertified : list of (str, str, float, float)
        Stretches ``(a, b, from, to)`` no contact was proven in and that the
        bounds could not certify free (where the certified lower bounds
        stall: a distance query that cannot bound the pair there, or a
        graze within the bounds' slack; or beyond the search's budget of
        :data:`MAX_SAMPLES` bounds per pair).
    margin_uncertified : list of (str, str, float, float)
        The same against the margin (proven free of contact): the stretch
        just before ``first_near`` where the bounds stall bounds how early
        the pair may come within the margin.
    """

    t0: float
    t1: float
    certified: bool
    first_collision: float | None = None
    pairs: list[tuple[str, str]] = field(default_factory=list)
    samples: int = 0
    first_near: float | None = None
    near_pairs: list[tuple[str, str]] = field(default_factory=list)
    uncertified: list[tuple[str, str, float, float]] = field(default_factory=list)
    margin_uncertified: list[tuple[str, str, float, float]] = field(default_factory=list)

    @property
    def status(self) -> str:
        """``"colliding"`` (a first contact), ``"uncertified"`` (a stretch not
        proven either way), ``"near"`` (within the margin, proven free of
        contact) or ``"certified"``."""
        if self.first_collision is not None:
            return "colliding"
        if self.uncertified or (self.margin_uncertified and self.first_near is None):
            return "uncertified"
        if self.first_near is not None:
            return "near"
        return "certified"


def motion_rates(kin, solids: Mapping[str, Solid], moving: Iterable[str],
                 pairs: Sequence[tuple[str, str]], dq: np.ndarray) -> np.ndarray:
    """Per pair, a bound on how fast the two solids' points move relative to
    each other along the joint-space step ``dq`` (stage units per unit of the
    step, i.e. the whole step moves them at most this much): the
    :meth:`Kinematics.reach` coefficients of each solid's hull vertices over
    the joints on one chain but not the other's (joints on both chains move
    the two together and do not count)."""
    moving = set(moving)
    coeffs = {b: dict(kin.reach(b, solids[b].hull.vertices)) for b in moving}
    adq = np.abs(np.asarray(dq, dtype=float))
    out = np.zeros(len(pairs))
    for k, (a, b) in enumerate(pairs):
        ca, cb = coeffs.get(a, {}), coeffs.get(b, {})
        out[k] = (sum(c * adq[i] for i, c in ca.items() if i not in cb)
                  + sum(c * adq[i] for i, c in cb.items() if i not in ca))
    return out


def covered_gaps(lo: float, hi: float, centres: np.ndarray, radii: np.ndarray
                 ) -> list[tuple[float, float]]:
    """The stretches of ``[lo, hi]`` outside every ball ``|t - centre| <=
    radius`` (balls of negative radius cover nothing), in time order."""
    keep = radii >= 0
    a, b = (centres - radii)[keep], (centres + radii)[keep]
    order = np.argsort(a, kind="stable")
    a, b = a[order], b[order]
    reach = np.maximum.accumulate(np.concatenate([[lo], b]))      # covered up to, before ball j
    starts = np.concatenate([reach[:-1][a > reach[:-1]], [reach[-1]]])
    ends = np.concatenate([a[a > reach[:-1]], [hi]])
    ok = (ends > starts) & (starts < hi)
    return [(float(s), float(min(e, hi))) for s, e in zip(starts[ok], ends[ok], strict=True)]


def _within(r, level: float) -> bool:
    """Whether a distance query's result proves the pair within ``level``
    (colliding, or its witnesses at most ``level`` apart)."""
    return bool(r.colliding or r.upper <= level)


class _PairMotion:
    """One pair of solids along one segment of joint space, on a time grid
    of ``2**levels`` steps: certified lower bounds at many grid times in one
    batched distance query, and the search of the first grid time at which
    the pair is within a level (0: contact, or the margin)."""

    def __init__(self, solids, kin, a: str, b: str, moving: set[str], t0: float, t1: float,
                 q0: np.ndarray, q1: np.ndarray, rate: float, levels: int, ctx: Context):
        self.sa, self.sb, self.a, self.b = solids[a], solids[b], a, b
        self.kin, self.moving, self.t0, self.t1 = kin, moving, t0, t1
        self.q0, self.dq = q0, q1 - q0
        self.n = 2 ** levels
        self.h = (t1 - t0) / self.n
        self.rate = rate / (t1 - t0)             # stage units per second
        self.tol = ctx.tol.geometric
        self.tolerance = ({"tolerance": ctx.relative.geometric} if ctx.relative is not None
                          else {"tolerance_abs": ctx.tol.geometric})
        self.samples = 0
        self.uncertified: list[tuple[float, float]] = []

    def time(self, i) -> np.ndarray:
        return self.t0 + np.asarray(i, dtype=float) * self.h

    def poses(self, i: np.ndarray) -> tuple[list[Transform], list[Transform]]:
        s = np.asarray(i, dtype=float) / self.n
        Q = self.q0[None, :] + s[:, None] * self.dq[None, :]
        world = self.kin.fk(Q)
        out = []
        for name, solid in ((self.a, self.sa), (self.b, self.sb)):
            if name in self.moving:
                out.append([step_pose(M) for M in world[name]])
            else:
                out.append([solid.pose] * len(s))
        return out[0], out[1]

    def bounds(self, i: np.ndarray, level: float, spacing: float
               ) -> tuple[np.ndarray, np.ndarray]:
        """Certified lower bounds at grid indices ``i`` (aimed at covering
        ``spacing`` seconds either side beyond ``level``) and whether each is
        proven within ``level`` (colliding, or a distance ``<= level``) — up
        to the earliest one proven within: the samples after it are not
        asked for exact distances (the advancement stops at the first)."""
        self.samples += len(i)
        pa, pb = self.poses(i)
        target = level + self.rate * spacing * 1.05 + 2.0 * self.tol
        res = distances(self.sa, self.sb, pa, pb,
                        DistanceRequest(threshold=target, witness=False, **self.tolerance))
        lower = np.array([r.lower for r in res], dtype=float)
        hit = np.array([r.colliding for r in res], dtype=bool)
        for _ in range(2):
            # a bound aimed too high can come back weak (the search stops at
            # its depth): ask again for less where it fell short
            target = level + (target - level) / 8.0
            ask = np.flatnonzero(~hit & (lower < target))
            if not len(ask) or target <= level + 2.0 * self.tol:
                break
            self.samples += len(ask)
            again = distances(self.sa, self.sb, [pa[k] for k in ask], [pb[k] for k in ask],
                              DistanceRequest(threshold=target, witness=False,
                                              **self.tolerance))
            lower[ask] = np.maximum(lower[ask], [r.lower for r in again])
        if level > 0:
            # the exact queries in time order, up to the first sample within
            # the level: what comes after the first hit does not matter
            order = np.argsort(i, kind="stable")
            first = i[order[np.argmax(hit[order])]] if hit.any() else np.inf
            for k in order[~hit[order] & (lower[order] <= level) & (i[order] < first)]:
                r = distances(self.sa, self.sb, [pa[k]], [pb[k]],
                              DistanceRequest(threshold=level, **self.tolerance))[0]
                lower[k] = max(lower[k], r.lower)
                if _within(r, level):
                    hit[k] = True
                    break
        return lower, hit

    def radii(self, lower: np.ndarray, level: float) -> np.ndarray:
        """Seconds either side of a sample that its bound certifies above
        ``level`` (the pair's distance falls at most ``rate`` per second)."""
        free = lower - level - self.tol
        if self.rate <= 0:
            return np.where(free > 0, np.inf, -1.0)
        # a ball narrower than half the time grid is no progress: a stall
        return np.where(free > 0.5 * self.h * self.rate, free / self.rate, -1.0)

    def value(self, i: float, level: float) -> tuple[bool, float]:
        """Whether the pair is within ``level`` (> 0) at grid index ``i``,
        and its distance there (the witnesses' value: 0 when colliding)."""
        self.samples += 1
        pa, pb = self.poses(np.array([i]))
        r = distances(self.sa, self.sb, pa, pb,
                      DistanceRequest(threshold=level, **self.tolerance))[0]
        return _within(r, level), 0.0 if r.colliding else float(r.upper)

    def colliding(self, i: float) -> bool:
        """Whether the pair collides at grid index ``i`` (the verdict alone:
        a bound asked for 0 costs the hulls' gap once the pair is free)."""
        self.samples += 1
        pa, pb = self.poses(np.array([i]))
        return distances(self.sa, self.sb, pa, pb,
                         DistanceRequest(threshold=0.0, witness=False, **self.tolerance)
                         )[0].colliding

    def bisect(self, g0: float, hit: float, level: float) -> float:
        """Where the bounds stall before a proven hit at grid index ``hit``
        (certified up to ``g0``): the first contact bracketed by verdicts
        alone, down to one grid step — by bisection for a contact; for a
        margin, by regula falsi (Illinois) on the distance's values, which
        are smooth across the margin and cross it at a slope (a few
        queries instead of one per halving); the stretch from ``g0`` to the
        last free verdict goes to :attr:`uncertified` (a contact there is
        not excluded)."""
        a = float(np.floor((g0 - self.t0) / self.h + 1e-9))
        b = float(np.ceil(hit - 1e-9))
        if level > 0 and b - a > 1:
            fa = self.value(a, level)[1] - level
            fb = self.value(b, level)[1] - level
            kept = 0                            # the end kept last: -1 a, +1 b
            while b - a > 1:
                m = float(np.floor(0.5 * (a + b)))
                if fa > 0 >= fb and fa > fb:
                    m = float(np.clip(np.round(a + fa / (fa - fb) * (b - a)), a + 1, b - 1))
                within, d = self.value(m, level)
                if within:
                    b, fb = m, d - level
                    fa = 0.5 * fa if kept == -1 else fa
                    kept = -1
                else:
                    a, fa = m, d - level
                    fb = 0.5 * fb if kept == 1 else fb
                    kept = 1
        while b - a > 1:
            m = float(np.floor(0.5 * (a + b)))
            if self.colliding(m):
                b = m
            else:
                a = m
        if self.time(a) > g0:
            self.uncertified.append((g0, float(self.time(a))))
        elif self.time(b) - g0 > self.h:
            self.uncertified.append((g0, float(self.time(b))))
        return b

    def first(self, i0: float, i1: float, level: float, budget: int = MAX_SAMPLES
              ) -> float | None:
        """The first grid index in ``[i0, i1]`` at which the pair is proven
        within ``level`` with the motion before it (down to the previous
        grid time) certified above it (a fractional index when the proof
        came between two grid times); None when none is found. Stretches
        that could neither be certified nor shown within ``level`` go to
        :attr:`uncertified`."""
        idx = np.unique(np.linspace(i0, i1, min(_FIRST, int(i1 - i0) + 1)).round())
        known = [np.zeros(0), np.zeros(0)]     # (fractional) grid indices, their bounds
        # work: (from, to, grid index of a proven hit at ``to`` or -1), earliest last
        work: list[tuple[float, float, float]] = []
        self._cover(float(self.time(i0)), float(self.time(i1)), idx, level, -1, work, known)
        while work:
            g0, g1, hit = work.pop()
            lo = int(np.floor((g0 - self.t0) / self.h + 1e-9)) + 1     # grid strictly inside
            end = float(self.time(hit)) if hit >= 0 else g1
            up = int(np.ceil((end - self.t0) / self.h - 1e-9)) - 1
            lo, up = max(lo, i0), min(up, i1)
            if hit >= 0 and up < lo:
                # certified up to g0 and no grid time in (g0, t[hit]): the first one
                return hit
            if up >= lo:
                fresh = np.arange(lo, up + 1, dtype=float) if up - lo < 4 * _GAP else \
                    np.unique(np.linspace(lo, up, _GAP + 2)[1:-1].round())
            elif g1 - g0 > 1e-3 * self.h:
                # a stretch between two grid times: bounds off the grid (a
                # graze there would be missed otherwise)
                fresh = (np.linspace(g0, g1, 5)[1:-1] - self.t0) / self.h
            else:
                fresh = np.zeros(0)
            fresh = fresh[~np.isin(fresh, known[0])]
            if not len(fresh) and up >= lo:
                # the evenly spread times are known already: halve between them
                ends = (np.array([g0, end]) - self.t0) / self.h
                ki = known[0][(known[0] > ends[0]) & (known[0] < ends[1])]
                pts = np.unique(np.concatenate([ends, ki]))
                fresh = np.unique(np.clip((0.5 * (pts[1:] + pts[:-1])).round(), lo, up))
                fresh = fresh[~np.isin(fresh, known[0])]
            if not len(fresh) or self.samples >= budget:
                if hit >= 0:
                    return self.bisect(g0, hit, level)
                self.uncertified.append((g0, g1))
                continue
            if len(fresh) > _GAP:
                fresh = fresh[np.unique(np.linspace(0, len(fresh) - 1, _GAP).round()
                                        .astype(np.int64))]
            stalled = self._cover(g0, g1, fresh, level, hit, work, known)
            if stalled is not None:
                if stalled[1] >= 0:
                    return self.bisect(stalled[0], stalled[1], level)
                self.uncertified.append((g0, g1))
        return None

    def _cover(self, g0: float, g1: float, idx: np.ndarray, level: float, hit: float,
               work: list, known: list[np.ndarray]) -> tuple[float, float] | None:
        """Bounds at the grid indices ``idx`` inside ``[g0, g1]`` (with those
        already ``known`` there); pushes the stretches their balls leave
        uncovered before the first proven hit onto ``work``, earliest last.
        A stall pushes nothing and returns where the certified part ends and
        the hit index ending the stretch (-1: none): no new bound proves
        anything, even aimed low (sampling finer would not either), or the
        bracket before a hit shrank by less than half (the pair approaches
        the level at a grazing angle: the advancement would crawl)."""
        # the farthest any time of [g0, g1] lies from its nearest sample
        t = np.concatenate([[g0], self.time(idx), [g1]])
        steps = np.diff(t)
        steps[1:-1] *= 0.5
        spacing = float(steps.max()) if len(steps) else 0.0
        lower, within = self.bounds(idx, level, spacing)
        end, end_hit = g1, hit
        if within.any():
            k = int(np.argmax(within))
            end, end_hit = float(self.time(idx[k])), float(idx[k])
            idx, lower = idx[:k], lower[:k]
        known[0], known[1] = np.concatenate([known[0], idx]), np.concatenate([known[1], lower])
        if len(idx) and np.all(self.radii(lower, level) < 0):
            return g0, end_hit
        tk = self.time(known[0])
        inside = (tk > g0 - self.h) & (tk < end + self.h)
        centres, bounds = tk[inside], known[1][inside]
        gaps = covered_gaps(g0, end, centres, self.radii(bounds, level))
        out = [(s, e, -1) for s, e in gaps]
        if end_hit >= 0:
            if out and out[-1][1] >= end:
                out[-1] = (out[-1][0], end, end_hit)
            else:
                out.append((end, end, end_hit))      # covered up to the hit itself
            s0, s1, _ = out[-1]
            if hit >= 0 and s1 - s0 > 0.5 * (g1 - g0):
                return s0, end_hit
        work.extend(reversed(out))
        return None


def certify_motion(solids: Mapping[str, Solid], kin, times: Sequence[float], q,
                   filtered: Iterable[frozenset[str]], ctx: Context,
                   resolution: float | None = None,
                   progress: Progress | None = None,
                   margin: float | None = None) -> list[Segment]:
    """Certify the motion between consecutive steps (``cadlink plan --continuous``).

    Conservative advancement, batched. Along a segment (joint values linear
    in time) a pair's points move relative to each other at most ``rate``
    per second (:func:`motion_rates`, from :meth:`Kinematics.reach`), so a
    certified lower bound ``d_k`` on its distance at time ``t_k`` proves it
    apart over ``|t - t_k| < (d_k - level) / rate`` (the distance is
    1-Lipschitz in the motion). For each pair not already proven apart by
    its hulls' gaps at the two ends, the segment is sampled and the pair's
    lower bounds at all samples come from one batched
    :func:`detector.queries.distances` call (hulls, GJK, branch and bound
    aimed at the bound each sample needs); only the stretches their balls
    leave uncovered are sampled again, earliest first. A sample proven
    colliding brackets the first contact ``t_free < t* <= t_hit`` between
    the certified stretch and it, shrunk the same way down to
    ``resolution`` (default :data:`RESOLUTION`, 1e-6 s; the samples lie on
    a grid of that spacing, so the contact found is the first grid time at
    which the pair collides). With a ``margin``, the pairs are certified
    farther apart than it, and the first time one comes within it is found
    the same way (``first_near``), then the contact after it.
    A stretch neither certified nor shown colliding down to the resolution
    (a graze within the tolerance), or beyond :data:`MAX_SAMPLES` bounds per
    pair and segment, is reported ``uncertified``.
    """
    n = len(times)
    if n < 2:
        return []
    Q = np.asarray(q, dtype=float).reshape(n, kin.dof)
    T = np.asarray(times, dtype=float)
    names = sorted(solids)
    moving = set(moving_links(kin, Q, solids))
    skip = {frozenset(p) for p in filtered} | set(kin.adjacent_pairs())
    pairs = [(names[i], names[j]) for i, j in unfiltered_pairs(names, skip, moving)]
    resolution = RESOLUTION if resolution is None else float(resolution)
    margin = float(margin) if margin else 0.0
    tol = ctx.tol.geometric
    world = {b: W for b, W in kin.fk(Q).items() if b in moving}

    def posed(k: int) -> dict[str, Solid]:
        return {nm: solids[nm].posed(step_pose(world[nm][k])) if nm in moving else solids[nm]
                for nm in names}

    out = []
    steps: Iterable[int] = range(n - 1)
    if progress is not None:
        steps = progress(steps)
    ends = {}
    for k in steps:
        seg = Segment(float(T[k]), float(T[k + 1]), True)
        out.append(seg)
        span = float(T[k + 1] - T[k])
        if span <= 0 or not pairs:
            continue
        p0 = ends.pop(k, None) or posed(k)
        p1 = ends[k + 1] = posed(k + 1)
        rates = motion_rates(kin, solids, moving, pairs, Q[k + 1] - Q[k])
        gap0 = np.array([p0[a].world_hull().gap(p0[b].world_hull()) for a, b in pairs])
        gap1 = np.array([p1[a].world_hull().gap(p1[b].world_hull()) for a, b in pairs])
        # the hulls alone: the distance stays above (g0 + g1 - rate) / 2
        todo = np.flatnonzero(gap0 + gap1 - rates <= 2.0 * (margin + 2.0 * tol))
        todo = todo[np.argsort(gap0[todo], kind="stable")]
        levels = max(1, int(np.ceil(np.log2(span / resolution))))
        contact: dict[tuple[str, str], float] = {}
        near: dict[tuple[str, str], float] = {}

        def grid(i: float, seg=seg, levels=levels) -> float:
            return seg.t1 if i >= 2 ** levels else seg.t0 + i * (seg.t1 - seg.t0) / 2 ** levels
        for j in todo:
            a, b = pairs[j]
            if decide(p0[a], p0[b], ctx, first_only=True).colliding:
                continue                      # colliding at the step: the step reports it
            pm = _PairMotion(solids, kin, a, b, moving, seg.t0, seg.t1, Q[k], Q[k + 1],
                             float(rates[j]), levels, ctx)
            stop = min(contact.values(), default=pm.n)
            start = 0
            if margin > 0:
                stop_near = min([stop, *near.values()])
                i = pm.first(0, stop_near, margin)
                if i is not None:
                    near[(a, b)] = i
                start = stop_near if i is None else i
                seg.margin_uncertified += [(a, b, s, e) for s, e in pm.uncertified]
                pm.uncertified = []
            if start < stop or not contact:
                i = pm.first(start, stop, 0.0)
                if i is not None:
                    contact[(a, b)] = i
            seg.samples += pm.samples
            seg.uncertified += [(a, b, s, e) for s, e in pm.uncertified]
        if contact:
            i = min(contact.values())
            seg.first_collision = grid(i)
            seg.pairs = sorted(p for p, v in contact.items() if v == i)
        if near:
            i = min(near.values())
            seg.first_near = grid(i)
            seg.near_pairs = sorted(p for p, v in near.items() if v == i)
        if seg.first_collision is not None:
            # stretches after the first contact do not matter
            seg.uncertified = [u for u in seg.uncertified if u[2] < seg.first_collision]
        if seg.uncertified and not seg.pairs:
            seg.pairs = sorted({(a, b) for a, b, _, _ in seg.uncertified})
        seg.certified = not (contact or near or seg.uncertified or seg.margin_uncertified)
    return out
