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
from .queries import decide_pairs, pair_distance, unfiltered_pairs
from .solids import decide

__all__ = ["FK_CHUNK", "REUSE", "FramePoses", "Segment", "certify_motion", "iter_plan_frames",
           "moving_bodies", "moving_links", "plan_frames", "step_pose"]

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


@dataclass
class Segment:
    """The motion between two steps, certified by conservative advancement.

    Attributes
    ----------
    t0, t1 : float
        The steps' times.
    certified : bool
        Every unfiltered pair is proven apart over the whole segment (from
        certified lower bounds on the distance and bounds on the motion).
    first_collision : float or None
        The first time found inside the segment at which a pair collides,
        to the time resolution (an earlier sample was free, and the part of
        the segment before it is certified or below the resolution).
    pairs : list of (str, str)
        The pairs that collide at ``first_collision``, or that could not be
        proven apart down to the resolution.
    samples : int
        Intermediate configurations the search evaluated.
    """

    t0: float
    t1: float
    certified: bool
    first_collision: float | None = None
    pairs: list[tuple[str, str]] = field(default_factory=list)
    samples: int = 0


def certify_motion(solids: Mapping[str, Solid], kin, times: Sequence[float], q,
                   filtered: Iterable[frozenset[str]], ctx: Context,
                   resolution: float | None = None,
                   progress: Progress | None = None) -> list[Segment]:
    """Certify the motion between consecutive steps (``cadlink plan --continuous``).

    For a pair of solids and a segment of joint space, the points of one
    move relative to the other by at most ``M = sum(c_i |Δq_i|)`` over the
    joints on one body's chain but not the other's (:meth:`Kinematics.reach`
    of its hull's vertices); with certified lower bounds ``d0, d1`` on the
    pair's distance at the two ends, the distance stays above
    ``(d0 + d1 - M) / 2 > 0`` over the whole segment when ``d0 + d1 > M``
    (the distance is 1-Lipschitz in the motion). Every bound is certified:
    the solids' hulls first, GJK for two convex solids, then the least gap
    between their entities' hulls (:mod:`entities.hull`), then the branch
    and bound of :func:`detector.distance.free_distance`, aimed at the
    bound needed. A segment not
    proven so is split in two at its middle configuration (checked
    exactly), recursively, down to
    ``resolution`` in time (default: the shortest step / 16); the first
    colliding sample found is the segment's first collision.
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
    if resolution is None:
        resolution = float(np.min(np.diff(T))) / 16.0
    coeffs = {b: kin.reach(b, solids[b].hull.vertices) for b in moving}
    tol = ctx.tol.geometric
    cache: dict[float, dict[str, Solid]] = {}
    bounds: dict[tuple[float, str, str], float] = {}

    def posed(t: float, qt: np.ndarray) -> dict[str, Solid]:
        if t not in cache:
            world = kin.fk(qt)
            cache[t] = {nm: solids[nm].posed(world[nm]) if nm in moving else solids[nm]
                        for nm in names}
        return cache[t]

    def motion(a: str, b: str, dq: np.ndarray) -> float:
        """How much the pair's relative placement can change: joints on both
        bodies' chains move them together and do not count."""
        ca, cb = dict(coeffs.get(a, ())), dict(coeffs.get(b, ()))
        return float(sum(c * abs(dq[i]) for i, c in ca.items() if i not in cb)
                     + sum(c * abs(dq[i]) for i, c in cb.items() if i not in ca))

    def lower(t: float, qt: np.ndarray, a: str, b: str, target: float) -> float:
        """A certified lower bound on the pair's distance at t (0 when
        colliding), at least ``target`` when provable: the distance query
        for a lower bound only (hulls, GJK, branch and bound aimed at it)."""
        key = (t, a, b)
        if bounds.get(key, -1.0) >= target:
            return bounds[key]
        p = posed(t, qt)
        d = pair_distance(p[a], p[b], ctx, DistanceRequest(threshold=target, witness=False))
        bounds[key] = max(d.lower, bounds.get(key, 0.0))
        return bounds[key]

    def hit(p: dict[str, Solid], a: str, b: str) -> bool:
        return decide(p[a], p[b], ctx, first_only=True).colliding

    def search(t0, t1, q0, q1, todo, seg: Segment):
        """The first colliding time in (t0, t1] or None; updates ``seg``."""
        dq = q1 - q0
        pending = []
        for a, b in todo:
            need = motion(a, b, dq) + 2 * tol
            # (d0 + d1 - need) / 2 > 0 bounds the distance over the segment
            target = 0.5 * need + tol
            d0 = lower(t0, q0, a, b, target)
            d1 = lower(t1, q1, a, b, target) if d0 > tol else 0.0
            if d0 + d1 > need and d0 > tol and d1 > tol:
                continue
            pending.append((a, b))
        if not pending:
            return None
        if t1 - t0 <= resolution:
            p1 = posed(t1, q1)
            hits = [(a, b) for a, b in pending if hit(p1, a, b)]
            if hits:
                seg.pairs = sorted(set(hits))
                return t1
            seg.certified = False
            seg.pairs.extend(p for p in pending if p not in seg.pairs)
            return None
        tm, qm = 0.5 * (t0 + t1), 0.5 * (q0 + q1)
        seg.samples += 1
        pm = posed(tm, qm)
        hits = [(a, b) for a, b in pending if hit(pm, a, b)]
        first = search(t0, tm, q0, qm, pending, seg)
        if first is not None:
            return first
        if hits:
            seg.pairs = sorted(set(hits))
            return tm
        return search(tm, t1, qm, q1, pending, seg)

    out = []
    steps: Iterable[int] = range(n - 1)
    if progress is not None:
        steps = progress(steps)
    for k in steps:
        seg = Segment(float(T[k]), float(T[k + 1]), True)
        p0 = posed(T[k], Q[k])
        free = [(a, b) for a, b in pairs if not hit(p0, a, b)]
        first = search(T[k], T[k + 1], Q[k], Q[k + 1], free, seg)
        if first is not None:
            seg.first_collision = float(first)
            seg.certified = False
        out.append(seg)
        cache.pop(T[k], None)
    return out
