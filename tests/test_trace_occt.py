"""Traced intersection curves of two STEP screws against OCCT's
``BRepAlgoAPI_Section``: the crossed shanks of two copies overlapping by
0.01 mm (the shallow contact of ``benchmarks/bench_parts.py``)."""

import itertools
import math

import numpy as np
import pytest

OCP = pytest.importorskip(
    "OCP", reason="STEP import needs OpenCASCADE (pip install 'cadlink[step]')")

from OCP.BRepAdaptor import BRepAdaptor_Curve  # noqa: E402
from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Section  # noqa: E402
from OCP.BRepBuilderAPI import (  # noqa: E402
    BRepBuilderAPI_MakeEdge,
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakeWire,
    BRepBuilderAPI_Transform,
)
from OCP.BRepGProp import BRepGProp  # noqa: E402
from OCP.BRepPrimAPI import BRepPrimAPI_MakeRevol  # noqa: E402
from OCP.GC import GC_MakeArcOfCircle  # noqa: E402
from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt, gp_Trsf  # noqa: E402
from OCP.GProp import GProp_GProps  # noqa: E402
from OCP.IFSelect import IFSelect_RetDone  # noqa: E402
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopoDS import TopoDS  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from cadlink.detector import CollisionRequest, check_solids  # noqa: E402
from cadlink.entities import Transform  # noqa: E402
from cadlink.step import import_step  # noqa: E402


def _screw():
    """Revolved screw (mm): plane, cone tip, cylinder shank r 1.5, torus
    fillet, plane, cylinder head r 3.5, torus round, plane."""
    def p(r, z):
        return gp_Pnt(r, 0.0, z)

    def arc(a, m, b):
        return BRepBuilderAPI_MakeEdge(GC_MakeArcOfCircle(p(*a), p(*m), p(*b)).Value()).Edge()

    w = BRepBuilderAPI_MakeWire()
    pts = [(0.0, 0.0), (0.6, 0.0), (1.5, 1.2), (1.5, 10.0)]
    for a, b in itertools.pairwise(pts):
        w.Add(BRepBuilderAPI_MakeEdge(p(*a), p(*b)).Edge())
    c = math.sqrt(0.5) * 0.5
    w.Add(arc((1.5, 10.0), (2.0 - c, 10.0 + c), (2.0, 10.5)))
    for a, b in (((2.0, 10.5), (3.5, 10.5)), ((3.5, 10.5), (3.5, 12.5))):
        w.Add(BRepBuilderAPI_MakeEdge(p(*a), p(*b)).Edge())
    w.Add(arc((3.5, 12.5), (3.0 + c, 12.5 + c), (3.0, 13.0)))
    for a, b in (((3.0, 13.0), (0.0, 13.0)), ((0.0, 13.0), (0.0, 0.0))):
        w.Add(BRepBuilderAPI_MakeEdge(p(*a), p(*b)).Edge())
    face = BRepBuilderAPI_MakeFace(w.Wire(), True).Face()
    return BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)),
                                 2 * math.pi).Shape()


def test_crossed_shanks_trace_the_occt_section(tmp_path):
    shape = _screw()
    path = str(tmp_path / "screw.step")
    writer = STEPControl_Writer()
    writer.Transfer(shape, STEPControl_AsIs)
    assert writer.Write(path) == IFSelect_RetDone
    (part,) = import_step(path).solids
    # the second shank along y at x = 2.99 mm, z = 5 mm: axes 2.99 apart, r 1.5 each
    R = Rotation.from_rotvec([math.pi / 2, 0.0, 0.0]).as_matrix()
    move = Transform(R, np.array([2.99, 6.0, 5.0]))
    t = gp_Trsf()
    t.SetValues(*move.as_matrix()[0], *move.as_matrix()[1], *move.as_matrix()[2])
    other = BRepBuilderAPI_Transform(shape, t, True).Shape()
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(BRepAlgoAPI_Common(shape, other).Shape(), props)
    assert props.Mass() > 0
    # OCCT's section curves, sampled (mm)
    section = BRepAlgoAPI_Section(shape, other).Shape()
    occt = []
    ex = TopExp_Explorer(section, TopAbs_EDGE)
    while ex.More():
        c = BRepAdaptor_Curve(TopoDS.Edge(ex.Current()))
        for s in np.linspace(c.FirstParameter(), c.LastParameter(), 12):
            q = c.Value(float(s))
            occt.append([q.X(), q.Y(), q.Z()])
        ex.Next()
    occt = np.array(occt)
    assert len(occt)

    a = part.solid
    b = a.posed(Transform(move.matrix3, 1e-3 * move.translation) @ a.pose)
    res = check_solids(a, b, CollisionRequest())
    assert res.colliding and not res.touching and res.polylines
    lines = [1e3 * np.asarray(p) for p in res.polylines]          # metres -> mm
    pts = np.vstack(lines)
    # on both shanks: 1.5 mm from A's axis (z) and from B's (along y at x 2.99, z 5)
    assert np.max(np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 1.5)) < 1e-6
    assert np.max(np.abs(np.hypot(pts[:, 0] - 2.99, pts[:, 2] - 5.0) - 1.5)) < 1e-6
    # every OCCT section point is near a traced chord, every traced point near OCCT's
    seg0 = np.vstack([p[:-1] for p in lines])
    seg1 = np.vstack([p[1:] for p in lines])
    c = seg1 - seg0
    w = occt[:, None, :] - seg0[None]
    s = np.clip(np.einsum("nsj,sj->ns", w, c) / np.einsum("sj,sj->s", c, c), 0, 1)
    near = np.min(np.linalg.norm(w - s[..., None] * c[None], axis=2), axis=1)
    assert len(lines) >= 1 and len(pts) > 10
    assert np.max(near) < 1e-3                                      # chord error, mm
    d = np.min(np.linalg.norm(pts[:, None] - occt[None], axis=2), axis=1)
    step = np.max(np.linalg.norm(np.diff(occt, axis=0), axis=1))
    assert np.max(d) < step
