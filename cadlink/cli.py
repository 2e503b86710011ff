"""The ``cadlink`` command line."""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import TextIO

import numpy as np
import trimesh

from cadlink.detector import CollisionRequest
from cadlink.detector.trajectories import moving_bodies
from cadlink.entities import CadlinkError, SceneError

from . import __version__
from .batch import batch_report, load_manifest, run_batch, stderr_bar
from .bundled import sample_path
from .checking import check
from .crossvalidation import (
    baseline_changes,
    crossval,
    crossval_layer,
    crossval_report,
    plot,
    trajectory_poses,
)
from .io import Outputs, validate_outputs
from .layer import annotated_layer, sample_copy, stage_layer
from .meshfiles import solid_triangles, surface_text
from .planning import ReportStream, plan
from .program import Program, load_program
from .report import report
from .scene import Scene, load_scene
from .step import import_step, write_usd
from .timeline import plot_clearance
from .trajectory import ANGLES, MAX_STEPS, count_text, step_count
from .usd import EXACT_VOLUME


def _finite(text: str) -> float:
    """argparse type: a finite number (a time code)."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not np.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a finite number (got {text})")
    return x


def _positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    if _finite(text) <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 (got {text})")
    return float(text)


def _relative(text: str) -> float:
    """argparse type: a relative tolerance, a number in (0, 1)."""
    x = _positive(text)
    if x >= 1:
        raise argparse.ArgumentTypeError(f"a relative tolerance is a number in (0, 1) "
                                         f"(got {text})")
    return x


def _describe(args: argparse.Namespace) -> int:
    """Print the exact model of the bundled sample solids (``shapes.usda``)
    and check their meshes against the exact volumes authored there; or of
    a SCENE's solids, its mesh shapes listed (exit 0: a scene's meshes may
    be open by design)."""
    bundled = args.scene is None
    path = str(sample_path("shapes.usda")) if bundled else args.scene
    scene = load_scene(path, allow_incomplete=args.allow_incomplete)
    tol = args.chord
    out = _stream(args)
    _incomplete_summary(scene, out)
    what = "bundled sample solids" if bundled else f"solids of {path}"
    print(f"cadlink {__version__}: {what}, tessellated at chordal tolerance {tol:g} (mesh "
          "solids: their own triangles)", file=out)
    head = (f"{'solid':14s} {'+ent':>4s} {'-ent':>4s} {'type I/II':>9s}  "
            f"{'world box (min .. max)':40s} {'faces':>7s} {'tight':>5s} "
            f"{'mesh vol':>10s} {'exact vol':>10s} {'rel err':>9s} {'ms':>6s}")
    print(head, file=out)
    print("-" * len(head), file=out)
    ok = True
    for s, solid in zip(scene.solids, scene.posed(), strict=True):
        prim = scene.stage.GetPrimAtPath(s.path)
        attr = prim.GetAttribute(EXACT_VOLUME) if prim else None
        volume = attr.Get() if attr else None
        if volume is None and bundled:
            raise SceneError("the sample solid has no exact volume", scene.file, s.path,
                             EXACT_VOLUME)
        t0 = time.perf_counter()
        if solid.mesh_only:       # its own triangles: no tessellation
            mesh = trimesh.Trimesh(*solid_triangles(solid), process=False)
            mesh.apply_transform(solid.pose.as_matrix())
        else:
            mesh = solid.tessellate(tol)
        ms = 1e3 * (time.perf_counter() - t0)
        lo, hi = solid.bounds()
        kinds = [e.kind for e in solid.positives]
        box = f"{np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()}"
        exact = (f"{volume:10.6f} {(mesh.volume - volume) / volume:9.2e}" if volume
                 else f"{'-':>10s} {'-':>9s}")
        ok &= bool(mesh.is_watertight)
        print(f"{s.path.rsplit('/', 1)[-1]:14s} {len(solid.positives):4d} "
              f"{len(solid.negatives):4d} {kinds.count('I'):4d}/{kinds.count('II'):<4d}  "
              f"{box:40s} {len(mesh.faces):7d} {'yes' if mesh.is_watertight else 'NO':>5s} "
              f"{mesh.volume:10.6f} {exact} {ms:6.0f}", file=out)
    _mesh_summary(scene, out, every=True)
    return 0 if ok or not bundled else 1


class _Null:
    """A stream that drops what is written (``--quiet``)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


def _stream(args: argparse.Namespace):
    """Where the summary goes: nowhere with ``--quiet``, standard error when
    the JSON report goes to standard output, else standard output."""
    if args.quiet:
        return _Null()
    return sys.stderr if getattr(args, "json", None) == "-" else sys.stdout


def _request(args: argparse.Namespace, scene: Scene) -> CollisionRequest:
    """The collision request of ``--tolerance`` and ``--margin`` (metres,
    in the scene's stage units)."""
    return CollisionRequest(tolerance=args.tolerance, tolerance_abs=args.tolerance_abs,
                            margin=scene.stage_length(getattr(args, "margin", None)))


def _progress(args: argparse.Namespace) -> bool:
    return not (args.no_progress or args.quiet)


