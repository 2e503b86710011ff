"""Write ``die_set.usda``: a press die-set cell, the default scene of ``cadlink check``.

Run from the repository root: ``python -m samples.make_die_set`` (it rewrites
``samples/die_set.usda``; the output is deterministic).

The cell (stage units: metres, Z up), eight solids under ``/World/DieSet``:

- ``LowerDie`` — the die shoe, a cadlink solid: a 2 x 1.4 x 0.2 plate (top at
  z = 0.2) with four guide-post holes of radius 0.1 (planar faces with loops,
  negative circular entities on the top and bottom faces, cylindrical hole
  walls: :func:`entities.plate_with_holes`).
- ``PostA`` .. ``PostD`` — four guide posts, native ``UsdGeom.Cylinder``
  (radius 0.1, height 1.6, z from 0 to 1.6), press-fitted in the die shoe's
  holes (they fill them exactly, so they touch it) and fixed to it by
  ``UsdPhysics.FixedJoint`` prims: jointed pairs are not checked.
- ``Ram`` — an Xform animated by a time-sampled ``xformOp:translate`` at
  frames 0, 4, .., 48; it descends 0.19 and carries
  - ``UpperPlate`` — the punch holder, a cadlink solid plate like the die
    shoe (z 1.2 .. 1.4 at frame 0) whose post holes have radius 0.11: the
    posts slide through them with 0.01 clearance;
  - ``Punch`` — a native Cylinder (radius 0.15, z 0.4 .. 1.2 at frame 0),
    fixed to the punch holder by a FixedJoint.
- ``Sheet`` — the blank, a cadlink box 0.8 x 0.6 x 0.04 resting on the die
  shoe (z 0.2 .. 0.24); ``UsdPhysicsFilteredPairsAPI`` filters it against the
  die shoe it rests on.

The punch meets the sheet at the last frames: its face is at z 0.242 at
frame 40 (free), 0.226 at frame 44 and 0.21 at frame 48 (through the sheet,
still 0.01 above the die shoe), so ``cadlink check --all-times`` finds one
colliding pair, ``/World/DieSet/Ram/Punch`` / ``/World/DieSet/Sheet``, first at
time 44.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from cadlink.entities import Transform, box_solid, plate_with_holes
from cadlink.io import export_layer
from cadlink.usd import author_solid, new_stage

OUT = Path(__file__).with_name("die_set.usda")
ROOT = "/World/DieSet"
POSTS = {"PostA": (-0.8, -0.5), "PostB": (0.8, -0.5), "PostC": (0.8, 0.5), "PostD": (-0.8, 0.5)}
STROKE = 0.19                  # descent of the ram over frames 0..48
FRAMES = range(0, 49, 4)


def _fixed_joint(stage: Usd.Stage, name: str, body0: str, origin0, body1: str, origin1,
                 anchor) -> None:
    """A FixedJoint at world point ``anchor`` between two bodies whose frames
    sit at ``origin0``/``origin1`` (frame 0, no rotation)."""
    j = UsdPhysics.FixedJoint.Define(stage, f"{ROOT}/Joints/{name}")
    j.CreateBody0Rel().SetTargets([Sdf.Path(body0)])
    j.CreateBody1Rel().SetTargets([Sdf.Path(body1)])
    j.CreateLocalPos0Attr(Gf.Vec3f(*(float(a - o) for a, o in zip(anchor, origin0,
                                                                    strict=True))))
    j.CreateLocalPos1Attr(Gf.Vec3f(*(float(a - o) for a, o in zip(anchor, origin1,
                                                                    strict=True))))
    j.CreateLocalRot0Attr(Gf.Quatf(1.0))
    j.CreateLocalRot1Attr(Gf.Quatf(1.0))


def _cylinder(stage: Usd.Stage, path: str, radius: float, height: float, center) -> None:
    c = UsdGeom.Cylinder.Define(stage, path)
    c.CreateRadiusAttr(radius)
    c.CreateHeightAttr(height)
    c.CreateAxisAttr(UsdGeom.Tokens.z)
    c.CreateExtentAttr([(-radius, -radius, -height / 2), (radius, radius, height / 2)])
    c.AddTranslateOp().Set(Gf.Vec3d(*center))
    # collision geometry in UsdPhysics terms too, so the die set stays whole
    # in a stage that uses PhysicsCollisionAPI (a converted robot referenced in)
    UsdPhysics.CollisionAPI.Apply(c.GetPrim())


def build() -> Usd.Stage:
    """The stage in memory."""
    stage = new_stage()
    world = UsdGeom.Xform.Define(stage, "/World").GetPrim()
    stage.SetDefaultPrim(world)
    stage.SetStartTimeCode(FRAMES[0])
    stage.SetEndTimeCode(FRAMES[-1])
    stage.SetTimeCodesPerSecond(24)
    stage.GetRootLayer().documentation = (
        "cadlink die-set cell: die shoe, four guide posts, punch holder and punch on a "
        "descending ram, and a sheet; the punch meets the sheet at the last frames "
        "(written by samples/make_die_set.py)")
    UsdGeom.Xform.Define(stage, ROOT)
    holes = [(x, y, 0.1) for x, y in POSTS.values()]
    author_solid(stage, plate_with_holes(f"{ROOT}/LowerDie", (2.0, 1.4), 0.2, holes,
                                         Transform.from_translation([0, 0, 0.1])))
    for name, (x, y) in POSTS.items():
        _cylinder(stage, f"{ROOT}/{name}", 0.1, 1.6, (x, y, 0.8))
        _fixed_joint(stage, f"{name}Fit", f"{ROOT}/LowerDie", (0, 0, 0.1), f"{ROOT}/{name}",
                     (x, y, 0.8), (x, y, 0.1))
    ram = UsdGeom.Xform.Define(stage, f"{ROOT}/Ram")
    op = ram.AddTranslateOp()
    for f in FRAMES:
        op.Set(Gf.Vec3d(0.0, 0.0, round(-STROKE * f / FRAMES[-1], 12)), f)
    upper_holes = [(x, y, 0.11) for x, y in POSTS.values()]
    author_solid(stage, plate_with_holes(f"{ROOT}/Ram/UpperPlate", (2.0, 1.4), 0.2,
                                         upper_holes, Transform.from_translation([0, 0, 1.3])))
    _cylinder(stage, f"{ROOT}/Ram/Punch", 0.15, 0.8, (0.0, 0.0, 0.8))
    _fixed_joint(stage, "PunchMount", f"{ROOT}/Ram/UpperPlate", (0, 0, 1.3),
                 f"{ROOT}/Ram/Punch", (0, 0, 0.8), (0, 0, 1.2))
    sheet = author_solid(stage, box_solid(f"{ROOT}/Sheet", (0.8, 0.6, 0.04),
                                          Transform.from_translation([0, 0, 0.22])))
    UsdPhysics.FilteredPairsAPI.Apply(sheet).CreateFilteredPairsRel().SetTargets(
        [Sdf.Path(f"{ROOT}/LowerDie")])
    return stage


def main() -> int:
    print(f"wrote {export_layer(build(), OUT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
