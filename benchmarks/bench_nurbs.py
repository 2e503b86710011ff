"""NURBS entities: evaluation throughput, and verdicts on filleted parts vs OCCT.

(a) Points per second of ``Surface.evaluate(u, v, 2)`` (points, first and
    second partials): a bicubic Bezier patch, the same patch as a degree-3
    single-span NURBS, and a rational multi-span NURBS of degree 6 x 10 (14 x 10
    spans, like the B-spline faces of OCCT's linkrods.step).
(b) Two copies of a box with all twelve edges filleted (OCP's
    ``BRepFilletAPI_MakeFillet``: 6 planes, 12 cylinders, 8 spheres), written
    to STEP and mapped by ``cadlink.step.import_step``, placed near contact at
    random orientations (half 1e-4 apart, half 1e-4 into each other, by
    OCCT's distance): cadlink's exact verdict (``check_solids``, first
    witness only) against OCCT's ``BRepAlgoAPI_Common`` (+ its volume) and
    ``BRepExtrema_DistShapeShape`` on the same placed shapes; times as ratios
    cadlink / OCCT, median and worst over the placements, and whether the
    verdicts agree.

Run: python benchmarks/bench_nurbs.py [--points N] [--placements K] [--repeat R]
(needs OCP for part b: pip install ".[step]")
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from cadlink.detector import CollisionRequest, check_solids
from cadlink.entities import Nurbs, Transform
from cadlink.entities.bicubic import Bicubic


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def clamped(p: int, spans: int) -> np.ndarray:
    return np.concatenate([np.zeros(p + 1), np.linspace(0, 1, spans + 1)[1:-1], np.ones(p + 1)])


def evaluation(n: int, repeat: int) -> None:
    rng = np.random.default_rng(0)
    P = rng.normal(size=(4, 4, 3))
    bic = Bicubic(P.reshape(16, 3), "bezier")
    single = Nurbs(3, 3, clamped(3, 1), clamped(3, 1), P)
    uv = rng.uniform(0, 1, (2, 1000))
    same = np.abs(bic.points(*uv) - single.points(*uv)).max()
    p, q, su, sv = 6, 10, 14, 10
    multi = Nurbs(p, q, clamped(p, su), clamped(q, sv), rng.normal(size=(p + su, q + sv, 3)),
                  rng.uniform(0.5, 2.0, (p + su, q + sv)))
    u, v = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    print(f"## (a) evaluation, order 2, N = {n:,} points, best of {repeat} "
          f"(the single-span NURBS equals the bicubic to {same:.1e})")
    print(f"{'surface':36s} {'time [s]':>9s} {'Mpts/s':>8s} {'vs bicubic':>11s}")
    base = None
    for name, s in (("bicubic (bezier)", bic), ("nurbs 3x3, 1 span", single),
                    (f"nurbs 6x10 rational, {su}x{sv} spans", multi)):
        t = best_of(lambda s=s: s.evaluate(u, v, 2), repeat)
        base = base or t
        print(f"{name:36s} {t:9.3f} {n / t / 1e6:8.2f} {t / base:10.2f}x")
    small = rng.uniform(0, 1, (2, 30))
    print(f"{'per call, 30 points [us]':36s}", "  ".join(
        f"{name} {best_of(lambda s=s: s.evaluate(*small, 2), 200) * 1e6:.0f}"
        for name, s in (("bicubic", bic), ("nurbs 3x3", single), ("nurbs 6x10", multi))))


# ---------------------------------------------------------------------------
# (b) filleted parts against OCCT
# ---------------------------------------------------------------------------
def filleted_box(size=(1.0, 0.6, 0.4), radius: float = 0.1):
    from OCP.BRepFilletAPI import BRepFilletAPI_MakeFillet
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    sx, sy, sz = size
    box = BRepPrimAPI_MakeBox(gp_Pnt(-sx / 2, -sy / 2, -sz / 2), sx, sy, sz).Shape()
    mk = BRepFilletAPI_MakeFillet(box)
    ex = TopExp_Explorer(box, TopAbs_EDGE)
    while ex.More():
        mk.Add(radius, TopoDS.Edge(ex.Current()))
        ex.Next()
    return mk.Shape()


def _moved(shape, tf: Transform):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.gp import gp_Trsf

    m = tf.as_matrix()
    t = gp_Trsf()
    t.SetValues(*m[0], *m[1], *m[2])
    return BRepBuilderAPI_Transform(shape, t, True).Shape()


def _occt_distance(a, b) -> float:
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape

    d = BRepExtrema_DistShapeShape(a, b)
    d.Perform()
    return d.Value()


def _occt_common(a, b) -> float:
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Common
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    c = BRepAlgoAPI_Common(a, b)
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(c.Shape(), props)
    return props.Mass()


def placements(shape, k: int, gap: float):
    """``k`` poses of the second copy: a random orientation, then moved along
    a random direction until OCCT's distance to the first is ``gap`` (a few
    secant steps), and for every other one ``2 gap`` further in (overlapping
    by about ``gap``)."""
    out = []
    for i in range(k):
        R = Rotation.random(random_state=100 + i).as_matrix()
        d = np.random.default_rng(100 + i).normal(size=3)
        d /= np.linalg.norm(d)
        s = 1.5
        for _ in range(8):
            dist = _occt_distance(shape, _moved(shape, Transform(R, s * d)))
            if abs(dist - gap) < 1e-9:
                break
            s -= dist - gap
        if i % 2:
            s -= 2 * gap
        out.append(Transform(R, s * d))
    return out


def fillets(k: int, repeat: int) -> None:
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    from cadlink.step import import_step

    shape = filleted_box()
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "filleted.step")
        w = STEPControl_Writer()
        w.Transfer(shape, STEPControl_AsIs)
        assert w.Write(path) == IFSelect_RetDone
        imp = import_step(path)
    (part,) = imp.solids
    # OCCT writes millimetres, cadlink reads metres: poses are scaled by unit
    lo, hi = part.solid.bounds()
    unit = float(hi[0] / 0.5)
    assert np.allclose(hi / unit, [0.5, 0.3, 0.2], rtol=1e-6) and np.allclose(lo, -hi), (lo, hi)
    kinds = [f.kind for f in part.faces]
    print(f"\n## (b) two filleted boxes 1 x 0.6 x 0.4, r = 0.1 ({len(kinds)} faces: "
          + ", ".join(f"{kinds.count(x)} {x}" for x in sorted(set(kinds)))
          + f"; unmapped {len(imp.unmapped)}), {k} placements 1e-4 apart / into each other,"
          f" median of {repeat}")
    gap = 1e-4
    poses = placements(shape, k, gap)
    req = CollisionRequest(first_only=True, curves=False)     # a verdict, no polylines
    a = part.solid
    rows = []
    print(f"{'#':>2s} {'OCCT dist':>10s} {'common vol':>10s} {'cadlink':>8s} {'agree':>5s} "
          f"{'cadlink ms':>10s} {'Common ms':>10s} {'Dist ms':>9s}")
    for i, tf in enumerate(poses):
        b = a.posed(Transform(tf.matrix3, unit * tf.translation) @ a.pose)
        sb = _moved(shape, tf)

        def med(fn):
            ts = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                out = fn()
                ts.append(time.perf_counter() - t0)
            return statistics.median(ts), out

        tc, verdict = med(lambda b=b: check_solids(a, b, req))
        to, vol = med(lambda sb=sb: _occt_common(shape, sb))
        td, dist = med(lambda sb=sb: _occt_distance(shape, sb))
        occt = dist <= 0.0 or vol > 0.0
        rows.append((tc, to, td, verdict.colliding == occt))
        print(f"{i:2d} {dist:10.2e} {vol:10.2e} {verdict.colliding!s:>8s} "
              f"{verdict.colliding == occt!s:>5s} {tc * 1e3:10.1f} {to * 1e3:10.1f} "
              f"{td * 1e3:9.1f}")
    rc = [r[0] / r[1] for r in rows]
    rd = [r[0] / r[2] for r in rows]
    print(f"cadlink / Common: median {statistics.median(rc):.2f}x, worst {max(rc):.2f}x;  "
          f"cadlink / DistShapeShape: median {statistics.median(rd):.2f}x, worst {max(rd):.2f}x;"
          f"  verdicts agree {sum(r[3] for r in rows)}/{len(rows)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--placements", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, numpy {np.__version__}")
    evaluation(args.points, args.repeat)
    try:
        import OCP  # noqa: F401
    except ImportError:                                  # pragma: no cover
        print("\n(b) skipped: OCP is not installed (pip install '.[step]')")
        return
    fillets(args.placements, args.repeat)


if __name__ == "__main__":
    main()
