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

Long programs. The summary is accumulated step by step
(:class:`PlanTally`), so :func:`plan` need not keep the steps
(``keep="none"``; ``"hits"`` keeps the colliding and near pairs the layer
needs) and a :class:`ReportStream` writes the JSON report frame by frame as
they are decided, byte for byte :func:`plan_report`'s: ``cadlink plan``'s
memory does not grow with the steps beyond the program's joint values.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, TextIO

import numpy as np

from cadlink.detector import CollisionRequest, CollisionResult
from cadlink.detector.gjk import clearance
from cadlink.detector.trajectories import (
    RESOLUTION,
    certify_motion,
    iter_plan_frames,
    moving_links,
    step_pose,
)
from cadlink.entities import Solid, Transform

from .checking import CheckRun, FrameResult, progress_bar, seconds_to_time_codes
from .program import Program
from .report import frame_dict, report

__all__ = ["KEEP", "ClosestCall", "PairClearance", "PairSpan", "PlanRun", "PlanTally",
           "ReportStream", "plan", "plan_document", "plan_frame", "plan_report", "step_results"]

#: what :func:`plan` keeps of each step: every frame, the colliding and near
#: pairs only (what the annotated layer needs), or nothing (the tally only)
KEEP = ("all", "hits", "none")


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
class PairClearance:
    """A pair's certified distance against time (``--margin``): at each step
    where the broad phase listed it, ``lower <= distance <= upper`` (both 0
    when colliding). At the other steps its bounds were separated by more
    than the margin, so the distance exceeded it there."""

    a: str
    b: str
    times: list[float] = field(default_factory=list)
    lower: list[float] = field(default_factory=list)
    upper: list[float] = field(default_factory=list)

    @property
    def least(self) -> float:
        """The least certified upper bound over the steps (the closest the
        pair is known to come)."""
        return min(self.upper, default=float("inf"))

    def as_list(self) -> list[dict]:
        """``[{time, lower, upper}]`` (JSON: an unbounded ``upper`` is null)."""
        return [{"time": t, "lower": lo, "upper": up if np.isfinite(up) else None}
                for t, lo, up in zip(self.times, self.lower, self.upper, strict=True)]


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


class PlanTally:
    """What a plan's report and summary say of its steps, accumulated step
    by step (:meth:`add`), so that no step's pairs need be kept: the pairs
    checked and culled, the colliding spans, the first collision time, the
    near pairs and the closest calls (their clearances computed at the
    steps they are listed, as long as they have not collided)."""

    def __init__(self, solids: dict[str, Solid], moving, margin: float | None,
                 closest: bool = True) -> None:
        self.steps = 0
        self.pairs_checked = 0
        self.pairs_culled = 0
        self.first_collision_time: float | None = None
        self._solids, self._moving = solids, set(moving)
        self._margin, self._closest = margin, closest
        self._spans: dict[tuple[str, str], PairSpan] = {}
        self._near: dict[tuple[str, str], list] = {}       # [count, time, result]
        self._calls: dict[tuple[str, str], ClosestCall] = {}
        self._series: dict[tuple[str, str], PairClearance] = {}

    def add(self, frame: FrameResult, pose: Callable[[str], Transform]) -> None:
        """Count one step: its frame and the world pose of each solid there."""
        self.steps += 1
        self.pairs_checked += frame.pairs_checked
        self.pairs_culled += frame.pairs_culled
        t = frame.time
        for p in frame.pairs:
            key = (p.a, p.b)
            if p.near:
                near = self._near.setdefault(key, [0, t, p])
                near[0] += 1
                if p.distance < near[2].distance:
                    near[1:] = [t, p]
            if self._margin is not None and (p.a in self._moving or p.b in self._moving):
                self._sample(key, t, p)
            if p.colliding:
                self._collide(key, t, p)
            elif self._closest and key not in self._spans and (
                    p.a in self._moving or p.b in self._moving):
                self._listed(key, t, p, pose)

    def _collide(self, key, t, p: CollisionResult) -> None:
        if self.first_collision_time is None:
            self.first_collision_time = t
        self._calls.pop(key, None)
        span = self._spans.get(key)
        if span is None:
            self._spans[key] = PairSpan(*key, t, t, 1, [p.kind], bool(p.touching))
            return
        span.last_time, span.steps = t, span.steps + 1
        if p.kind not in span.kinds:
            span.kinds = sorted([*span.kinds, p.kind])
        span.touching = span.touching and bool(p.touching)

    def _sample(self, key, t, p: CollisionResult) -> None:
        """One step of a pair's clearance timeline (its distance query)."""
        series = self._series.setdefault(key, PairClearance(*key))
        d = p.clearance
        series.times.append(t)
        series.lower.append(0.0 if d is None else float(d.lower))
        series.upper.append(0.0 if d is None else float(d.upper))

    def _listed(self, key, t, p: CollisionResult, pose) -> None:
        call = self._calls.setdefault(key, ClosestCall(*key, None, None, None, None, 0))
        call.steps += 1
        if self._margin is not None:
            # the least exact distance over the listed steps (detector.distance)
            if call.clearance is None or p.distance < call.clearance:
                call.clearance, call.time = p.distance, t
            return
        a, b = self._solids[p.a], self._solids[p.b]
        if a.convex is None or b.convex is None:
            return
        bounds = clearance(a, b, pose(p.a), pose(p.b))
        if bounds is not None and (call.upper is None or bounds[1] < call.upper):
            lo, up = bounds
            call.clearance, call.lower, call.upper, call.time = 0.5 * (lo + up), lo, up, t

    def spans(self) -> list[PairSpan]:
        """Each colliding pair's span, pairs sorted."""
        return [self._spans[k] for k in sorted(self._spans)]

    def nearest(self) -> dict[tuple[str, str], tuple[int, float | None, CollisionResult]]:
        """As :meth:`cadlink.checking.CheckRun.nearest`."""
        return {k: tuple(self._near[k]) for k in sorted(self._near)}

    def clearances(self) -> list[PairClearance]:
        """With a margin: the timeline of every pair with a moving link listed
        at some step, closest first (least upper bound, then names)."""
        return sorted(self._series.values(), key=lambda c: (c.least, c.a, c.b))

    def closest_calls(self) -> list[ClosestCall]:
        """The pairs with a moving link listed and never colliding: convex
        pairs (or, with a margin, all) by clearance, then the others by
        steps listed (decreasing)."""
        return sorted(self._calls.values(), key=lambda c: (
            c.clearance is None, c.clearance if c.clearance is not None else -c.steps, c.a, c.b))


