"""Real parts: two copies of a screw at rigid placements near contact, the
full ``cadlink check`` report against OCCT's booleans in the same run.

The part (built with OCP, written to STEP and brought in through
``cadlink.step.import_step``) is a revolved screw: a plane under the tip, a
cone tip, a cylinder shank, a concave torus fillet where the shank meets the
head, the head's plane underside, a cylinder head with a convex torus round
to its plane top. The second copy is placed at a random orientation, moved
along a random direction to a given gap by OCCT's distance (a few secant
steps), then: free by a small gap, grazing (free by 1e-7 of the size), or
pushed in by 1e-4 .. 1e-2 of the size. Per placement: cadlink's check with
its report (:func:`cadlink.checking.check` and :func:`cadlink.report.report`
with curves, as ``cadlink check`` runs them), ``BRepAlgoAPI_Common`` (with
its volume) and ``BRepAlgoAPI_Section`` (with its edges), best of
``--repeat``; the verdicts must agree with OCCT (Common volume > 0, or
Section edges / distance 0 for a touching placement).

    python benchmarks/bench_parts.py --placements 20 --repeat 3

(needs OCP: pip install ".[step]")
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from cadlink.checking import check
from cadlink.entities import Transform
from cadlink.io import export_layer
from cadlink.report import report
from cadlink.scene import load_scene
from cadlink.step import import_step
from cadlink.usd import author_solid, new_stage

# profile (r, z) in millimetres, revolved about z: every segment one face
PROFILE = [(0.0, 0.0), (0.6, 0.0), (1.5, 1.2), (1.5, 10.0), "fillet", (2.0, 10.5), (3.5, 10.5),
           (3.5, 12.5), "round", (3.0, 13.0), (0.0, 13.0)]


def screw():
    """The revolved screw as an OCCT solid (7 faces: 2 planes + 1 cone +
    2 cylinders + 2 tori + the top plane)."""
    from OCP.BRepBuilderAPI import (
        BRepBuilderAPI_MakeEdge,
        BRepBuilderAPI_MakeFace,
        BRepBuilderAPI_MakeWire,
    )
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeRevol
    from OCP.GC import GC_MakeArcOfCircle
    from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt

    def p(r, z):
        return gp_Pnt(r, 0.0, z)

    wire = BRepBuilderAPI_MakeWire()
    pts = [q for q in PROFILE if not isinstance(q, str)]
    arcs = {i for i, q in enumerate(PROFILE) if isinstance(q, str)}
    k = 0
    for i in range(len(PROFILE) - 1):
        if i in arcs:
            continue
        a = PROFILE[i]
        if i + 1 in arcs:
            b = PROFILE[i + 2]
            # quarter arcs: the fillet's centre outside the material, the round's inside
            c = (b[0], a[1])
            rr = math.hypot(a[0] - c[0], a[1] - c[1])
            ang = math.atan2(b[1] - c[1], b[0] - c[0]) + (math.atan2(a[1] - c[1], a[0] - c[0])
                                                         - math.atan2(b[1] - c[1],
                                                                      b[0] - c[0])) / 2
            m = (c[0] + rr * math.cos(ang), c[1] + rr * math.sin(ang))
            wire.Add(BRepBuilderAPI_MakeEdge(GC_MakeArcOfCircle(p(*a), p(*m), p(*b)).Value())
                     .Edge())
        else:
            wire.Add(BRepBuilderAPI_MakeEdge(p(*a), p(*PROFILE[i + 1])).Edge())
        k += 1
    wire.Add(BRepBuilderAPI_MakeEdge(p(*pts[-1]), p(*pts[0])).Edge())    # the axis
    face = BRepBuilderAPI_MakeFace(wire.Wire(), True).Face()
    return BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)),
                                 2 * math.pi).Shape()


def moved(shape, tf: Transform):
    """``shape`` moved rigidly by ``tf`` (OCCT's units)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.gp import gp_Trsf

    m = tf.as_matrix()
    t = gp_Trsf()
    t.SetValues(*m[0], *m[1], *m[2])
    return BRepBuilderAPI_Transform(shape, t, True).Shape()


def occt_distance(a, b) -> float:
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape

    d = BRepExtrema_DistShapeShape(a, b)
    d.Perform()
    return d.Value()


def occt_common(a, b) -> float:
    """Volume of ``BRepAlgoAPI_Common`` (the boolean built and measured)."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Common
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    c = BRepAlgoAPI_Common(a, b)
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(c.Shape(), props)
    return props.Mass()


def occt_section(a, b) -> int:
    """Edges of ``BRepAlgoAPI_Section`` (the intersection curves)."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Section
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer

    s = BRepAlgoAPI_Section(a, b)
    ex, n = TopExp_Explorer(s.Shape(), TopAbs_EDGE), 0
    while ex.More():
        n += 1
        ex.Next()
    return n


def placements(shape, k: int, size: float, only=None) -> list[tuple[str, float, Transform]]:
    """``k`` poses of the second copy (OCCT units): random orientation and
    direction, moved until OCCT's distance is 1e-3 or 1e-5 of the size (free)
    or 1e-7 (grazing), or from 1e-7 pushed on by 1e-4, 1e-3, 1e-2 of it."""
    kinds = [("free", 1e-3), ("free", 1e-5), ("graze", 1e-7), ("in", -1e-4), ("in", -1e-3),
             ("in", -1e-2)]
    out = []
    for i in range(k):
        if only and i not in only:
            out.append(("skipped", 0.0, Transform.identity()))
            continue
        R = Rotation.random(random_state=200 + i).as_matrix()
        rng = np.random.default_rng(200 + i)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        c = rng.uniform(-0.3, 0.3, size=3) * size       # aim off the axis
        kind, target = kinds[i % len(kinds)]
        gap = max(target, 1e-7) * size
        s = size
        for _ in range(20):
            dist = occt_distance(shape, moved(shape, Transform(R, s * d + c)))
            if abs(dist - gap) < 1e-3 * gap:
                break
            s -= dist - gap
        if target < 0:
            s += target * size                          # pushed in along d
        out.append((f"{kind} {target:+.0e}", dist, Transform(R, s * d + c)))
    return out


def scene_file(part, poses: list[Transform], unit: float, path: str) -> None:
    """A USD scene of the part at the identity and a second copy whose
    transform is time-sampled: placement ``i`` at time code ``i``."""
    stage = new_stage(None, 1.0)
    from pxr import Gf, UsdGeom

    UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/World"))
    author_solid(stage, part.solid, "/World/A")
    prim = author_solid(stage, part.solid, "/World/B")
    op = UsdGeom.Xformable(prim).GetOrderedXformOps()[0]
    for i, tf in enumerate(poses):
        world = Transform(tf.matrix3, unit * tf.translation) @ part.solid.pose
        op.Set(Gf.Matrix4d(world.as_matrix().T.tolist()), float(i))   # USD: row vectors
    export_layer(stage, path)


def best(fn, repeat: int):
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--placements", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", type=int, nargs="*", help="placement indices to run")
    args = ap.parse_args()
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    shape = screw()
    with tempfile.TemporaryDirectory() as tmp:
        step = str(Path(tmp) / "screw.step")
        saved = os.dup(1)
        with open(os.devnull, "w") as null:         # OCCT's writer talks on fd 1
            os.dup2(null.fileno(), 1)
            try:
                w = STEPControl_Writer()
                w.Transfer(shape, STEPControl_AsIs)
                status = w.Write(step)
            finally:
                os.dup2(saved, 1)
                os.close(saved)
        assert status == IFSelect_RetDone
        imp = import_step(step)
        (part,) = imp.solids
        lo, hi = part.solid.bounds()
        unit = float((hi[2] - lo[2]) / 13.0)        # OCCT writes mm, cadlink reads metres
        size = 13.0
        poses = placements(shape, args.placements, size, args.only)
        usd = str(Path(tmp) / "screws.usda")
        scene_file(part, [tf for *_, tf in poses], unit, usd)
        scene = load_scene(usd)
    kinds = [f.kind for f in part.faces]
    print(f"# {platform.processor() or platform.machine()}, numpy {np.__version__}")
    print(f"## two screws ({len(kinds)} faces: "
          + ", ".join(f"{kinds.count(x)} {x}" for x in sorted(set(kinds)))
          + f"; unmapped {len(imp.unmapped)}), {len(poses)} placements, best of {args.repeat}")
    print(f"{'#':>2s} {'placement':>10s} {'common vol':>10s} {'sect':>4s} {'cadlink':>8s} "
          f"{'curves':>6s} {'agree':>5s} {'check ms':>9s} {'Common ms':>9s} {'Section ms':>10s}"
          f" {'/Common':>7s}")
    rows = []
    check(scene, [0.0], progress=False)                 # warm caches (numba, imports)
    for i, (label, _, tf) in enumerate(poses):
        if args.only and i not in args.only:
            continue
        sb = moved(shape, tf)

        def run(i=i):
            r = check(scene, [float(i)], progress=False)
            return r, report(r)

        tc, (r, _) = best(run, args.repeat)
        to, vol = best(lambda sb=sb: occt_common(shape, sb), args.repeat)
        ts, nsec = best(lambda sb=sb: occt_section(shape, sb), args.repeat)
        pairs = r.frames[0].pairs
        colliding = bool(pairs and pairs[0].colliding)
        ncurves = sum(len(p.polylines) for p in pairs)
        occt_in = vol > 1e-12 * size ** 3
        occt_touch = nsec > 0 or occt_distance(shape, sb) <= 1e-9 * size
        agree = colliding == occt_in or (colliding and occt_touch)
        rows.append((tc, to, ts, agree))
        print(f"{i:2d} {label:>10s} {vol:10.2e} {nsec:4d} {colliding!s:>8s} {ncurves:6d} "
              f"{agree!s:>5s} {tc * 1e3:9.1f} {to * 1e3:9.1f} {ts * 1e3:10.1f} {tc / to:7.2f}")
    rc = [r[0] / r[1] for r in rows]
    rs = [r[0] / r[2] for r in rows]
    print(f"check / Common: median {statistics.median(rc):.2f}x, worst {max(rc):.2f}x; "
          f"check / Section: median {statistics.median(rs):.2f}x, worst {max(rs):.2f}x; "
          f"check median {statistics.median(r[0] for r in rows) * 1e3:.1f} ms, "
          f"Common median {statistics.median(r[1] for r in rows) * 1e3:.1f} ms; "
          f"verdicts agree {sum(r[3] for r in rows)}/{len(rows)}")


if __name__ == "__main__":
    main()
