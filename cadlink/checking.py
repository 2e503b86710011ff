"""Checking a scene over time: the engine of ``cadlink check``.

:func:`check` poses a :class:`~cadlink.scene.Scene`'s solids at each
requested time code, runs the detector's pair pipeline on them
(:func:`detector.queries.check_scene`: broad phase on the hulls' world
boxes, hull culling, then the exact algorithms, as a
:class:`~detector.core.CollisionRequest` asks) and keeps, per frame, the
pairs the broad phase could not separate — colliding or not.
:mod:`cadlink.report` turns the result into the contract's JSON report and
:mod:`cadlink.layer` into an annotated USD layer.

Tolerance
---------
The contract's tolerance is *relative*: ``CollisionRequest.tolerance``
(default ``entities.TOL.geometric``, 1e-9) replaces the geometric tolerance
of :class:`entities.Tolerance` and is then scaled, as everywhere in the
detector, for each pair by the larger of its two solids' sizes
(:attr:`entities.Solid.size`, the largest edge of a solid's box in its own
frame; :meth:`detector.Context.pair`), or replaced by an absolute one
(``CollisionRequest.tolerance_abs``, ``--tolerance-abs``). The sizes do not
depend on the poses, so one context serves every frame, and the verdicts do
not change when the scene is moved rigidly or scaled, nor when a solid is
added far away.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

from tqdm import tqdm

from cadlink.detector import CollisionRequest, CollisionResult, check_scene

from .scene import Scene, load_scene

__all__ = ["CheckRun", "FrameResult", "check", "progress_bar", "seconds_to_time_codes"]


def progress_bar(items: Iterable, total: int, desc: str, unit: str, show: bool) -> Iterable:
    """``items`` with a progress bar on standard error when ``show`` and
    there are more than ten, and only on a terminal (never in logs)."""
    if not show or total <= 10:
        return items
    return tqdm(items, total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                disable=None)


def seconds_to_time_codes(scene: Scene, seconds: Iterable[float]) -> list[float]:
    """Times in seconds (a robot program's steps) as time codes of the
    scene's stage: seconds x its ``timeCodesPerSecond`` (USD's 24 when the
    stage authors none), so a viewer plays them at the source's rate."""
    rate = float(scene.stage.GetTimeCodesPerSecond())
    return [float(t) * rate for t in seconds]


@dataclass
class FrameResult:
    """The verdicts at one time code.

    Attributes
    ----------
    time : float or None
        The time code (None: the stage's default time).
    pairs : list of CollisionResult
        Every unfiltered pair the broad phase could not separate by bounds,
        colliding or not, sorted by ``(a, b)`` with ``a < b``.
    pairs_checked : int
        Unfiltered pairs of solids (all of them are decided at this frame).
    pairs_culled : int
        Of those, the pairs separated by bounds (not listed: free).
    """

    time: float | None
    pairs: list[CollisionResult]
    pairs_checked: int
    pairs_culled: int

    @property
    def colliding(self) -> list[CollisionResult]:
        """The colliding pairs of this frame."""
        return [p for p in self.pairs if p.colliding]