@dataclass
class PlanRun(CheckRun):
    """The result of :func:`plan`: a :class:`CheckRun` with one frame per step.

    Attributes (beyond CheckRun's)
    ------------------------------
    joints : list of str
        The moving joints, in the order of ``values`` columns.
    values : ndarray (n, dof)
        Joint values per step.
    step_times : list of float
        The step times (seconds): :attr:`times`, whatever ``frames`` holds.
    moving : list of str
        The links that move along the program.
    link_transforms : dict of str -> ndarray (n, 4, 4)
        World matrices (column-vector convention) of the links that move,
        per step (empty when :func:`plan` keeps no frame).
    tally : PlanTally
        The summary of every step (counts, spans, near pairs): it holds
        whether ``frames`` holds every step, its listed hits only, or none
        (:func:`plan`'s ``keep``).
    closest : list of ClosestCall
        Pairs with a moving link listed free at some step, never colliding:
        convex pairs by
        clearance first, then the others by steps listed (decreasing).
    segments : list of Segment or None
        With ``continuous``: the motion between consecutive steps, certified
        or with its first collision (:func:`detector.trajectories.certify_motion`).
    resolution : float or None
        The time resolution of the continuous check: a first contact (or
        first time within the margin) is found to it.
    angles, units
        The program's :attr:`~cadlink.program.Program.angles` and
        :attr:`~cadlink.program.Program.units` (the values are in degrees
        and stage units whatever they were).
    """

    joints: list[str] = field(default_factory=list)
    values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    step_times: list[float] = field(default_factory=list)
    moving: list[str] = field(default_factory=list)
    link_transforms: dict[str, np.ndarray] = field(default_factory=dict)
    tally: PlanTally | None = None
    closest: list[ClosestCall] = field(default_factory=list)
    segments: list | None = None
    resolution: float | None = None
    angles: str | None = None
    units: dict[str, str] = field(default_factory=dict)
    in_seconds: ClassVar[bool] = True       # step times are the trajectory's seconds

    @property
    def times(self) -> list[float]:
        """The step times (seconds)."""
        return self.step_times

    @property
    def pairs_checked(self) -> int:
        """Unfiltered pairs summed over the steps."""
        return self.tally.pairs_checked

    @property
    def pairs_culled(self) -> int:
        """Pairs separated by bounds summed over the steps."""
        return self.tally.pairs_culled

    @property
    def colliding_count(self) -> int:
        """The number of pairs colliding at some step."""
        return len(self.tally.spans())

    @property
    def first_collision_time(self) -> float | None:
        """The first step time with a collision."""
        return self.tally.first_collision_time

    def nearest(self) -> dict[tuple[str, str], tuple[int, float | None, CollisionResult]]:
        """Each near pair -> steps near, and the time and result of its least distance."""
        return self.tally.nearest()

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
        return self.first_collision_time is not None or any(
            s.first_collision is not None for s in self.segments or ())

    def spans(self) -> list[PairSpan]:
        """Each colliding pair with its first and last colliding step time."""
        return self.tally.spans()


