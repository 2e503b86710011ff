"""Robot programs as trajectories: the contract's formats, checked and resampled.

A :class:`Trajectory` holds waypoint times (seconds) and joint values in the
detector's units — degrees for revolute joints, stage units for prismatic
ones — whatever units the program was written in. Three sources give one:

- a CSV (:func:`load_trajectory`) whose header is ``time`` followed by joint
  prim names or paths, one row per waypoint. A column name may carry a unit
  suffix, ``[deg]`` or ``[rad]`` for a revolute joint, ``[m]``, ``[cm]`` or
  ``[mm]`` for a prismatic one; without one, revolute values are in the
  program's ``angles`` (degrees by default) and prismatic ones in stage
  units.
- a ROS / MoveIt ``JointTrajectory`` exported as JSON or YAML (also by
  :func:`load_trajectory`, told apart by the file's suffix): ``joint_names``,
  ``points[].positions`` (radians, metres) and ``points[].time_from_start``
  (seconds, ``{sec, nanosec}`` or ``{secs, nsecs}``), at the top level or
  nested under ``trajectory`` / ``joint_trajectory``.
- the time samples of joint values authored on the joint prims of a stage
  (:func:`usd_trajectory`): ``drive:…:physics:targetPosition`` or
  ``state:…:position`` (UsdPhysics units), time codes divided by the
  stage's ``timeCodesPerSecond``.

Values are converted before they are checked against the joints' limits
(which UsdPhysics gives in degrees and stage units). Between waypoints the
joint values are interpolated linearly, at a step ``dt`` when one is given
(the waypoints themselves otherwise, the step landing exactly on every
waypoint either way).
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from pxr import Usd

from cadlink.entities import SceneError

__all__ = ["ANGLES", "JOINT_TRAJECTORY_SUFFIXES", "LENGTHS", "MAX_STEPS", "STAGE",
           "USD_ATTRIBUTES", "JointSpec", "StepLimitError", "Trajectory", "count_text",
           "load_trajectory", "step_count", "usd_trajectory"]

#: the angle units of revolute values (``--angles``, CSV header suffixes)
ANGLES = ("deg", "rad")
#: the length units of prismatic values besides stage units, in metres
LENGTHS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: the unit name of values in stage units (prismatic columns without a suffix)
STAGE = "stage"
#: files read as a ROS / MoveIt JointTrajectory
JOINT_TRAJECTORY_SUFFIXES = (".json", ".yaml", ".yml")
#: per joint kind, the time-sampled attributes read as a USD program, first found first
USD_ATTRIBUTES = {
    "revolute": ("drive:angular:physics:targetPosition", "state:angular:physics:position"),
    "prismatic": ("drive:linear:physics:targetPosition", "state:linear:physics:position"),
}
# a value this close outside a limit is on it (unit conversions round), as the
# kinematics' own limit check allows
_LIMIT_SLACK = 1e-9
#: the default step limit of a program (``--max-steps``): a sampled
#: trajectory, or ``--frames``, with more steps is refused before any of its
#: arrays is made
MAX_STEPS = 10_000_000
_SUFFIX = re.compile(r"^(.*?)\s*\[([^\[\]]*)\]$")


@dataclass(frozen=True)
class JointSpec:
    """What a trajectory needs to know of a joint: its prim path, its kind
    (``"revolute"`` or ``"prismatic"``: which units its values may take) and
    its limits (None where unlimited), in degrees or stage units."""

    path: str
    lower: float | None = None
    upper: float | None = None
    kind: str = "revolute"

    @property
    def name(self) -> str:
        """The joint prim's own name (the last path element)."""
        return self.path.rsplit("/", 1)[-1]


