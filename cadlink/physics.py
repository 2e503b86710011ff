"""UsdPhysics joints of a scene as the detector's :class:`Kinematics`.

The detector reads no USD: this module reads a stage's ``RevoluteJoint``,
``PrismaticJoint`` and ``FixedJoint`` prims (bodies, local frames, axes,
limits, ``physics:collisionEnabled``) and builds the kinematic tree whose
``value0`` reproduces the authored poses (:func:`detector.kinematics.authored_value`).
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdPhysics
from scipy.spatial.transform import Rotation

from cadlink.detector.kinematics import AXES, Joint, Kinematics, authored_value
from cadlink.entities import GeometryError, SceneError, Transform

__all__ = ["kinematics_from_scene"]


def kinematics_from_scene(scene, time: float | None = None, tol: float = 1e-5) -> Kinematics:
    """The kinematic tree of a scene's UsdPhysics joints.

    Reads every ``RevoluteJoint``, ``PrismaticJoint`` and ``FixedJoint``
    prim (``physics:jointEnabled`` not false) whose body1 is a scene
    solid, or a rigid body with no collision shape (an empty link, which
    carries the bodies jointed to it). body0 may be empty (the world), a
    body, or another prim (a fixed frame at its world pose). Bodies that are body1 of no joint
    keep their pose at ``time``; ``value0`` is read from the authored
    poses at ``time``.

    Raises
    ------
    SceneError
        When the authored poses are not consistent with a joint (the
        relative motion is not a pure rotation about / translation along
        its axis, to ``tol`` radians and ``tol`` relative length) — naming
        the joint prim and ``physics:localPos1`` / ``physics:localRot1``;
        for loops, several targets, missing bodies and bad axes.
    """
    file = scene.file or None
    stage = scene.stage
    poses = dict(scene.poses(time))
    code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    cache = UsdGeom.XformCache(code)
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    kinds = ((UsdPhysics.RevoluteJoint, "revolute"),
             (UsdPhysics.PrismaticJoint, "prismatic"), (UsdPhysics.FixedJoint, "fixed"))

    stretch = {s.path: s.stretch for s in scene.solids}

    def placed(body: str | None, jp: str, attr: str) -> tuple[Transform, np.ndarray]:
        """A joint body's world pose (rigid part) and its stretch: a body's
        scale scales the joint's local positions (UsdPhysics: they are in
        the body's local space)."""
        if body is None:
            return Transform(), np.eye(3)
        if body in poses:
            return poses[body], stretch[body]
        prim = stage.GetPrimAtPath(body)
        if not prim or not prim.IsA(UsdGeom.Xformable):
            raise SceneError(f"target {body!r} is not an Xformable prim", file, jp, attr)
        M = np.array(cache.GetLocalToWorldTransform(prim), dtype=float).T
        try:
            return Transform.polar(M)
        except GeometryError:
            raise SceneError("the world transform of the body is singular or mirrored", file,
                             body, "xformOpOrder") from None

    def world_pose(body: str | None, jp: str, attr: str) -> Transform:
        return placed(body, jp, attr)[0]

    raw: list[tuple] = []
    for prim in Usd.PrimRange(stage.GetPseudoRoot(), predicate):
        kind = next((k for t, k in kinds if prim.IsA(t)), None)
        if kind is None:
            continue
        jp = str(prim.GetPath())
        joint = UsdPhysics.Joint(prim)
        if joint.GetJointEnabledAttr().Get() is False:
            continue
        b1 = _target(joint.GetBody1Rel(), file, jp, "physics:body1")
        if b1 not in poses:
            body = stage.GetPrimAtPath(b1) if b1 else None
            if not (body and body.HasAPI(UsdPhysics.RigidBodyAPI)):
                continue
            # a rigid body with no collision shape (an empty link) still
            # carries the bodies jointed to it
            poses[b1], stretch[b1] = placed(b1, jp, "physics:body1")
        b0 = _target(joint.GetBody0Rel(), file, jp, "physics:body0")
        f0 = _frame(joint, 0, file, jp, placed(b0, jp, "physics:body0")[1])
        f1 = _frame(joint, 1, file, jp, stretch[b1])
        axis, lower, upper = "X", None, None
        if kind != "fixed":
            typed = (UsdPhysics.RevoluteJoint if kind == "revolute"
                     else UsdPhysics.PrismaticJoint)(prim)
            axis = str(typed.GetAxisAttr().Get())
            if axis not in AXES:
                raise SceneError(f"axis must be X, Y or Z (got {axis!r})", file, jp,
                                 "physics:axis")
            lower = _limit(typed.GetLowerLimitAttr().Get())
            upper = _limit(typed.GetUpperLimitAttr().Get())
            if lower is not None and upper is not None and lower > upper:
                raise SceneError(f"lowerLimit {lower} > upperLimit {upper}", file, jp,
                                 "physics:lowerLimit")
        enabled = bool(joint.GetCollisionEnabledAttr().Get())
        raw.append(Joint(jp, kind, b0, b1, f0, f1, axis, lower, upper, 0.0, enabled))
    Kinematics(raw, None, file)  # the tree's structure first (loops, shared body1)
    for j in raw:
        W0 = world_pose(j.body0, j.name, "physics:body0")
        j.value0, j.frame1 = authored_value(j.kind, j.axis, W0, poses[j.body1], j.frame0,
                                     j.frame1, j.lower, j.upper, tol, file, j.name)

    children = {j.body1 for j in raw}
    roots = {j.body0 for j in raw if j.body0 is not None and j.body0 not in children}
    root_poses = {r: world_pose(r, next(j.name for j in raw if j.body0 == r),
                                "physics:body0") for r in roots}
    return Kinematics(raw, root_poses, file)


def _target(rel, file, jp: str, attr: str) -> str | None:
    targets = [str(t) for t in rel.GetTargets()] if rel else []
    if len(targets) > 1:
        raise SceneError(f"needs at most one target (got {len(targets)})", file, jp, attr)
    return targets[0] if targets else None




def _frame(joint, i: int, file, jp: str, stretch: np.ndarray) -> Transform:
    """Joint frame ``i`` in its body's (rigid) frame: ``localPos`` through
    the body's ``stretch``, ``localRot``."""
    pos = (joint.GetLocalPos0Attr() if i == 0 else joint.GetLocalPos1Attr()).Get()
    rot = (joint.GetLocalRot0Attr() if i == 0 else joint.GetLocalRot1Attr()).Get()
    t = np.zeros(3) if pos is None else np.array(list(pos), dtype=float)
    if rot is None:
        R = np.eye(3)
    else:
        wxyz = np.array([rot.GetReal(), *rot.GetImaginary()], dtype=float)
        norm = np.linalg.norm(wxyz)
        if not np.isfinite(norm) or norm < 1e-6:
            raise SceneError("localRot must be a non-zero quaternion", file, jp,
                             f"physics:localRot{i}")
        R = Rotation.from_quat(np.roll(wxyz / norm, -1)).as_matrix()
    if not np.all(np.isfinite(t)):
        raise SceneError("localPos must be finite", file, jp, f"physics:localPos{i}")
    return Transform(R, stretch @ t)




def _limit(value) -> float | None:
    if value is None:
        return None
    v = float(value)
    return v if np.isfinite(v) else None