def plan(program: Program, request: CollisionRequest | None = None, progress: bool = True,
         closest: bool = True, continuous: bool = False, resolution: float | None = None,
         results: list | None = None, keep: str = "all",
         on_frame: Callable[[PlanRun, int, FrameResult], object] | None = None) -> PlanRun:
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
        Certify the motion between steps too (conservative advancement,
        :func:`detector.trajectories.certify_motion`): each segment is
        certified, or gets its first contact to the time ``resolution``
        (seconds; default :data:`~detector.trajectories.RESOLUTION`, 1e-6),
        or is reported uncertified where the bounds could not decide; with
        a margin, the motion is certified farther apart than it and the
        first time within it is found too.
    results : list, optional
        The per-step pair results already computed (:func:`step_results`
        on chunks of the steps, by ``cadlink batch``); the run is assembled
        from them.
    keep : {"all", "hits", "none"}
        What ``run.frames`` keeps of each step: its frame (and the links'
        transforms: :func:`plan_report` and the layer need them), its
        colliding and near pairs only (enough for the annotated layer), or
        nothing — memory then does not grow with the steps beyond the
        program's joint values; the summary (:attr:`PlanRun.tally`) is
        complete either way.
    on_frame : callable, optional
        Called as ``on_frame(run, k, frame)`` with each step's whole frame
        as it is decided (e.g. a :class:`ReportStream`); ``run.segments``
        is already set then.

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
    if keep not in KEEP:
        raise ValueError(f"keep must be one of {KEEP} (got {keep!r})")
    request = request or CollisionRequest()
    scene, kin = program.scene, program.kinematics
    ctx = scene.context(request)
    filtered = scene.skipped_pairs(kin.adjacent_pairs())
    skip = {frozenset(p) for p in filtered}
    n = len(scene.solids)
    unfiltered = n * (n - 1) // 2 - len(filtered)
    times, Q = list(program.times), program.values
    solids = {s.path: s.solid for s in scene.solids}
    moving = moving_links(kin, Q, solids) if times else []
    run = PlanRun(scene, request.relative, ctx.tol.geometric, scene.size, filtered=filtered,
                  margin=request.margin, tolerance_abs=request.tolerance_abs,
                  joints=list(kin.joint_names), values=Q, angles=program.angles,
                  units=dict(program.units), step_times=times, moving=moving,
                  tally=PlanTally(solids, moving, request.margin, closest))
    if continuous and len(times) > 1:
        run.resolution = float(resolution) if resolution is not None else RESOLUTION

        def seg_wrap(it):
            return progress_bar(it, len(times) - 1, "cadlink plan --continuous", "segment",
                                progress)

        run.segments = certify_motion(solids, kin, times, Q, skip, ctx, run.resolution,
                                      progress=seg_wrap, margin=request.margin)
    world = ({b: W for b, W in kin.fk(Q).items() if b in solids}
             if times and (keep != "none" or results is not None) else {})
    run.link_transforms = {b: world[b] for b in moving} if keep != "none" else {}
    for k, (t, (listed, pose)) in enumerate(zip(times, _steps(program, solids, skip, ctx,
                                                               request, progress, results,
                                                               world), strict=True)):
        frame = FrameResult(t, listed, unfiltered, unfiltered - len(listed))
        run.tally.add(frame, pose)
        if on_frame is not None:
            on_frame(run, k, frame)
        if keep == "all":
            run.frames.append(frame)
        elif keep == "hits":
            run.frames.append(FrameResult(t, [p for p in listed if p.colliding or p.near],
                                          frame.pairs_checked, frame.pairs_culled))
    run.closest = run.tally.closest_calls() if closest else []
    return run


def _steps(program: Program, solids, skip, ctx, request, progress: bool, results, world):
    """Per step, its listed pairs and the world pose of a solid by name:
    decided here (:func:`iter_plan_frames`) or the ``results`` given."""
    if results is None:
        def wrap(it):
            return progress_bar(it, len(program.times), "cadlink plan", "step", progress)

        for listed, poses in iter_plan_frames(solids, program.kinematics, program.times,
                                              program.values, skip, ctx, request,
                                              progress=wrap):
            yield listed, poses.__getitem__
        return
    for k, listed in enumerate(results):
        def pose(name: str, k: int = k) -> Transform:
            return step_pose(world[name][k]) if name in world else solids[name].pose

        yield listed, pose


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
    return [listed for listed, _ in iter_plan_frames(
        solids, kin, program.times[start:stop], program.values[start:stop], skip, ctx,
        request)]