@dataclass(frozen=True)
class Trajectory:
    """Waypoint times ``(n,)`` (seconds) and joint values ``(n, dof)`` in
    ``joints`` order, in degrees and stage units; ``units`` the unit each
    joint's values were given in by the program (``"deg"``, ``"rad"``,
    ``"stage"``, ``"m"``, ``"cm"``, ``"mm"``; empty: as held)."""

    times: np.ndarray
    values: np.ndarray
    joints: tuple[str, ...]
    units: tuple[str, ...] = ()

    def sample(self, dt: float | None = None, max_steps: int = MAX_STEPS) -> Trajectory:
        """The trajectory resampled every ``dt`` (waypoints kept exactly).

        Raises
        ------
        StepLimitError
            Before any array of them is made, when there would be more
            than ``max_steps`` steps (naming the first waypoint beyond it).
        """
        if dt is not None and (not np.isfinite(dt) or dt <= 0):
            raise SceneError(f"--dt must be a number > 0 (got {dt!r})")
        n = len(self.times)
        t0, t1 = float(self.times[0]), float(self.times[-1])
        count = float(n) if dt is None else step_count(t0, t1, dt)
        if count > max_steps:
            # the first waypoint at which the steps pass the limit
            upto = (np.arange(1, n + 1) if dt is None
                    else (self.times - t0) / dt + 1)
            k = int(np.argmax(upto > max_steps))
            what = (f"{n:,} waypoints" if dt is None else
                    f"--dt {dt:g} over times {t0:g} .. {t1:g} s gives {count_text(count)} "
                    "steps")
            raise StepLimitError(f"{what}, more than the step limit {max_steps:,} (see "
                                 f"--max-steps); the limit is passed at waypoint {k + 1}, "
                                 f"time {float(self.times[k]):g}", k)
        if dt is None:
            return self
        grid = t0 + dt * np.arange(int(count))
        times = np.union1d(np.round(grid, 12), self.times)
        if len(times) > max_steps:
            raise StepLimitError(f"--dt {dt:g} with the {n} waypoints gives {len(times):,} "
                                 f"steps, more than the step limit {max_steps:,} (see "
                                 "--max-steps)", n - 1)
        values = np.column_stack([np.interp(times, self.times, self.values[:, k])
                                  for k in range(self.values.shape[1])])
        return Trajectory(times, values.reshape(len(times), -1), self.joints, self.units)


def step_count(start: float, end: float, step: float) -> float:
    """How many times ``start, start + step, ...`` up to ``end`` inclusive
    are (``inf`` when too many to count), computed before any of them is."""
    span = (end - start) / step
    return float(np.floor(span + 1e-9)) + 1.0 if np.isfinite(span) else float("inf")


def count_text(count: float) -> str:
    """A step count for a message (huge ones in scientific notation)."""
    if not np.isfinite(count):
        return "more than 1e308"
    return f"{int(count):,}" if count < 1e15 else f"{count:.3g}"


class StepLimitError(SceneError):
    """A program with more steps than the step limit; ``waypoint`` is the
    index of the first waypoint beyond it (to name its row)."""

    def __init__(self, message: str, waypoint: int) -> None:
        super().__init__(message)
        self.waypoint = waypoint


def _resolve(column: str, joints: Sequence[JointSpec]) -> int:
    """Index of the joint a header names, by full path or by prim name."""
    exact = [i for i, j in enumerate(joints) if j.path == column]
    if exact:
        return exact[0]
    by_name = [i for i, j in enumerate(joints) if j.name == column]
    if len(by_name) == 1:
        return by_name[0]
    if len(by_name) > 1:
        raise SceneError(f"joint name {column!r} is ambiguous: "
                         f"{[joints[i].path for i in by_name]}; use the path")
    raise SceneError(f"unknown joint {column!r}; the scene's joints are "
                     f"{[j.path for j in joints]}")


def _factor(unit: str, meters_per_unit: float) -> float:
    """What a value in ``unit`` is multiplied by to be in degrees or stage units."""
    if unit == "rad":
        return 180.0 / np.pi
    if unit in LENGTHS:
        return LENGTHS[unit] / meters_per_unit
    return 1.0


def _unit_text(unit: str) -> str:
    return "stage units" if unit == STAGE else unit