def _incomplete_summary(scene, out) -> None:
    """First of every summary: what could not be read (``--allow-incomplete``)."""
    if not scene.incomplete:
        return
    n = len(scene.incomplete)
    print(f"INCOMPLETE INPUT: {n} omission{'s' if n != 1 else ''} (--allow-incomplete); "
          "verdicts involving these solids are decided on what was read:", file=out)
    for r in scene.incomplete:
        print(f"  {r}", file=out)


def _mesh_summary(scene, out, every: bool = False) -> None:
    """The scene's triangle-mesh shapes: how many, the physics
    approximations they author (counted), and a line for each one checked
    as a surface (open or non-manifold: no containment) or with degenerate
    triangles dropped or self-intersections; ``every``: a line for each."""
    shapes = scene.mesh_shapes
    if not shapes:
        return
    surfaces = sum(not m.closed for m in shapes)
    print(f"{len(shapes)} mesh shape{'s' if len(shapes) != 1 else ''} "
          f"({sum(m.triangles for m in shapes)} triangles, checked exactly as authored)"
          + (f"; {surfaces} checked as a surface" if surfaces else ""), file=out)
    approx = Counter(m.approximation for m in shapes if m.approximation not in (None, "none"))
    if approx:
        said = ", ".join(f"{n} {a}" for a, n in sorted(approx.items()))
        print(f"  physics:approximation authored ({said}): a physics engine would check "
              "that instead; cadlink checks the triangles", file=out)
    for m in shapes:
        if every or not m.closed or m.dropped or m.self_intersections:
            print(f"  {surface_text(m)}", file=out)


