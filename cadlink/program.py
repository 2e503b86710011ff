"""A robot program: a scene's kinematics and a trajectory of its joints,
sampled and ordered, ready for :func:`cadlink.planning.plan`, a batch job or
a cross-validation along the motion::

    prog = load_program(load_scene("cell.usda"), "cell.csv", dt=0.05)
    prog.values.shape == (len(prog.times), prog.kinematics.dof)
    load_program(scene, "moveit.yaml")          # a JointTrajectory, radians
    load_program(scene, "cell_rad.csv", angles="rad")
    load_program(scene)                         # cell.csv beside it, else its time samples

It replaces the copies of scene -> kinematics -> trajectory -> samples that
the command line and the batch runner each had.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cadlink.detector.kinematics import Kinematics
from cadlink.entities import SceneError

from .io import USD_SUFFIXES
from .scene import Scene
from .trajectory import (
    ANGLES,
    JOINT_TRAJECTORY_SUFFIXES,
    MAX_STEPS,
    STAGE,
    USD_ATTRIBUTES,
    JointSpec,
    StepLimitError,
    Trajectory,
    load_trajectory,
    usd_trajectory,
)

__all__ = ["Program", "joint_specs", "joint_values", "load_program"]


@dataclass(frozen=True)
class Program:
    """A scene's robot and the steps of its program.

    Attributes
    ----------
    scene : Scene
    kinematics : Kinematics
        ``scene.kinematics()``, with at least one moving joint.
    trajectory : Trajectory
        The trajectory as sampled (every ``dt``, waypoints kept).
    times : list of float
        The step times (seconds).
    values : numpy.ndarray
        ``(steps, dof)`` joint values in ``kinematics.joint_names`` order,
        degrees and stage units whatever the program's units (joints the
        trajectory does not name keep their rest value).
    source : str or None
        The file the program was read from (the scene's own file for time
        samples authored in it), None for a :class:`Trajectory` given.
    units : dict of str -> str
        Per moving joint (prim path), the unit the program gave its values
        in: ``"deg"``, ``"rad"``, ``"stage"`` (stage units), ``"m"``,
        ``"cm"``, ``"mm"``.
    """

    scene: Scene
    kinematics: Kinematics
    trajectory: Trajectory
    times: list[float]
    values: np.ndarray
    source: str | None = None
    units: dict[str, str] = field(default_factory=dict)

    @property
    def angles(self) -> str | None:
        """The unit of the program's revolute values: ``"deg"``, ``"rad"``,
        ``"mixed"`` (CSV unit suffixes that differ), None without a
        revolute joint."""
        used = {u for u in self.units.values() if u in ANGLES}
        if len(used) > 1:
            return "mixed"
        return used.pop() if used else None


def joint_specs(kin: Kinematics) -> list[JointSpec]:
    """The trajectory columns a robot needs: its moving joints, kinds and limits."""
    return [JointSpec(j.name, j.lower, j.upper, j.kind)
            for j in (kin.joint(n) for n in kin.joint_names)]


def joint_values(trajectory: Trajectory, kin: Kinematics) -> np.ndarray:
    """The trajectory's joint values ``(steps, dof)`` in ``kin.joint_names``
    order; a joint the trajectory does not name keeps its rest value."""
    values = np.asarray(trajectory.values, dtype=float).reshape(len(trajectory.times), -1)
    if list(trajectory.joints) == kin.joint_names:
        return values
    Q = np.tile(kin.value0, (len(trajectory.times), 1))
    for col, name in enumerate(trajectory.joints):
        Q[:, kin.index(name)] = values[:, col]
    return Q


def load_program(scene: Scene, trajectory: str | os.PathLike | Trajectory | None = None,
                 dt: float | None = None, angles: str | None = None,
                 max_steps: int = MAX_STEPS) -> Program:
    """The robot of ``scene`` along ``trajectory``, resampled every ``dt``
    (None: the waypoints only), at most ``max_steps`` steps (checked before
    the steps are made).

    ``trajectory`` is a CSV or a JointTrajectory JSON/YAML file, read
    against the robot's joints and limits (:func:`cadlink.trajectory.load_trajectory`;
    ``angles``, ``"deg"`` or ``"rad"``, is the unit of the CSV's revolute
    columns without a unit suffix, degrees by default); the scene's own
    file, for the joint values time-sampled in it
    (:func:`cadlink.trajectory.usd_trajectory`); None for the CSV beside the
    scene (its suffix ``.csv``) when there is one, else the scene's time
    samples; or a :class:`Trajectory` already loaded (degrees, stage units).

    Raises
    ------
    SceneError
        When the scene has no moving joint between solids, when there is no
        program, or the trajectory is unreadable or does not fit the robot;
        when it has more than ``max_steps`` steps, or a time that is not a
        finite time code of the stage (naming the file and the waypoint).
    """
    kin = scene.kinematics()
    if kin.dof == 0:
        raise SceneError("the scene has no moving (revolute or prismatic) joint between "
                         "solids", file=scene.file)
    trajectory, source = _read(scene, trajectory, joint_specs(kin), angles)
    given = {kin.index(n): u for n, u in zip(trajectory.joints, trajectory.units, strict=False)}
    units = {j.name: given.get(i, "deg" if j.kind == "revolute" else STAGE)
             for i, j in enumerate(kin.joint(n) for n in kin.joint_names)}
    try:
        sampled = trajectory.sample(dt, max_steps)
    except StepLimitError as exc:
        raise SceneError(exc.message, source or scene.file,
                         *_waypoint(source, exc.waypoint)) from None
    rate = float(scene.stage.GetTimeCodesPerSecond())
    with np.errstate(over="ignore"):            # an overflow is the bad time named below
        codes = np.abs(trajectory.times) * rate
    if not np.all(np.isfinite(codes)):
        k = int(np.argmax(~np.isfinite(codes)))
        raise SceneError(f"time {float(trajectory.times[k]):g} s is not a finite time code "
                         f"at {rate:g} timeCodesPerSecond", source or scene.file,
                         *_waypoint(source, k))
    return Program(scene, kin, sampled, [float(t) for t in sampled.times],
                   joint_values(sampled, kin), source, units)


def _waypoint(source: str | None, k: int) -> tuple[str | None, str | None]:
    """Where waypoint ``k`` of a program file is, as a prim and attribute of
    a :class:`SceneError`: its line and time column in a CSV, its point in a
    JointTrajectory; nothing for time samples."""
    suffix = Path(source).suffix.lower() if source is not None else ""
    if source is None or suffix in USD_SUFFIXES:
        return None, None
    if suffix in JOINT_TRAJECTORY_SUFFIXES:
        return f"points[{k}]", "time_from_start"
    return f"line {k + 2}", "column 'time'"


def _read(scene: Scene, trajectory: str | os.PathLike | Trajectory | None,
          specs: list[JointSpec], angles: str | None) -> tuple[Trajectory, str | None]:
    """The program of :func:`load_program` and the file it came from."""
    if isinstance(trajectory, Trajectory):
        if angles == "rad":
            raise SceneError("angles 'rad' applies to a trajectory file; a Trajectory holds "
                             "degrees", file=scene.file)
        return trajectory, None
    source = None if trajectory is None else os.fspath(trajectory)
    beside = Path(scene.file or "SCENE").with_suffix(".csv")
    if source is None and scene.file and beside.is_file():
        source = str(beside)
    if source is not None and Path(source).suffix.lower() not in USD_SUFFIXES:
        return load_trajectory(source, specs, angles, scene.meters_per_unit), source
    if source is not None and (not scene.file or
                               Path(source).resolve() != Path(scene.file).resolve()):
        raise SceneError("a USD file is a robot program only as the scene itself (its "
                         "joints' time samples); give the scene's own file, or a CSV, "
                         "JSON or YAML trajectory", file=source)
    if angles == "rad":
        raise SceneError("angles 'rad' does not apply to the scene's time samples: "
                         "UsdPhysics joint values are degrees", file=scene.file)
    samples = usd_trajectory(scene.stage, specs, scene.file)
    if samples is None:
        attrs = ", ".join(a for names in USD_ATTRIBUTES.values() for a in names)
        what = ("no" if source is not None else
                f"no trajectory given, no {beside.name} next to the scene and no")
        raise SceneError(f"{what} time-sampled joint values on its joints ({attrs}); use "
                         "--trajectory FILE", file=scene.file)
    return samples, scene.file or None