def _assemble(file: str | None, joints: Sequence[JointSpec], index: Sequence[int],
              times: np.ndarray, raw: np.ndarray, units: Sequence[str],
              meters_per_unit: float, what: str) -> Trajectory:
    """The trajectory of a program read as columns: ``raw[:, c]`` holds the
    values of joint ``joints[index[c]]`` in ``units[c]``. Checks that every
    joint has exactly one column (``what`` a column is called in the
    messages), that times increase and that the converted values are within
    the limits."""
    for i in set(index):
        if list(index).count(i) > 1:
            raise SceneError(f"joint {joints[i].path} has more than one {what}", file,
                             joints[i].path)
    missing = [j.path for k, j in enumerate(joints) if k not in index]
    if missing:
        raise SceneError(f"no {what} for joint(s) {missing}", file, missing[0])
    if len(times) == 0:
        raise SceneError("the trajectory has no waypoints", file)
    bad = np.flatnonzero(np.diff(times) <= 0)
    if len(bad):
        k = int(bad[0]) + 1
        raise SceneError(f"times must increase: {times[k]:g} follows {times[k - 1]:g}", file,
                         f"time {times[k]:g}")
    data = np.empty((len(times), len(joints)))
    unit_of = [""] * len(joints)
    for c, k in enumerate(index):
        data[:, k] = raw[:, c] * _factor(units[c], meters_per_unit)
        unit_of[k] = units[c]
    for k, j in enumerate(joints):
        internal = "deg" if j.kind == "revolute" else STAGE
        for lim, sign, word, attr in ((j.lower, -1.0, "below its lower", "physics:lowerLimit"),
                                      (j.upper, 1.0, "above its upper", "physics:upperLimit")):
            if lim is None:
                continue
            out = np.flatnonzero(sign * (data[:, k] - lim) > _LIMIT_SLACK)
            if len(out):
                i = int(out[0])
                given = f"{data[i, k]:g}"
                if unit_of[k] != internal:
                    c = list(index).index(k)
                    given = (f"{raw[i, c]:g} {_unit_text(unit_of[k])} "
                             f"({data[i, k]:g} {_unit_text(internal)})")
                raise SceneError(f"joint {j.path} at time {times[i]:g} is {given}, "
                                 f"{word} limit {lim:g}", file, j.path, attr)
    return Trajectory(np.asarray(times, dtype=float), data, tuple(j.path for j in joints),
                      tuple(unit_of))


def load_trajectory(path: str | Path, joints: Sequence[JointSpec], angles: str | None = None,
                    meters_per_unit: float = 1.0) -> Trajectory:
    """Read and check a robot program file against the scene's moving joints:
    a ROS ``JointTrajectory`` for a ``.json``, ``.yaml`` or ``.yml`` file, a
    CSV otherwise (see the module docs).

    Parameters
    ----------
    angles : {"deg", "rad"} or None
        The unit of the CSV's revolute columns that have no unit suffix
        (None: degrees). A JointTrajectory is in radians: ``"deg"`` is an
        error for one.
    meters_per_unit : float
        The stage's ``metersPerUnit``, for values given in metres.

    Raises
    ------
    SceneError
        Naming the file, and the joint, time, column or key at fault: a
        missing or unreadable file, a header not starting with ``time``, an
        unknown or ambiguous joint, a unit suffix that is not one of the
        joint's kind, a joint of the scene without a column, a duplicate
        column, a value that is not a number, non-increasing times, a value
        outside the joint's limits; for a JointTrajectory a missing key or a
        point whose positions do not match ``joint_names``.
    """
    path = Path(path)
    file = str(path)
    if angles not in (None, *ANGLES):
        raise SceneError(f"angles must be 'deg' or 'rad' (got {angles!r})", file)
    if path.suffix.lower() in JOINT_TRAJECTORY_SUFFIXES:
        if angles == "deg":
            raise SceneError("a JointTrajectory gives positions in radians; angles 'deg' "
                             "does not apply to it", file)
        names, times, raw = _joint_trajectory(path)
        try:
            index = [_resolve(n, joints) for n in names]
        except SceneError as exc:
            raise SceneError(exc.message, file, "joint_names") from None
        units = ["rad" if joints[k].kind == "revolute" else "m" for k in index]
        return _assemble(file, joints, index, times, raw, units, meters_per_unit,
                         "joint_names entry")
    header, rows = _csv_rows(path)
    index, units = [], []
    for column in header[1:]:
        k, unit = _column(column, joints, angles or "deg", file)
        index.append(k)
        units.append(unit)
    raw = np.empty((len(rows), len(header) - 1))
    times = np.empty(len(rows))
    for r, row in enumerate(rows):
        line = r + 2
        if len(row) != len(header):
            raise SceneError(f"line {line} has {len(row)} fields, the header {len(header)}",
                             file)
        try:
            vals = [float(c) for c in row]
        except ValueError:
            raise SceneError(f"line {line}: not a number in {row}", file) from None
        bad = [c for c, v in enumerate(vals) if not np.isfinite(v)]
        if bad:
            raise SceneError(f"{row[bad[0]].strip()!r}: values must be finite numbers", file,
                             f"line {line}", f"column {header[bad[0]]!r}")
        times[r] = vals[0]
        raw[r] = vals[1:]
    return _assemble(file, joints, index, times, raw, units, meters_per_unit, "column")