def _frames(text: str) -> tuple[float, float, float]:
    """argparse type: ``START:END:STEP``, checked (the frames themselves are
    made by :func:`_frame_times`, against ``--max-steps``)."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        start, end, step = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:END:STEP, numbers (got {text!r})") from None
    if not all(np.isfinite([start, end, step])) or step <= 0 or end < start:
        raise argparse.ArgumentTypeError(
            f"need START <= END and STEP > 0, all finite (got {text!r})")
    return start, end, step


def _frame_times(frames: tuple[float, float, float], max_steps: int) -> list[float]:
    """``--frames START:END:STEP`` -> START, START+STEP, ... up to END
    inclusive, refused before they are made when there are more than
    ``max_steps``."""
    start, end, step = frames
    n = step_count(start, end, step)
    if n > max_steps:
        raise SceneError(f"--frames {start:g}:{end:g}:{step:g} gives {count_text(n)} frames, "
                         f"more than the step limit {max_steps:,} (see --max-steps)")
    return [start + k * step for k in range(int(n))]


def _count(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {n})")
    return n


def _tolerance_text(run) -> str:
    """The geometric tolerance of a run, as the summary says it."""
    if run.tolerance_abs is not None:
        return f"tolerance {run.tolerance_abs:g} (absolute, every pair)"
    return (f"tolerance {run.tolerance:g} x each pair's size (at most {run.geometric:.3g}, "
            "for the largest solid)")


def _fmt_time(t: float | None) -> str:
    return "default" if t is None else f"{t:g}"


def _summary(run, scene_label: str, out) -> None:
    """The readable summary of a check run."""
    _incomplete_summary(run.scene, out)
    times = run.times
    if len(times) == 1:
        when = f"time {_fmt_time(times[0])}"
    else:
        when = f"{len(times)} frames, times {_fmt_time(times[0])} .. {_fmt_time(times[-1])}"
    print(f"cadlink {__version__}: {scene_label}", file=out)
    print(f"{len(run.scene.solids)} solids, {len(run.filtered)} filtered pairs; {when}; "
          f"{_tolerance_text(run)}", file=out)
    _mesh_summary(run.scene, out)
    exact = run.pairs_checked - run.pairs_culled
    print(f"pairs checked {run.pairs_checked} (over all frames), culled by bounds "
          f"{run.pairs_culled}, decided exactly {exact}", file=out)
    _near_summary(run, out)
    pairs = run.colliding_pairs()
    if not pairs:
        print("no collision", file=out)
        return
    rows = [(a, b, "/".join(sorted({r.kind for _, r in hits})) +
             (" (touching)" if all(r.touching for _, r in hits) else ""),
             _fmt_time(hits[0][0]), str(len(hits)))
            for (a, b), hits in pairs.items()]
    head = ("solid a", "solid b", "kind", "first time", "frames")
    w = [max(len(r[i]) for r in [*rows, head]) for i in range(5)]
    print(f"{len(pairs)} colliding pair{'s' if len(pairs) != 1 else ''}:", file=out)
    for r in (head, *rows):
        print("  " + "  ".join(x.ljust(w[i]) if i < 3 else x.rjust(w[i])
                               for i, x in enumerate(r)), file=out)
    print(f"first collision at time {_fmt_time(run.first_collision_time)}", file=out)


def _near_summary(run, out) -> None:
    """With a safety margin: the pairs closer than it (free), nearest first."""
    if run.margin is None:
        return
    near = run.nearest()
    print(f"{len(near)} near pair{'s' if len(near) != 1 else ''} (free, closer than the "
          f"margin {run.margin:g})" + (":" if near else ""), file=out)
    rows = [(r.distance, a, b, t, n) for (a, b), (n, t, r) in near.items()]
    for d, a, b, t, n in sorted(rows, key=lambda r: r[0])[:10]:
        print(f"  {a}  {b}  distance {d:.6g} at time {_fmt_time(t)}; near at {n} "
              f"frame{'s' if n != 1 else ''}", file=out)


def _png(plot: str | None) -> None:
    """A ``--plot`` destination must be a PNG (matplotlib picks the format
    from the suffix)."""
    if plot is not None and Path(plot).suffix.lower() != ".png":
        raise SceneError("the plot is a PNG: give a FILE.png", file=plot)


def _outputs(args: argparse.Namespace, sources, plot: str | None = None) -> None:
    """Validate every output destination of a command, before any work
    (``sources``: the scene first, whose copy a layer over a bundled sample
    gets beside it, :func:`cadlink.layer.sample_copy`)."""
    json_file = args.json if getattr(args, "json", None) not in (None, "-") else None
    layer = getattr(args, "out", None)
    if layer is not None:
        sample_copy(sources[0], layer)
    validate_outputs(sources, layers=[layer] if layer is not None else [],
                     files=[f for f in (json_file, plot) if f is not None],
                     force=getattr(args, "force", False))


def _check(args: argparse.Namespace) -> int:
    """Check a scene for collisions; exit 0 free, 1 colliding, 2 bad input."""
    if args.scene is None:
        path = str(sample_path("die_set.usda"))
        label = f"no SCENE given: checking the bundled die set {path}"
    else:
        path = args.scene
        label = f"checking {path}"
    _outputs(args, [path])
    scene = load_scene(path, allow_incomplete=args.allow_incomplete)
    if args.all_times:
        times = list(scene.time_samples()) or [None]
    elif args.frames is not None:
        times = _frame_times(args.frames, args.max_steps)
    elif args.time is not None:
        times = [args.time]
    else:
        times = [None]
    run = check(scene, times, _request(args, scene), progress=_progress(args))
    with Outputs() as written:
        if args.out is not None:
            stage_layer(written, args.out, annotated_layer(scene, run, args.out), scene)
        text = _json_output(args, written, report(run))
    return _finish(args, written, text, lambda out: _summary(run, label, out),
                   1 if run.colliding else 0)


def _json_output(args: argparse.Namespace, written: Outputs, data: dict) -> str | None:
    """Stage the JSON report (``--json FILE``); the text for ``--json -``."""
    if args.json is None:
        return None
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    if args.json != "-":
        written.text(args.json, text)
    return text


def _finish(args: argparse.Namespace, written: Outputs, text: str | TextIO | None, summary,
            status: int) -> int:
    """Print the summary and what was written, and the JSON report on
    standard output for ``--json -`` (the summary then going to standard
    error; ``text``: the report, or a file holding it); return ``status``."""
    out = _stream(args)
    summary(out)
    for path in written.destinations:
        print(f"wrote {path}", file=out)
    if text is not None and args.json == "-":
        if isinstance(text, str):
            sys.stdout.write(text)
        else:
            text.seek(0)
            shutil.copyfileobj(text, sys.stdout)
        sys.stdout.flush()
    return status


def _plan_summary(run, scene_label: str, prog: Program, out) -> None:
    """The readable summary of a plan run."""
    _incomplete_summary(run.scene, out)
    times = run.times
    source = ("the scene's time samples" if prog.source == prog.scene.file
              else prog.source)
    joints = ", ".join(f"{j.rsplit('/', 1)[-1]} [{prog.units[j]}]" for j in run.joints)
    print(f"cadlink {__version__}: {scene_label}", file=out)
    print(f"trajectory {source}: {len(times)} steps, times {_fmt_time(times[0])} .. "
          f"{_fmt_time(times[-1])} s; joints {joints}", file=out)
    print(f"{len(run.scene.solids)} solids ({len(run.moving)} moving links), "
          f"{len(run.filtered)} filtered pairs; {_tolerance_text(run)}", file=out)
    _mesh_summary(run.scene, out)
    exact = run.pairs_checked - run.pairs_culled
    print(f"pairs checked {run.pairs_checked} (over all steps), culled by bounds "
          f"{run.pairs_culled}, decided exactly {exact}", file=out)
    spans = run.spans()
    if spans:
        rows = [(s.a, s.b, "/".join(s.kinds) + (" (touching)" if s.touching else ""),
                 f"{_fmt_time(s.first_time)} .. {_fmt_time(s.last_time)}", str(s.steps))
                for s in spans]
        head = ("solid a", "solid b", "kind", "colliding times", "steps")
        w = [max(len(r[i]) for r in [*rows, head]) for i in range(5)]
        print(f"{len(spans)} colliding pair{'s' if len(spans) != 1 else ''}:", file=out)
        for r in (head, *rows):
            print("  " + "  ".join(x.ljust(w[i]) if i < 4 else x.rjust(w[i])
                                   for i, x in enumerate(r)), file=out)
    else:
        print("no collision along the trajectory", file=out)
    _near_summary(run, out)
    if run.closest:
        print("closest calls (free pairs within the broad phase; clearance for convex "
              "pairs, else steps within bounds only):", file=out)
        for c in run.closest[:5]:
            what = (f"{'distance' if c.lower is None else 'clearance'} {c.clearance:.4g} at "
                    f"time {_fmt_time(c.time)}" if c.clearance is not None
                    else "no distance computed (use --margin)")
            print(f"  {c.a}  {c.b}  {what}; within bounds at {c.steps} step"
                  f"{'s' if c.steps != 1 else ''}", file=out)
    if run.segments is not None:
        segs = run.segments
        hits = [sg for sg in segs if sg.first_collision is not None]
        unproven = [sg for sg in segs if sg.status == "uncertified"]
        near = [sg for sg in segs if sg.first_near is not None]
        print(f"continuous (resolution {run.resolution:g} s): {sum(sg.certified for sg in segs)} "
              f"of {len(segs)} segments certified free, {len(hits)} with a collision between "
              f"steps, {len(unproven)} not proven"
              + (f", {len(near)} within the margin" if run.margin is not None else ""),
              file=out)
        for sg in near[:5]:
            print(f"  {_fmt_time(sg.t0)} .. {_fmt_time(sg.t1)}: within the margin at "
                  f"{sg.first_near:.6f} (" + ", ".join(f"{a} {b}" for a, b in sg.near_pairs)
                  + ")", file=out)
        for sg in hits[:5]:
            print(f"  {_fmt_time(sg.t0)} .. {_fmt_time(sg.t1)}: first collision at "
                  f"{sg.first_collision:.6f} (" + ", ".join(f"{a} {b}" for a, b in sg.pairs)
                  + ")" + (f"; {len(sg.uncertified)} stretch(es) before it not proven free"
                           if sg.uncertified else ""), file=out)
        for sg in unproven[:5]:
            print(f"  {_fmt_time(sg.t0)} .. {_fmt_time(sg.t1)}: not proven for "
                  + ", ".join(f"{a} {b}" for a, b in sg.pairs[:3])
                  + (" ..." if len(sg.pairs) > 3 else ""), file=out)
    first = run.first_contact_time
    if first is not None:
        print(f"first collision at time {first:.6f}", file=out)


def _robot_input(args: argparse.Namespace, doing: str) -> tuple[str, str | None, str]:
    """The scene, the trajectory and the summary's label of ``plan`` and
    ``crossval``: the bundled robot cell and its program without a SCENE."""
    if args.scene is None:
        path = str(sample_path("robot_cell.usda"))
        return (path, args.trajectory or str(sample_path("robot_cell.csv")),
                f"no SCENE given: {doing} the bundled robot cell {path}")
    return args.scene, args.trajectory, f"{doing} {args.scene}"


def _plan(args: argparse.Namespace) -> int:
    """Check a robot program step by step; exit 0 free, 1 colliding, 2 bad input."""
    path, traj, label = _robot_input(args, "planning")
    _png(args.plot)
    if args.plot is not None and args.margin is None:
        raise SceneError("--plot draws the certified distances of a safety margin: give "
                         "--margin M too", file=args.plot)
    _outputs(args, [path, traj, Path(path).with_suffix(".csv")], plot=args.plot)
    prog = load_program(load_scene(path, allow_incomplete=args.allow_incomplete), traj,
                        args.dt, args.angles, max_steps=args.max_steps)
    json_file = args.json if args.json != "-" else None
    # the report is written frame by frame: to its temporary, or to a spool
    # copied to standard output at the end; no step is kept but, for the
    # layer, its hits
    with tempfile.TemporaryFile("w+") if args.json == "-" else nullcontext() as spool:
        with Outputs() as written:
            with written.stream(json_file) if json_file else nullcontext(spool) as sink:
                report = None if sink is None else ReportStream(sink, prog.source)
                run = plan(prog, _request(args, prog.scene), progress=_progress(args),
                           continuous=args.continuous, resolution=args.resolution,
                           keep="none" if args.out is None else "hits", on_frame=report)
                if report is not None:
                    report.finish(run)
            if args.out is not None:
                stage_layer(written, args.out, annotated_layer(prog.scene, run, args.out,
                                                               run.link_transforms), prog.scene)
            if args.plot is not None:
                written.file(args.plot, lambda tmp: plot_clearance(run, tmp), "plot")
        return _finish(args, written, spool, lambda out: _plan_summary(run, label, prog, out),
                       1 if run.colliding else 0)


def _tolerances(text: str) -> list[float]:
    """``1e-2,1e-3,1e-4`` -> chordal tolerances (numbers > 0)."""
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers > 0, got {text!r}") from None
    if not vals or any(not math.isfinite(v) or v <= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers > 0, got {text!r}")
    return vals


def _crossval_summary(run, label: str, changes, out) -> None:
    """The agreement table per tolerance and the disagreements."""
    _incomplete_summary(run.scene, out)
    counts = run.counts()
    n = sum(len(f.pairs) for f in run.frames)
    print(f"cadlink {__version__}: {label}", file=out)
    print(f"{len(run.scene.solids)} solids, {len(run.frames)} frame"
          f"{'s' if len(run.frames) != 1 else ''}, {n} pair verdicts listed "
          f"({sum(f.pairs_culled for f in run.frames)} culled by bounds); exact "
          f"{_tolerance_text(run)}", file=out)
    _mesh_summary(run.scene, out)
    exact = [p.exact_seconds for f in run.frames for p in f.pairs]
    head = ("tolerance", "agree", "mesh false +", "mesh false -", "skipped", "mesh ms",
            "build s")
    rows = []
    for t in run.tolerances:
        c = counts[t]
        ms = [m.seconds for f in run.frames for p in f.pairs for m in p.mesh
              if m.tolerance == t and m.cls != "skipped"]
        rows.append((f"{t:g}", str(c["agree"]), str(c["mesh_false_positive"]),
                     str(c["mesh_false_negative"]), str(c["skipped"]),
                     f"{1e3 * float(np.median(ms)):.2f}" if ms else "-",
                     f"{run.mesh_seconds.get(t, 0.0):.2f}"))
    w = [max(len(r[i]) for r in [*rows, head]) for i in range(len(head))]
    for r in (head, *rows):
        print("  " + "  ".join(x.rjust(w[i]) for i, x in enumerate(r)), file=out)
    if exact:
        print(f"exact verdict: {1e3 * float(np.median(exact)):.2f} ms per pair (median)",
              file=out)
    for sk in run.skipped:
        print(f"skipped: {sk['reason']}", file=out)
    shown = more = 0
    for f in run.frames:
        for p in f.pairs:
            bad = [m for m in p.mesh if m.cls not in ("agree", "skipped")]
            if not bad:
                continue
            if shown >= 10:
                more += 1
                continue
            shown += 1
            e = p.explain or {}
            why = (f"exact {p.exact.kind} at {_xyz(e.get('witness'))}" if p.exact.colliding
                   else f"exact clearance {e['clearance']:.3g}" if e.get("clearance") is not None
                   else "exact free")
            what = ", ".join(f"{m.tolerance:g}: {m.cls.replace('mesh_', '')}"
                             + (f" (volume {m.volume:.3g})" if m.cls == "mesh_false_positive"
                                else f" (meshes {m.gap:.3g} apart)" if m.gap is not None
                                else "") for m in bad)
            print(f"  t {_fmt_time(f.time)}  {p.a}  {p.b}: {why}; {what}", file=out)
    if more:
        print(f"  ... and {more} more disagreeing pair verdicts (see --json)", file=out)
    if changes is not None:
        print(f"{len(changes)} verdict{'s' if len(changes) != 1 else ''} changed since the "
              "baseline", file=out)
        for c in changes[:10]:
            print(f"  t {_fmt_time(c['time'])}  {c['a']}  {c['b']}  {c['tolerance']:g}: "
                  f"{c['was']['class']} -> {c['now']['class']}"
                  + (" (exact verdict changed)" if c["was"]["exact"] != c["now"]["exact"]
                     else ""), file=out)
    finest = min(run.tolerances)
    print(("everything agrees" if run.agrees else "mesh and exact verdicts disagree")
          + f" at the finest tolerance {finest:g}", file=out)


def _xyz(p) -> str:
    if p is None:
        return "?"
    p = np.asarray(p, float).reshape(-1)[:3]
    return "(" + ", ".join(f"{x:.4g}" for x in p) + ")"


def _crossval(args: argparse.Namespace) -> int:
    """Cross-validate meshes against the exact detector; exit 0 when all agree
    at the finest tolerance, 1 otherwise, 2 on bad input or nothing compared."""
    path, traj, label = _robot_input(args, "cross-validating")
    if traj is not None and (args.time is not None or args.all_times):
        raise SceneError("--trajectory sets the frames; do not combine it with --time or "
                         "--all-times", file=path)
    _png(args.plot)
    _outputs(args, [path, traj, args.baseline], plot=args.plot)
    baseline = None
    if args.baseline is not None:
        try:
            baseline = json.loads(Path(args.baseline).read_text())
        except (OSError, ValueError) as exc:
            raise SceneError(f"cannot read the baseline report: {exc}",
                             file=args.baseline) from None
        if not isinstance(baseline, dict) or not isinstance(baseline.get("frames"), list):
            raise SceneError("not a cadlink crossval report (no \"frames\" list)",
                             file=args.baseline)
    scene = load_scene(path, allow_incomplete=args.allow_incomplete)
    if not scene.solids:
        raise SceneError("no solid to cross-validate", file=path)
    poses, filtered, transforms = None, (), None
    if traj is not None:
        prog = load_program(scene, traj, args.dt, args.angles, max_steps=args.max_steps)
        times = prog.times
        poses = trajectory_poses(scene, prog.kinematics, prog.values)
        filtered = [tuple(p) for p in prog.kinematics.adjacent_pairs()]
        world = {b: W for b, W in prog.kinematics.fk(prog.values).items()
                 if b in {s.path for s in scene.solids}}
        transforms = {b: world[b] for b in moving_bodies(world)}
        label += f", trajectory {traj}"
    elif args.all_times:
        times = list(scene.time_samples()) or [None]
    elif args.time is not None:
        times = [args.time]
    else:
        times = [None]
    run = crossval(scene, args.chord, times, poses, filtered,
                   CollisionRequest(tolerance=args.tolerance, tolerance_abs=args.tolerance_abs),
                   progress=_progress(args))
    if run.agrees and not any(f.pairs for f in run.frames):
        # "everything agrees" would be vacuous (a skipped solid already exits 1)
        raise SceneError(f"nothing was compared: no pair of its {len(scene.solids)} solids "
                         "came within the broad phase at any frame (all filtered or culled "
                         "by bounds)", file=path)
    data = crossval_report(run)
    changes = None
    if baseline is not None:
        changes = baseline_changes(data, baseline)
        data["baseline"] = {"file": args.baseline, "changes": changes}
    with Outputs() as written:
        if args.plot is not None:
            written.file(args.plot, lambda tmp: plot(run, tmp), "plot")
        if args.out is not None:
            stage_layer(written, args.out, crossval_layer(scene, run, args.out, transforms),
                        scene)
        text = _json_output(args, written, data)
    return _finish(args, written, text, lambda out: _crossval_summary(run, label, changes, out),
                   0 if run.agrees else 1)


def _import_step(args: argparse.Namespace) -> int:
    """Import a STEP file into a USD scene; exit 0 every face mapped, 1 some
    face could not be mapped (written without it, and named), 2 bad input."""
    out_file = args.out or str(Path(args.step).with_suffix(".usda"))
    validate_outputs([args.step], layers=[out_file], force=args.force)   # before any work
    imp = import_step(args.step, args.tolerance)
    write_usd(imp, out_file, args.force)
    kinds = Counter(f.kind for s in imp.solids for f in s.faces)
    holes = sum(len(f.holes) for s in imp.solids for f in s.faces)
    out = _stream(args)
    print(f"cadlink {__version__}: imported {args.step}", file=out)
    print(f"{len(imp.solids)} solid{'s' if len(imp.solids) != 1 else ''}: "
          + ", ".join(s.path for s in imp.solids), file=out)
    print(f"{sum(kinds.values())} faces mapped (" + ", ".join(f"{n} {k}" for k, n
                                                         in sorted(kinds.items()))
          + f"), {holes} inner wires as negative entities, exactly; largest pcurve gap "
            f"closed {imp.deviation:.3g} m (mesh tolerance {imp.tolerance:g} m)", file=out)
    for msg in imp.unmapped:
        print(f"not mapped: {msg}", file=out)
    print(f"wrote {out_file}", file=out)
    return 1 if imp.unmapped else 0


def _batch(args: argparse.Namespace) -> int:
    """Many programs at once; exit 2 when a job failed (bad input), else 1 when
    some job collides, else 0."""
    jobs = load_manifest(args.manifest, allow_incomplete=args.allow_incomplete)
    _outputs(args, [args.manifest])
    results = run_batch(jobs, args.out_dir or ".", args.executor, args.workers, args.chunk,
                        args.scheduler, args.resume, stderr_bar if _progress(args) else None)

    def summary(out) -> None:
        omitted = sum(r.incomplete for r in results)
        if omitted:
            print(f"INCOMPLETE INPUT: {omitted} omissions over the jobs (--allow-incomplete); "
                  "see each job's report", file=out)
        print(f"cadlink {__version__}: batch {args.manifest}: {len(jobs)} jobs, executor "
              f"{args.executor}", file=out)
        head = ("job", "status", "frames", "first collision", "colliding pairs")
        rows = [(r.job.name, r.status, str(r.frames),
                 _fmt_time(r.first_collision_time) if r.first_collision_time is not None
                 else "-", str(len(r.colliding_pairs))) for r in results]
        w = [max(len(x[i]) for x in [*rows, head]) for i in range(5)]
        for r in (head, *rows):
            print("  " + "  ".join(x.ljust(w[i]) if i < 2 else x.rjust(w[i])
                                   for i, x in enumerate(r)), file=out)
        for r in results:
            if r.rerun:
                print(f"  {r.job.name}: ran again, not resumed: {r.rerun}", file=out)
            if r.error:
                print(f"  {r.job.name}: {r.error}", file=out)

    with Outputs() as written:
        text = _json_output(args, written, batch_report(args.manifest, args.executor, results))
    if any(r.status == "error" for r in results):
        status = 2
    else:
        status = 1 if any(r.colliding_pairs for r in results) else 0
    return _finish(args, written, text, summary, status)


def _parents() -> dict[str, argparse.ArgumentParser]:
    """The option groups shared by the subcommands, each defined once."""
    def group(**kw) -> argparse.ArgumentParser:
        return argparse.ArgumentParser(add_help=False, **kw)

    common = group()
    common.add_argument("-q", "--quiet", action="store_true",
                        help="print no summary and no progress (errors still go to standard "
                             "error; the exit status is unchanged)")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="on an internal error, print the traceback")
    progress = group()
    progress.add_argument("--no-progress", action="store_true", help="no progress bar")
    reads = group()
    reads.add_argument("--allow-incomplete", action="store_true",
                       help="go on when the input cannot be read completely (e.g. a STEP "
                            "face with no exact surface): the omissions are listed first in "
                            "the summary and in the report (\"incomplete\"), and verdicts "
                            "involving them are marked \"complete\": false (default: exit 2)")
    outputs = group()
    outputs.add_argument("--json", metavar="FILE",
                         help="write the JSON report to FILE ('-': standard output; the "
                              "summary then goes to standard error)")
    outputs.add_argument("--out", metavar="LAYER.usda",
                         help="write an annotated layer over the scene (the scene is never "
                              "written); it is built in memory, about 3 kB a step for a "
                              "plan of the bundled cell (docs/layer.md#memory)")
    outputs.add_argument("--force", action="store_true", help="replace an existing --out layer")
    geometric = group()
    geometric.add_argument("--tolerance", type=_relative, default=None, metavar="X",
                           help="relative geometric tolerance of the exact detector (default "
                                "1e-9): a pair's tolerance is X times the larger of its two "
                                "solids' sizes")
    geometric.add_argument("--tolerance-abs", type=_positive, default=None, metavar="D",
                           help="an absolute geometric tolerance for every pair instead, in "
                                "stage units")
    margin = group()
    margin.add_argument("--margin", type=_positive, default=None, metavar="M",
                        help="safety margin in metres (metersPerUnit converts it to stage "
                             "units): listed pairs get their exact "
                             "distance and witness points; free pairs closer than M are "
                             "reported as near")
    program = group()
    program.add_argument("--trajectory", metavar="FILE",
                         help="the robot program of the scene's UsdPhysics joints: a CSV "
                              "(time in seconds, then one column per joint, e.g. "
                              "shoulder_pan_joint[rad]), a ROS/MoveIt JointTrajectory (.json, "
                              ".yaml, .yml; radians, metres), or the scene file itself for the "
                              "joint values time-sampled in it (drive:angular:physics:"
                              "targetPosition, state:angular:physics:position, and :linear:)")
    program.add_argument("--angles", choices=ANGLES, default=None,
                         help="the unit of the CSV's revolute columns without a unit suffix "
                              "(default deg; a [deg]/[rad] suffix overrides it)")
    program.add_argument("--dt", type=_positive, default=None, metavar="DT",
                         help="resample the trajectory every DT seconds (waypoints kept; default: "
                              "the waypoints only)")
    steps = group()
    steps.add_argument("--max-steps", type=_count, default=MAX_STEPS, metavar="N",
                       help="the most steps (--dt, --trajectory) or frames (--frames) a run "
                            f"may have (default {MAX_STEPS:,}): more is refused before any "
                            "work")
    return {"common": common, "progress": progress, "reads": reads, "outputs": outputs,
            "geometric": geometric, "margin": margin, "program": program, "steps": steps}


def _times(parser: argparse.ArgumentParser, frames: bool) -> None:
    """The mutually exclusive choice of time codes to check."""
    when = parser.add_mutually_exclusive_group()
    when.add_argument("--time", type=_finite, metavar="T",
                      help="check at time code T (default: the stage's default time)")
    when.add_argument("--all-times", action="store_true",
                      help="check at every authored time sample of the solids' transforms")
    if frames:
        when.add_argument("--frames", type=_frames, metavar="START:END:STEP",
                          help="check at START, START+STEP, ... END (inclusive)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``cadlink`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog="cadlink", description="Exact collision detection between solids of analytic "
                                    "surface entities. Exit status 0: free (or agreeing); "
                                    "1: a collision (or a disagreement); 2: bad input or "
                                    "usage; 3: an internal error.")
    parser.add_argument("--version", action="version", version=f"cadlink {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="on an internal error, print the traceback (exit status 3)")
    sub = parser.add_subparsers(dest="command", required=True)
    g = _parents()
    d = sub.add_parser("describe", parents=[g["common"], g["reads"]],
                       help="show the bundled sample solids (or a SCENE's): entities, exact "
                            "bounds, their tessellation, mesh shapes")
    d.add_argument("scene", nargs="?", metavar="SCENE",
                   help="a USD (or STEP) scene to describe (default: the bundled sample "
                        "solids, samples/shapes.usda, checked against their exact volumes)")
    d.add_argument("--chord", type=_positive, default=1e-3, metavar="T",
                   help="chordal tolerance of the meshes (stage units, default 1e-3)")
    d.set_defaults(func=_describe)
    c = sub.add_parser(
        "check", parents=[g["common"], g["progress"], g["reads"], g["outputs"], g["geometric"],
                          g["margin"], g["steps"]],
        help="check a USD scene for collisions (exit 0 free, 1 colliding, 2 bad input)",
        description="Check every unfiltered pair of solids of a USD scene (scene contract) "
                    "for collisions at one or more time codes. Exit status 0: no collision; "
                    "1: a collision was found; 2: bad input or usage; 3: internal error.")
    c.add_argument("scene", nargs="?", metavar="SCENE",
                   help="the USD (or STEP) file (default: the bundled die set, "
                        "samples/die_set.usda)")
    _times(c, frames=True)
    c.set_defaults(func=_check)
    p = sub.add_parser(
        "plan", parents=[g["common"], g["progress"], g["reads"], g["outputs"], g["geometric"],
                         g["margin"], g["program"], g["steps"]],
        help="check a robot program along its trajectory (exit 0 free, 1 colliding, "
             "2 bad input)",
        description="Move the robot of a USD scene (UsdPhysics joints) along its program "
                    "(--trajectory: a CSV, a JointTrajectory JSON/YAML, or the scene itself; "
                    "default: SCENE with the suffix .csv when there is one, else the joint "
                    "values time-sampled in the scene) and check every step: links "
                    "against the cell and against non-adjacent links. Exit status 0: no "
                    "collision; 1: a collision was found; 2: bad input or usage; 3: "
                    "internal error.")
    p.add_argument("scene", nargs="?", metavar="SCENE",
                   help="the USD file (default: the bundled robot cell, "
                        "samples/robot_cell.usda)")
    p.add_argument("--continuous", action="store_true",
                   help="certify the motion between steps too (conservative advancement): "
                        "each segment is proven free (farther apart than --margin with a "
                        "margin) or gets its first contact time (and first time within the "
                        "margin); what the bounds cannot decide is reported uncertified")
    p.add_argument("--resolution", type=_positive, default=None, metavar="T",
                   help="seconds to which --continuous finds a first contact (default 1e-6)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="with --margin: write a PNG of the clearance timeline (the closest "
                        "pairs' certified distance against time, the margin, collisions "
                        "and uncertified motion shaded, first contacts marked)")
    p.set_defaults(func=_plan)
    x = sub.add_parser(
        "crossval", parents=[g["common"], g["progress"], g["reads"], g["outputs"],
                             g["geometric"], g["program"], g["steps"]],
        help="cross-validate mesh verdicts (manifold3d) against the exact "
             "detector (exit 0 all agree, 1 disagreement, 2 bad input)",
        description="For every unfiltered pair of solids, decide collision exactly and by "
                    "manifold3d booleans of meshes at each chordal tolerance (the scene's "
                    "cadlink:role = \"mesh\" meshes, a mesh solid's own triangles, else "
                    "cadlink's tessellation), and class "
                    "each mesh verdict: agree, mesh_false_positive, mesh_false_negative. "
                    "Exit status 0: everything agrees at the finest tolerance; 1: some "
                    "verdict disagrees (or a solid was skipped); 2: bad input or usage, "
                    "no solid, or nothing compared; 3: internal error.")
    x.add_argument("scene", nargs="?", metavar="SCENE",
                   help="the USD file (default: the bundled robot cell along its trajectory)")
    x.add_argument("--chord", "--tolerances", dest="chord", type=_tolerances,
                   default=[1e-2, 1e-3, 1e-4], metavar="T1,T2,...",
                   help="chordal tolerances of the meshes, stage units (default "
                        "1e-2,1e-3,1e-4; --tolerances is an alias)")
    _times(x, frames=False)
    x.add_argument("--plot", metavar="FILE.png",
                   help="write a PNG: disagreements and time per pair against tolerance")
    x.add_argument("--baseline", metavar="REPORT.json",
                   help="an earlier crossval JSON report: list the verdicts that changed")
    x.set_defaults(func=_crossval)
    st = sub.add_parser(
        "import-step", parents=[g["common"]],
        help="import a STEP file (OpenCASCADE) as a USD scene of exact entities (needs "
             "cadlink[step])",
        description="Read an AP203/AP214/AP242 STEP file with OpenCASCADE (OCP) and write "
                    "it as a USD scene per the scene contract: one solid per STEP solid, "
                    "each face an exact entity (inner wires as negative entities), OCCT's "
                    "tessellation as each solid's mesh. Exit status 0: every face mapped; "
                    "1: some face could not be mapped (named; the rest is written); 2: bad "
                    "input or usage; 3: internal error.")
    st.add_argument("step", metavar="PART.step", help="the STEP file")
    st.add_argument("--out", metavar="PART.usda",
                    help="the USD file to write (default: PART.usda beside the STEP file)")
    st.add_argument("--force", action="store_true", help="replace an existing --out file")
    st.add_argument("--tolerance", type=_positive, default=1e-4, metavar="M",
                    help="metres: the deflection of OpenCASCADE's tessellation written as "
                         "each solid's mesh (default 1e-4; faces map exactly)")
    st.set_defaults(func=_import_step)
    b = sub.add_parser(
        "batch", parents=[g["common"], g["progress"], g["reads"]],
        help="check many robot programs (a manifest) on a process pool or a Dask cluster",
        description="Run the jobs of a manifest (CSV: scene,trajectory[,dt][,margin][,name]"
                    "[,allow_incomplete]; or TOML [[job]] tables) as cadlink plan would, "
                    "split into chunks of frames over a process pool or a Dask cluster; each "
                    "job's report and layer go to --out-dir. --allow-incomplete is the "
                    "default of the jobs that do not set allow_incomplete. Exit status 0: no "
                    "collision; 1: some job collides; 2: bad input (a failed job, or a bad "
                    "manifest); 3: internal error.")
    b.add_argument("manifest", metavar="MANIFEST", help="the CSV or TOML manifest")
    b.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local process pool (default) or dask.distributed")
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="a Dask scheduler (default: a LocalCluster started and stopped here)")
    b.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    b.add_argument("--chunk", type=int, default=None, metavar="FRAMES",
                   help="frames per task (default: cut by the batch: whole jobs first, "
                        "smaller chunks toward the end, at least 50 frames)")
    b.add_argument("--out-dir", metavar="DIR", help="where the reports and layers go (default .)")
    b.add_argument("--json", metavar="FILE", help="the batch summary as JSON ('-': stdout)")
    b.add_argument("--resume", action="store_true",
                   help="keep the jobs whose report is already in --out-dir and records "
                        "the job's inputs and options as they are now (provenance); run the "
                        "others again")
    b.set_defaults(func=_batch)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line. Bad input exits with status 2 and one message;
    an unexpected exception with status 3 and one line (its traceback with
    ``--debug``), never as a verdict; an interrupt with 130."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CadlinkError as exc:
        print(f"cadlink: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cadlink: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug:
            traceback.print_exc()
        else:
            text = " ".join(str(exc).split())
            print(f"cadlink: internal error: {type(exc).__name__}: {text}; rerun with "
                  "--debug for the traceback", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