@dataclass
class CheckRun:
    """The result of :func:`check`: one :class:`FrameResult` per time code.

    Attributes
    ----------
    scene : Scene
    tolerance : float
        The relative geometric tolerance used (before scaling).
    geometric : float
        The largest pair's absolute geometric tolerance in stage units: each
        pair's own is ``tolerance`` times the larger of its two solids' sizes
        (:attr:`entities.Solid.size`), or ``tolerance_abs``.
    scale : float
        The largest solid's size (``geometric / tolerance`` unless the
        tolerance is absolute).
    tolerance_abs : float or None
        The absolute tolerance of every pair, when one was asked for.
    frames : list of FrameResult
    filtered : list of (str, str)
        The filtered pairs among the scene's solids, ``a < b``, sorted.
    margin : float or None
        The safety margin (stage units) when one was asked for: listed pairs
        then carry their exact distance, and free pairs closer than it are
        ``near``.
    """

    scene: Scene
    tolerance: float
    geometric: float
    scale: float
    frames: list[FrameResult] = field(default_factory=list)
    filtered: list[tuple[str, str]] = field(default_factory=list)
    margin: float | None = None
    tolerance_abs: float | None = None

    @property
    def times(self) -> list[float | None]:
        """The checked time codes, in order."""
        return [f.time for f in self.frames]

    in_seconds: ClassVar[bool] = False      # check's times are the stage's time codes

    @property
    def time_codes(self) -> list[float | None]:
        """The checked times as time codes of the scene's stage, the times of
        the annotated layer: ``check``'s times are time codes already; a
        plan's (:attr:`in_seconds`) are seconds, x ``timeCodesPerSecond``."""
        if not self.in_seconds:
            return self.times
        return seconds_to_time_codes(self.scene, self.times)

    @property
    def pairs_checked(self) -> int:
        """Unfiltered pairs summed over the frames."""
        return sum(f.pairs_checked for f in self.frames)

    @property
    def pairs_culled(self) -> int:
        """Pairs separated by bounds summed over the frames."""
        return sum(f.pairs_culled for f in self.frames)

    @property
    def colliding(self) -> bool:
        """Whether any pair collides at any checked time."""
        return any(f.colliding for f in self.frames)

    def colliding_pairs(self) -> dict[tuple[str, str], list[tuple[float | None,
                                                                  CollisionResult]]]:
        """Each pair colliding at some checked time -> its ``(time, result)``
        at every colliding time, in frame order (pairs sorted)."""
        out: dict[tuple[str, str], list] = {}
        for f in self.frames:
            for p in f.colliding:
                out.setdefault((p.a, p.b), []).append((f.time, p))
        return dict(sorted(out.items()))

    @property
    def colliding_count(self) -> int:
        """The number of pairs colliding at some checked time."""
        return len(self.colliding_pairs())

    @property
    def first_collision_time(self) -> float | None:
        """The first checked time with a collision (None when there is none,
        or when it is the default time)."""
        for f in self.frames:
            if f.colliding:
                return f.time
        return None

    def near_pairs(self) -> dict[tuple[str, str], list[tuple[float | None,
                                                             CollisionResult]]]:
        """Each pair that is near (free, closer than the margin) at some
        checked time -> its ``(time, result)`` at those times."""
        out: dict[tuple[str, str], list] = {}
        for f in self.frames:
            for p in f.pairs:
                if p.near:
                    out.setdefault((p.a, p.b), []).append((f.time, p))
        return dict(sorted(out.items()))

    def nearest(self) -> dict[tuple[str, str], tuple[int, float | None, CollisionResult]]:
        """Each near pair (:meth:`near_pairs`) -> the number of times it is
        near, and the time and result of its least distance (the first such
        time on ties)."""
        return {pair: (len(hits), *min(hits, key=lambda h: h[1].distance))
                for pair, hits in self.near_pairs().items()}

    def collides_with(self) -> dict[str, list[str]]:
        """Each solid path -> the solids it collides with at any checked time."""
        out: dict[str, set[str]] = {s.path: set() for s in self.scene.solids}
        for a, b in self.colliding_pairs():
            out.setdefault(a, set()).add(b)
            out.setdefault(b, set()).add(a)
        return {k: sorted(v) for k, v in out.items()}


def check(scene: Scene | str, times: Sequence[float | None] | None = None,
          request: CollisionRequest | None = None, progress: bool = True) -> CheckRun:
    """Check every unfiltered pair of the scene's solids at each time code.

    Parameters
    ----------
    scene : Scene or str
        A loaded scene or the path of one (:func:`cadlink.load_scene`).
    times : sequence of float or None, optional
        Time codes to check, in order (None: the default time; default:
        the default time only).
    request : CollisionRequest, optional
        Relative tolerance (scaled by each pair's size, see the module docs),
        resolution, curves, first_only, and the safety margin in stage
        units (listed pairs then carry their distance query, free ones
        closer than it are ``near``).
    progress : bool
        A progress bar on a terminal when there are more than ten frames.

    Returns
    -------
    CheckRun

    Examples
    --------
    >>> import cadlink
    >>> run = cadlink.check(cadlink.sample_path("die_set.usda"))
    >>> run.colliding
    False
    """
    if isinstance(scene, str) or hasattr(scene, "__fspath__"):
        scene = load_scene(str(scene))
    request = request or CollisionRequest()
    ctx = scene.context(request)
    filtered = scene.skipped_pairs()
    n = len(scene.solids)
    unfiltered = n * (n - 1) // 2 - len(filtered)
    run = CheckRun(scene, request.relative, ctx.tol.geometric, scene.size, filtered=filtered,
                   margin=request.margin, tolerance_abs=request.tolerance_abs)
    frames = list(times) if times else [None]
    for t in progress_bar(frames, len(frames), "cadlink check", "frame", progress):
        listed = check_scene(scene.posed(t), filtered, request, ctx)
        run.frames.append(FrameResult(None if t is None else float(t), listed, unfiltered,
                                      unfiltered - len(listed)))
    return run