def _csv_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """The header (its time column checked) and the data rows of a CSV."""
    file = str(path)
    try:
        with path.open(newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except OSError as exc:
        raise SceneError(f"cannot read the trajectory: {exc.strerror or exc}", file) from None
    except UnicodeDecodeError:
        raise SceneError("the trajectory is not a text CSV file", file) from None
    if not rows:
        raise SceneError("the trajectory is empty", file)
    header = [c.strip() for c in rows[0]]
    if header[0] not in ("time", "time[s]"):
        raise SceneError(f"the header must start with 'time' (got {header[0]!r})", file)
    return header, rows[1:]


def _column(column: str, joints: Sequence[JointSpec], angles: str,
            file: str) -> tuple[int, str]:
    """The joint a CSV column names and the unit of its values."""
    match = _SUFFIX.match(column)
    name, unit = (match.group(1), match.group(2).strip()) if match else (column, None)
    try:
        k = _resolve(name, joints)
    except SceneError as exc:
        raise SceneError(exc.message, file) from None
    kind = joints[k].kind
    if unit is None:
        return k, angles if kind == "revolute" else STAGE
    allowed = ANGLES if kind == "revolute" else tuple(LENGTHS)
    if unit not in allowed:
        raise SceneError(f"column {column!r}: [{unit}] is not a unit of a {kind} joint "
                         f"(use {', '.join(f'[{u}]' for u in allowed)}"
                         + (", or no suffix for stage units)" if kind == "prismatic" else ")"),
                         file, joints[k].path)
    return k, unit


# ---------------------------------------------------------------------------
# ROS / MoveIt JointTrajectory
# ---------------------------------------------------------------------------
def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and bool(np.isfinite(x))


def _joint_trajectory(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """``joint_names``, the points' times (seconds) and positions of a
    JointTrajectory document, the message found at the top level or under
    ``trajectory`` / ``joint_trajectory`` (a MoveIt ``RobotTrajectory``)."""
    file = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(f"cannot read the trajectory: {exc.strerror or exc}", file) from None
    except UnicodeDecodeError:
        raise SceneError("the trajectory is not a text file", file) from None
    try:
        if path.suffix.lower() == ".json":
            docs = [json.loads(text)]
        else:   # rostopic echo ends a message with a '---' document separator
            docs = [d for d in yaml.safe_load_all(text) if d is not None]
    except (ValueError, yaml.YAMLError) as exc:
        raise SceneError(f"not a readable {path.suffix[1:].upper()} document: "
                         f"{' '.join(str(exc).split())}", file) from None
    if len(docs) != 1:
        raise SceneError(f"holds {len(docs)} documents; one JointTrajectory is read", file)
    msg, key = docs[0], ""
    while isinstance(msg, dict) and "joint_names" not in msg:
        nested = next((k for k in ("joint_trajectory", "trajectory") if k in msg), None)
        if nested is None:
            break
        msg, key = msg[nested], f"{key}{nested}"
        if isinstance(msg, list):
            if len(msg) != 1:
                raise SceneError(f"{len(msg)} trajectories; one is read", file, key)
            msg, key = msg[0], f"{key}[0]"
        key += "."
    if not isinstance(msg, dict) or "joint_names" not in msg:
        raise SceneError("not a JointTrajectory: no joint_names (at the top level or under "
                         "trajectory / joint_trajectory)", file, key.rstrip(".") or None)
    names = msg["joint_names"]
    if (not isinstance(names, list) or not names
            or not all(isinstance(n, str) for n in names)):
        raise SceneError("must be a non-empty list of joint names", file, f"{key}joint_names")
    points = msg.get("points")
    if not isinstance(points, list) or not points:
        raise SceneError("must be a non-empty list of points", file, f"{key}points")
    times = np.empty(len(points))
    raw = np.empty((len(points), len(names)))
    for i, point in enumerate(points):
        at = f"{key}points[{i}]"
        if not isinstance(point, dict):
            raise SceneError("a point must be a mapping", file, at)
        pos = point.get("positions")
        if not isinstance(pos, list):
            raise SceneError("missing or not a list", file, f"{at}.positions")
        if len(pos) != len(names):
            raise SceneError(f"{len(pos)} values for {len(names)} joints (joint_names)", file,
                             f"{at}.positions")
        if not all(_is_number(x) for x in pos):
            raise SceneError("values must be finite numbers", file, f"{at}.positions")
        raw[i] = pos
        times[i] = _seconds(point.get("time_from_start"), file, f"{at}.time_from_start")
    return names, times, raw


def _seconds(value, file: str, key: str) -> float:
    """A ``time_from_start``: seconds, or ``{sec, nanosec}`` (ROS 2) /
    ``{secs, nsecs}`` (ROS 1)."""
    if _is_number(value):
        return float(value)
    if isinstance(value, dict):
        for sec, nsec in (("sec", "nanosec"), ("secs", "nsecs")):
            if sec in value and set(value) <= {sec, nsec}:
                parts = (value[sec], value.get(nsec, 0))
                if all(_is_number(x) for x in parts):
                    return float(parts[0]) + float(parts[1]) / 1e9
    raise SceneError(f"must be seconds, {{sec, nanosec}} or {{secs, nsecs}} (got {value!r})",
                     file, key)


# ---------------------------------------------------------------------------
# programs authored in USD
# ---------------------------------------------------------------------------
def usd_trajectory(stage: Usd.Stage, joints: Sequence[JointSpec],
                   file: str | None = None) -> Trajectory | None:
    """The robot program authored in a stage: each joint's time samples of
    its first time-sampled :data:`USD_ATTRIBUTES` attribute (degrees or
    stage units, as UsdPhysics), at the union of the joints' sample times
    (time codes / ``timeCodesPerSecond``), interpolated linearly between a
    joint's own samples. Joints without time samples are not in it (they
    keep their authored pose); None when no joint has any.

    Raises
    ------
    SceneError
        Naming the joint prim and attribute: a value that is not a finite
        number or outside the joint's limits.
    """
    sampled: list[tuple[int, np.ndarray, np.ndarray]] = []
    for k, j in enumerate(joints):
        prim = stage.GetPrimAtPath(j.path)
        for name in USD_ATTRIBUTES[j.kind] if prim else ():
            attr = prim.GetAttribute(name)
            codes = attr.GetTimeSamples() if attr else []
            if not codes:
                continue
            try:
                vals = np.array([float(attr.Get(c)) for c in codes])
            except (TypeError, ValueError):
                raise SceneError("time samples must be numbers", file, j.path, name) from None
            if not np.all(np.isfinite(vals)):
                raise SceneError("time samples must be finite", file, j.path, name)
            sampled.append((k, np.array(codes, dtype=float), vals))
            break
    if not sampled:
        return None
    per_second = stage.GetTimeCodesPerSecond()
    if not np.isfinite(per_second) or per_second <= 0:
        raise SceneError(f"timeCodesPerSecond must be > 0 (got {per_second})", file)
    codes = np.unique(np.concatenate([c for _, c, _ in sampled]))
    raw = np.column_stack([np.interp(codes, c, v) for _, c, v in sampled])
    specs = [joints[k] for k, _, _ in sampled]
    units = ["deg" if j.kind == "revolute" else STAGE for j in specs]
    return _assemble(file, specs, range(len(specs)), codes / per_second, raw, units, 1.0,
                     "time-sampled attribute")
