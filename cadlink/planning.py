"""Off-line programming: a robot program checked step by step (``cadlink plan``).

:func:`plan` runs :func:`detector.trajectories.plan_frames` on a scene's
solids along a :class:`~cadlink.trajectory.Trajectory` of its UsdPhysics
joints (:class:`~detector.kinematics.Kinematics`), and returns a
:class:`PlanRun`: a :class:`~cadlink.checking.CheckRun` with one frame per
trajectory step (frame times are the trajectory's times), so the JSON
report (:func:`plan_report`, a superset of :func:`cadlink.report.report`)
and the annotated layer (:func:`cadlink.layer.write_layer` with the links'
time-sampled world transforms, :attr:`PlanRun.link_transforms`) work as for
``cadlink check``.

Summary. Besides the contract's summary (first collision time, colliding
pairs), a plan reports

- per colliding pair its *span*: the first and last colliding step times and
  the number of colliding steps (:meth:`PlanRun.spans`);
- *closest calls* (:attr:`PlanRun.closest`): each pair with at least one
  moving link that the broad phase could not separate at some step but
  that never collided (pairs of static solids are the cell's own business,
  not the program's, and are left out). For pairs of two
  convex solids (native cubes, spheres, cylinders, cones, capsules) the
  smallest clearance over those steps is computed — certified GJK bounds
  ``[lower, upper]`` on the true distance, to 1e-6 relative — with the time
  it occurs. With a safety margin (``--margin``) every listed pair has its
  exact distance (:mod:`detector.distance`) and the closest calls are the
  least of them. Without one, for other pairs no distance is computed
  (``clearance`` is None):
  they are ranked by how many steps they came within the broad phase (their
  hulls — k-DOPs of exact extents, :mod:`entities.hull` — were not
  separated) — a proximity count, not a distance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from cadlink.detector import CollisionRequest
from cadlink.detector.gjk import clearance
from cadlink.detector.trajectories import certify_motion, moving_bodies, plan_frames, step_pose

from .checking import CheckRun, FrameResult, progress_bar
from .program import Program
from .report import report

__all__ = ["ClosestCall", "PairSpan", "PlanRun", "plan", "plan_report"]


@dataclass
class PairSpan:
    """A colliding pair over the trajectory: first..last colliding step."""

    a: str
    b: str
    first_time: float
    last_time: float
    steps: int
    kinds: list[str]
    touching: bool


@dataclass
class ClosestCall:
    """A pair that came within the broad phase but never collided.

    Attributes
    ----------
    clearance : float or None
        The smallest distance seen over the steps where the pair was listed
        (midpoint of ``[lower, upper]``); None when the solids are not both
        convex (no distance computed).
    lower, upper : float or None
        Certified bounds on that distance.
    time : float or None
        The step time of the smallest distance (None without distance).
    steps : int
        Steps at which the broad phase could not separate the pair.
    """

    a: str
    b: str
    clearance: float | None
    lower: float | None
    upper: float | None
    time: float | None
    steps: int


@dataclass
class PlanRun(CheckRun):
    """The result of :func:`plan`: a :class:`CheckRun` with one frame per step.

    Attributes (beyond CheckRun's)
    ------------------------------
    joints : list of str
        The moving joints, in the order of ``values`` columns.
    values : ndarray (n, dof)
        Joint values per step.
    link_transforms : dict of str -> ndarray (n, 4, 4)
        World matrices (column-vector convention) of the links that move,
        per step.
    closest : list of ClosestCall
        Pairs with a moving link listed free at some step, never colliding:
        convex pairs by
        clearance first, then the others by steps listed (decreasing).
    segments : list of Segment or None
        With ``continuous``: the motion between consecutive steps, certified
        or with its first collision (:func:`detector.trajectories.certify_motion`).
    resolution : float or None
        The time resolution of the continuous check.
    angles, units
        The program's :attr:`~cadlink.program.Program.angles` and
        :attr:`~cadlink.program.Program.units` (the values are in degrees
        and stage units whatever they were).
    """

    joints: list[str] = field(default_factory=list)
    values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    link_transforms: dict[str, np.ndarray] = field(default_factory=dict)
    closest: list[ClosestCall] = field(default_factory=list)
    segments: list | None = None
    resolution: float | None = None
    angles: str | None = None
    units: dict[str, str] = field(default_factory=dict)
    in_seconds: ClassVar[bool] = True       # step times are the trajectory's seconds

    @property
    def first_contact_time(self) -> float | None:
        """The first collision along the motion: at a step, or (continuous)
        inside a segment, whichever is earlier."""
        times = [t for t in [self.first_collision_time] if t is not None]
        times += [s.first_collision for s in self.segments or () if s.first_collision is not None]
        return min(times) if times else None

    @property
    def colliding(self) -> bool:
        """A collision at a step or, with the continuous check, between steps."""
        return any(f.colliding for f in self.frames) or any(
            s.first_collision is not None for s in self.segments or ())

    def spans(self) -> list[PairSpan]:
        """Each colliding pair with its first and last colliding step time."""
        out = []
        for (a, b), hits in self.colliding_pairs().items():
            out.append(PairSpan(a, b, hits[0][0], hits[-1][0], len(hits),
                                sorted({r.kind for _, r in hits}),
                                all(r.touching for _, r in hits)))
        return out


def plan(program: Program, request: CollisionRequest | None = None, progress: bool = True,
         closest: bool = True, continuous: bool = False, resolution: float | None = None,
         results: list | None = None) -> PlanRun:
    """Check a robot program: every step of it (see the module docs).

    Parameters
    ----------
    program : Program
        The scene, its kinematics and the sampled trajectory
        (:func:`cadlink.load_program`).
    request : CollisionRequest, optional
        As for :func:`cadlink.checking.check`: relative tolerance, ..., and
        the safety margin (stage units): listed pairs then carry their
        distance query and free pairs closer than it are ``near``; the
        closest calls then use these distances.
    progress : bool
        Progress bar on a terminal when there are more than ten steps.
    closest : bool
        Compute the closest calls' clearances.
    continuous : bool
        Certify the motion between steps too (conservative advancement),
        to the time ``resolution`` (default: the shortest step / 16).
    results : list, optional
        The per-step pair results already computed (:func:`step_results`
        on chunks of the steps, by ``cadlink batch``); the run is assembled
        from them.

    Returns
    -------
    PlanRun

    Examples
    --------
    >>> import cadlink
    >>> cell = cadlink.load_scene(cadlink.sample_path("robot_cell.usda"))
    >>> run = cadlink.plan(cadlink.load_program(cell, cadlink.sample_path("robot_cell.csv")))
    >>> run.first_collision_time
    8.0
    """
    request = request or CollisionRequest()
    scene, kin = program.scene, program.kinematics
    ctx = scene.context(request)
    filtered = scene.skipped_pairs(kin.adjacent_pairs())
    skip = {frozenset(p) for p in filtered}
    n = len(scene.solids)
    unfiltered = n * (n - 1) // 2 - len(filtered)
    times, Q = list(program.times), program.values
    solids = {s.path: s.solid for s in scene.solids}

    def wrap(it):
        return progress_bar(it, len(times), "cadlink plan", "step", progress)

    if results is None:
        results = plan_frames(solids, kin, times, Q, skip, ctx, request, progress=wrap)
    world = {b: W for b, W in kin.fk(Q).items() if b in solids} if times else {}
    moving = moving_bodies(world)
    run = PlanRun(scene, request.relative, ctx.tol.geometric, scene.size, filtered=filtered,
                  margin=request.margin,
                  tolerance_abs=request.tolerance_abs,
                  joints=list(kin.joint_names), values=Q, angles=program.angles,
                  units=dict(program.units),
                  link_transforms={b: world[b] for b in moving})
    for t, listed in zip(times, results, strict=True):
        run.frames.append(FrameResult(t, listed, unfiltered, unfiltered - len(listed)))
    run.closest = _closest_calls(run, solids, world) if closest else []
    if continuous and len(times) > 1:
        run.resolution = (float(resolution) if resolution is not None
                          else float(np.min(np.diff(times))) / 16.0)

        def seg_wrap(it):
            return progress_bar(it, len(times) - 1, "cadlink plan --continuous", "segment",
                                progress)

        run.segments = certify_motion(solids, kin, times, Q, skip, ctx, run.resolution,
                                      progress=seg_wrap)
    return run


def step_results(program: Program, start: int, stop: int,
                 request: CollisionRequest | None = None) -> list:
    """The pair results of steps ``start .. stop - 1`` of a program, as
    :func:`plan` computes them (same context, filters and request), for
    splitting a long program into chunks."""
    request = request or CollisionRequest()
    scene, kin = program.scene, program.kinematics
    ctx = scene.context(request)
    skip = {frozenset(p) for p in scene.skipped_pairs(kin.adjacent_pairs())}
    solids = {s.path: s.solid for s in scene.solids}
    return plan_frames(solids, kin, program.times[start:stop], program.values[start:stop],
                       skip, ctx, request)


def _closest_calls(run: PlanRun, solids, world) -> list[ClosestCall]:
    colliding = set(run.colliding_pairs())
    moving = set(run.link_transforms)
    seen: dict[tuple[str, str], list[int]] = {}
    for k, f in enumerate(run.frames):
        for p in f.pairs:
            if (p.a, p.b) not in colliding and (p.a in moving or p.b in moving):
                seen.setdefault((p.a, p.b), []).append(k)

    def pose(name: str, k: int):
        return step_pose(world[name][k]) if name in world else solids[name].pose

    out = []
    for (a, b), steps in seen.items():
        best = None
        if run.margin is not None:
            # the least exact distance over the listed steps (detector.distance)
            d, k = min((p.distance, k) for k in steps for p in run.frames[k].pairs
                       if (p.a, p.b) == (a, b))
            out.append(ClosestCall(a, b, d, None, None, run.frames[k].time, len(steps)))
            continue
        if solids[a].convex is not None and solids[b].convex is not None:
            for k in steps:
                bounds = clearance(solids[a], solids[b], pose(a, k), pose(b, k))
                if bounds is not None and (best is None or bounds[1] < best[1][1]):
                    best = (k, bounds)
        if best is None:
            out.append(ClosestCall(a, b, None, None, None, None, len(steps)))
        else:
            k, (lo, up) = best
            out.append(ClosestCall(a, b, 0.5 * (lo + up), lo, up, run.frames[k].time,
                                   len(steps)))
    out.sort(key=lambda c: (c.clearance is None,
                            c.clearance if c.clearance is not None else -c.steps, c.a, c.b))
    return out


def plan_report(run: PlanRun, trajectory_file: str | None = None) -> dict:
    """The JSON report of a plan: :func:`cadlink.report.report` (one frame per
    step), each frame with its time code (``timeCode``, the layer's time:
:attr:`PlanRun.time_codes`) and joint values, plus a ``plan`` section."""
    out = report(run)
    out["command"] = "plan"
    for f, q, code in zip(out["frames"], run.values, run.time_codes, strict=True):
        f["timeCode"] = code
        f["joints"] = {j: float(v) for j, v in zip(run.joints, q, strict=True)}
    if run.segments is not None:
        # the motion from each step to the next one
        for f, seg in zip(out["frames"], run.segments, strict=False):
            f["segment"] = {"to": seg.t1, "certified": seg.certified,
                            "first_collision": seg.first_collision,
                            "pairs": [[a, b] for a, b in seg.pairs],
                            "samples": seg.samples}
    out["plan"] = {
        "trajectory": trajectory_file,
        "joints": list(run.joints),
        "angles": run.angles,
        "units": dict(run.units),
        "steps": len(run.frames),
        "first_collision_time": run.first_collision_time,
        "colliding_pairs": [
            {"a": s.a, "b": s.b, "first_time": s.first_time, "last_time": s.last_time,
             "steps": s.steps, "kinds": s.kinds, "touching": s.touching}
            for s in run.spans()],
        "closest_calls": [
            {"a": c.a, "b": c.b, "clearance": c.clearance, "clearance_lower": c.lower,
             "clearance_upper": c.upper, "time": c.time, "steps_listed": c.steps}
            for c in run.closest],
        "closest_calls_note": (
            "clearance: the exact minimum distance over the listed steps (--margin)"
            if run.margin is not None else
            "clearance: certified GJK distance bounds for convex pairs; null for other "
            "pairs, ranked by steps_listed (steps their hulls were not separated), which is "
            "not a distance (use --margin for exact distances)"),
        "moving_links": sorted(run.link_transforms),
    }
    if run.segments is not None:
        segs = run.segments
        out["plan"]["continuous"] = {
            "resolution": run.resolution,
            "segments": len(segs),
            "certified": sum(s.certified for s in segs),
            "with_collision": sum(s.first_collision is not None for s in segs),
            "uncertified": sum(not s.certified and s.first_collision is None for s in segs),
            "first_contact_time": run.first_contact_time,
        }
    return out
