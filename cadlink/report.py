"""The JSON report of ``cadlink check`` (``docs/report.md``; schema: :mod:`cadlink.schema`).

The keys of the contract are all present and named as there; a few extra
fields are added where they help (``touching``, ``inside`` per pair; with a
safety margin, ``distance``, ``witness`` and ``near`` per pair and
``margin``, ``near_pairs`` in the summary;
``geometric_tolerance`` and ``scale`` at the top; ``solids``; what could not
be read, ``incomplete``, see :func:`with_incomplete`). Times are
time codes as floats, ``null`` for the default time; points are lists of
three floats in world coordinates.
"""

from __future__ import annotations

import json

from cadlink.detector import CollisionResult

from . import __version__
from .checking import CheckRun, FrameResult
from .scene import Scene
from .schema import report_schema, validate_report

__all__ = ["frame_dict", "pair_dict", "report", "report_json", "report_schema", "scene_fields",
           "tolerance_fields", "validate_report", "with_incomplete"]


def _points(points) -> list[list[float]]:
    return [[float(x) for x in p] for p in points]


def pair_dict(r: CollisionResult) -> dict:
    """One listed pair of a frame."""
    return {
        "a": r.a,
        "b": r.b,
        "colliding": bool(r.colliding),
        "kind": r.kind if r.colliding else None,
        "entities": [[str(x), str(y)] for x, y in r.entities],
        "points": _points(r.points),
        "touching": bool(r.touching) if r.colliding else False,
        "inside": r.inside,
        **({"distance": float(r.distance), "near": bool(r.near),
            "witness": _points(r.witness) if r.witness is not None else None}
           if r.distance is not None else {}),
    }


def with_incomplete(out: dict, scene: Scene) -> dict:
    """A report of ``scene`` with what could not be read: ``incomplete``
    (``[{path, what, why}]``), ``summary.incomplete`` (their number) and
    ``"complete": false`` on every pair verdict involving a solid an
    omission concerns (:meth:`Incomplete.concerns`). Returns ``out``,
    completed in place."""
    out["incomplete"] = [r.as_dict() for r in scene.incomplete]
    out["summary"]["incomplete"] = len(scene.incomplete)
    partial = _partial(scene)
    for frame in out["frames"]:
        _mark_incomplete(frame["pairs"], partial)
    return out


def _partial(scene: Scene) -> set[str]:
    """The solids an omission of the scene concerns."""
    return {s.path for s in scene.solids if any(r.concerns(s.path) for r in scene.incomplete)}


def _mark_incomplete(pairs: list[dict], partial: set[str]) -> None:
    """``"complete": false`` on the pair verdicts involving a ``partial`` solid."""
    for pair in pairs:
        if pair["a"] in partial or pair["b"] in partial:
            pair["complete"] = False


def scene_fields(scene: Scene, filtered) -> dict:
    """What every scene report says of its scene beyond the verdicts: why
    each filtered pair is filtered (``filter_reasons``: ``joint``,
    ``filteredPairs``, ``group``), the collision shapes left out by
    ``physics:collisionEnabled = false`` (``disabled``), the stage's
    ``units`` (lengths in reports are in stage units; ``meters_per_unit``
    converts them) and the triangle-mesh shapes (``meshes``: per shape its
    triangles, degenerate ones dropped, whether it is closed or checked as
    a surface and why, :class:`cadlink.meshfiles.MeshShape`)."""
    return {
        "filter_reasons": [{"pair": [a, b],
                            "reasons": scene.filter_reasons.get(frozenset((a, b)), ["joint"])}
                           for a, b in filtered],
        "disabled": list(scene.disabled),
        "units": {"meters_per_unit": scene.meters_per_unit, "up_axis": scene.up_axis},
        "meshes": [m.as_dict() for m in scene.mesh_shapes],
    }


def _in_metres(out: dict, meters_per_unit: float) -> dict:
    """``margin_m`` beside the summary's ``margin`` (as ``distance_m``
    beside each pair's ``distance``, :func:`frame_dict`): the length in
    metres, stage units alongside. Returns ``out``, completed in place."""
    if "margin" in out["summary"]:
        out["summary"]["margin_m"] = out["summary"]["margin"] * meters_per_unit
    return out


def tolerance_fields(run) -> dict:
    """A run's ``geometric_tolerance`` (the largest pair's), ``scale`` (the
    largest solid's size) and, when asked, ``tolerance_abs``."""
    return {"geometric_tolerance": run.geometric, "scale": run.scale,
            **({"tolerance_abs": run.tolerance_abs} if run.tolerance_abs is not None else {})}


def frame_dict(frame: FrameResult, scene: Scene) -> dict:
    """One frame of a report of ``scene``: its time and listed pairs, as
    :func:`report` gives them (``complete``, ``distance_m`` included), so
    that a long run's frames can be written one by one."""
    pairs = [pair_dict(p) for p in frame.pairs]
    if scene.incomplete:
        _mark_incomplete(pairs, _partial(scene))
    for d in pairs:
        if "distance" in d:
            d["distance_m"] = d["distance"] * scene.meters_per_unit
    return {"time": frame.time, "pairs": pairs}


def report(run: CheckRun, frames: bool = True) -> dict:
    """The report as a JSON-ready dictionary (``frames=False``: its
    ``frames`` list left empty, for frames given one by one by
    :func:`frame_dict`)."""
    return _in_metres(with_incomplete({
        "command": "check",
        "scene": run.scene.file,
        "tool": {"name": "cadlink", "version": __version__},
        "tolerance": run.tolerance,
        "frames": [frame_dict(f, run.scene) for f in run.frames] if frames else [],
        "filtered": [[a, b] for a, b in run.filtered],
        **scene_fields(run.scene, run.filtered),
        "summary": {
            "frames": len(run.times),
            "pairs_checked": run.pairs_checked,
            "pairs_culled": run.pairs_culled,
            "colliding_pairs": run.colliding_count,
            "first_collision_time": run.first_collision_time,
            **({"margin": run.margin, "near_pairs": len(run.nearest())}
               if run.margin is not None else {}),
        },
        **tolerance_fields(run),
        "solids": [s.path for s in run.scene.solids],
    }, run.scene), run.scene.meters_per_unit)


def report_json(run: CheckRun) -> str:
    """The report as JSON text (indented, ending with a newline)."""
    return json.dumps(report(run), indent=2, allow_nan=False) + "\n"
