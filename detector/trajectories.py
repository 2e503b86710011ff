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
link's world hulls once per step, whatever the number of pairs it is in.

:func:`clearance` gives certified distance bounds of two convex solids
(GJK on their exact support mappings), for "closest call" reports.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from entities import GeometryError, Solid, Transform

from .core import Context
from .gjk import gjk_bounds
from .solids import SolidPairResult, check_solids

__all__ = ["clearance", "moving_bodies", "plan_frames", "step_pose"]

Progress = Callable[[Iterable[int]], Iterable[int]]


def step_pose(M: np.ndarray) -> Transform:
    """A :class:`Transform` from a rigid world matrix of :meth:`Kinematics.fk`
    (re-orthonormalized when round-off of a long chain needs it)."""
    try:
        return Transform(M[:3, :3], M[:3, 3])
    except GeometryError:
        from .kinematics import _orthonormal

        return Transform.from_matrix(_orthonormal(M))


def moving_bodies(world: Mapping[str, np.ndarray], atol: float = 0.0) -> list[str]:
    """The bodies whose world matrices ``(n, 4, 4)`` change along the steps."""
    return [b for b, W in world.items()
            if len(W) > 1 and np.max(np.abs(W - W[:1])) > atol]


def plan_frames(solids: Mapping[str, Solid], kin, times: Sequence[float], q,
                filtered: Iterable[frozenset[str]], ctx: Context,
                progress: Progress | None = None,
                first_only: bool = False) -> list[list[SolidPairResult]]:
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
    progress : callable, optional
        Wraps the iterable of step indices (e.g. ``tqdm``).
    first_only : bool
        Verdicts only (stop at the first interfering entity pair).

    Returns
    -------
    list (n,) of lists of SolidPairResult
        Per step, the pairs the broad phase could not separate by bounds,
        colliding or not, ``a < b``, sorted by ``(a, b)``. Pairs of two
        static solids are checked at the first step only and the same result
        objects are repeated at every step (see the module docs).
    """
    n = len(times)
    if n == 0:
        return []
    Q = np.asarray(q, dtype=float).reshape(n, kin.dof)
    world = {b: W for b, W in kin.fk(Q).items() if b in solids}
    moving = set(moving_bodies(world))
    names = sorted(solids)
    skip = {frozenset(p) for p in filtered} | set(kin.adjacent_pairs())
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
             if frozenset((a, b)) not in skip]
    static_pairs = [p for p in pairs if p[0] not in moving and p[1] not in moving]
    live_pairs = [p for p in pairs if p[0] in moving or p[1] in moving]
    pad = ctx.tol.geometric

    base = {name: solids[name].posed(step_pose(world[name][0])) if name in world
            else solids[name] for name in names}

    def posed_at(k: int) -> dict[str, Solid]:
        if k == 0:
            return base
        return base | {name: solids[name].posed(step_pose(world[name][k])) for name in moving}

    index = {name: i for i, name in enumerate(names)}

    def decide(pair_list, posed) -> list[SolidPairResult]:
        # broad phase for every pair at once: the world boxes of the hulls
        hulls = [posed[name].world_hull() for name in names]
        lo, hi = np.array([h.lo for h in hulls]), np.array([h.hi for h in hulls])
        ia = np.array([index[a] for a, _ in pair_list], dtype=int)
        ib = np.array([index[b] for _, b in pair_list], dtype=int)
        near = np.all((lo[ia] <= hi[ib] + pad) & (lo[ib] <= hi[ia] + pad), axis=1)
        res = []
        for k in np.flatnonzero(near):
            a, b = pair_list[k]
            r = check_solids(posed[a], posed[b], ctx, first_only=first_only)
            if not r.culled:
                res.append(r)
        return res

    static_results = decide(static_pairs, base)
    steps: Iterable[int] = range(n)
    if progress is not None:
        steps = progress(steps)
    out: list[list[SolidPairResult]] = []
    for k in steps:
        posed = posed_at(k)
        listed = static_results + decide(live_pairs, posed)
        listed.sort(key=lambda r: (r.a, r.b))
        out.append(listed)
    return out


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