def plan_document(run: PlanRun, trajectory_file: str | None = None) -> dict:
    """The JSON report of a plan without its frames (``frames`` is empty):
    :func:`cadlink.report.report` and the ``plan`` section, from the run's
    tally."""
    out = report(run, frames=False)
    out["command"] = "plan"
    # the first contact along the motion: between steps too with --continuous
    out["summary"]["first_collision_time"] = run.first_contact_time
    out["plan"] = {
        "trajectory": trajectory_file,
        "joints": list(run.joints),
        "angles": run.angles,
        "units": dict(run.units),
        "steps": len(run.times),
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
        "moving_links": sorted(run.moving),
    }
    if run.margin is not None:
        out["plan"]["clearances"] = [{"a": c.a, "b": c.b, "clearance": c.as_list()}
                                     for c in run.tally.clearances()]
    if run.segments is not None:
        segs = run.segments
        out["plan"]["continuous"] = {
            "resolution": run.resolution,
            "segments": len(segs),
            "certified": sum(s.certified for s in segs),
            "with_collision": sum(s.first_collision is not None for s in segs),
            "uncertified": sum(s.status == "uncertified" for s in segs),
            "first_contact_time": run.first_contact_time,
            "near": sum(s.first_near is not None for s in segs),
            "first_near_time": min((s.first_near for s in segs if s.first_near is not None),
                                   default=None),
            "samples": sum(s.samples for s in segs),
        }
    return out


def plan_frame(run: PlanRun, k: int, frame: FrameResult) -> dict:
    """Step ``k`` of a plan's report: :func:`cadlink.report.frame_dict`
    with its time code (``timeCode``, the layer's time), joint values and,
    with the continuous check, the motion to the next step (``segment``)."""
    out = frame_dict(frame, run.scene)
    out["timeCode"] = seconds_to_time_codes(run.scene, [frame.time])[0]
    out["joints"] = {j: float(v) for j, v in zip(run.joints, run.values[k], strict=True)}
    if run.segments is not None and k < len(run.segments):
        seg = run.segments[k]
        out["segment"] = {"to": seg.t1, "certified": seg.certified,
                          "first_collision": seg.first_collision,
                          "pairs": [[a, b] for a, b in seg.pairs],
                          "samples": seg.samples, "status": seg.status,
                          "first_near": seg.first_near,
                          "near_pairs": [[a, b] for a, b in seg.near_pairs],
                          "uncertified": [{"a": a, "b": b, "from": t0, "to": t1}
                                          for a, b, t0, t1 in seg.uncertified]}
    return out


def plan_report(run: PlanRun, trajectory_file: str | None = None) -> dict:
    """The JSON report of a plan: :func:`cadlink.report.report` (one frame per
    step), each frame with its time code (``timeCode``, the layer's time:
:attr:`PlanRun.time_codes`) and joint values, plus a ``plan`` section.
    Needs every frame (:func:`plan` with ``keep="all"``); a long program's
    report is written frame by frame by a :class:`ReportStream`."""
    if len(run.frames) != len(run.times):
        raise ValueError("plan_report needs every frame of the run (plan(keep='all')); "
                         "write a long program's report with a ReportStream")
    out = plan_document(run, trajectory_file)
    out["frames"] = [plan_frame(run, k, f) for k, f in enumerate(run.frames)]
    return out


def _dumps(data) -> str:
    return json.dumps(data, indent=2, allow_nan=False)


class ReportStream:
    """A plan's JSON report written to ``fh`` frame by frame, as :func:`plan`
    decides them (its ``on_frame``), then :meth:`finish`-ed with the
    summary: the text is byte for byte ``json.dumps(plan_report(run),
    indent=2) + "\n"`` (strict JSON: no NaN), and no frame is kept."""

    _FRAMES = '\n  "frames": []'

    def __init__(self, fh: TextIO, trajectory_file: str | None = None) -> None:
        self._fh, self._file, self._count = fh, trajectory_file, 0

    def _parts(self, run: PlanRun) -> tuple[str, str]:
        """The report's text before and after its (empty) frames list."""
        head, _, tail = (_dumps(plan_document(run, self._file)) + "\n").partition(self._FRAMES)
        return head, tail

    def __call__(self, run: PlanRun, k: int, frame: FrameResult) -> None:
        """Write step ``k``'s frame (after the report's head, at the first)."""
        if self._count == 0:
            self._fh.write(self._parts(run)[0] + self._FRAMES[:-1])
        self._fh.write(("," if self._count else "") + "\n    "
                       + _dumps(plan_frame(run, k, frame)).replace("\n", "\n    "))
        self._count += 1

    def finish(self, run: PlanRun) -> None:
        """Close the frames list and write the rest of the report."""
        head, tail = self._parts(run)
        self._fh.write("\n  ]" if self._count else head + self._FRAMES)
        self._fh.write(tail)
