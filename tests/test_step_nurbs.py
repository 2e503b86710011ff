"""STEP parts with B-spline, offset, revolved and extruded faces map exactly.

Parts built with OCCT (millimetres): a B-spline bump extruded down (B-spline
top and bottom, extrusions of B-spline curves), a pipe swept along a
B-spline, fillets with B-spline blends (variable radius on a box; a slanted
cylinder fused into a box), an offset of the bump (offset surfaces of
B-splines), revolved and extruded B-spline profiles, and a cylinder whose
faces are offset surfaces of a plane and a cylinder. Each is written as STEP
and imported: every face is mapped, every face's points and first partials
equal OCCT's (``BRepAdaptor_Surface.D1``) at random parameters through
:attr:`FaceMap.to_uv`, and the verdicts of pairs placed near contact agree
with ``BRepAlgoAPI_Common`` and ``BRepExtrema_DistShapeShape`` wherever
OCCT's answer is not a tie.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

OCP = pytest.importorskip(
    "OCP", reason="STEP import needs OpenCASCADE (pip install 'cadlink[step]')")

from OCP.Bnd import Bnd_Box  # noqa: E402
from OCP.BRep import BRep_Builder, BRep_Tool  # noqa: E402
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface  # noqa: E402
from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse  # noqa: E402
from OCP.BRepBndLib import BRepBndLib  # noqa: E402
from OCP.BRepBuilderAPI import (  # noqa: E402
    BRepBuilderAPI_MakeEdge,
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakeWire,
    BRepBuilderAPI_NurbsConvert,
    BRepBuilderAPI_Transform,
)
from OCP.BRepClass import BRepClass_FaceClassifier  # noqa: E402
from OCP.BRepExtrema import BRepExtrema_DistShapeShape  # noqa: E402
from OCP.BRepFilletAPI import BRepFilletAPI_MakeFillet  # noqa: E402
from OCP.BRepGProp import BRepGProp  # noqa: E402
from OCP.BRepOffsetAPI import BRepOffsetAPI_MakeOffsetShape, BRepOffsetAPI_MakePipe  # noqa: E402
from OCP.BRepPrimAPI import (  # noqa: E402
    BRepPrimAPI_MakeBox,
    BRepPrimAPI_MakeCone,
    BRepPrimAPI_MakeCylinder,
    BRepPrimAPI_MakePrism,
    BRepPrimAPI_MakeRevol,
    BRepPrimAPI_MakeTorus,
)
from OCP.BRepTools import BRepTools  # noqa: E402
from OCP.collections import Array1_gp_Pnt, Array2_gp_Pnt, HArray1_gp_Pnt  # noqa: E402
from OCP.Geom import (  # noqa: E402
    Geom_Circle,
    Geom_ConicalSurface,
    Geom_CylindricalSurface,
    Geom_OffsetSurface,
    Geom_Plane,
    Geom_SphericalSurface,
    Geom_SurfaceOfLinearExtrusion,
    Geom_SurfaceOfRevolution,
    Geom_ToroidalSurface,
)
from OCP.GeomAbs import GeomAbs_C2  # noqa: E402
from OCP.GeomAPI import (  # noqa: E402
    GeomAPI_Interpolate,
    GeomAPI_PointsToBSpline,
    GeomAPI_PointsToBSplineSurface,
)
from OCP.gp import gp_Ax1, gp_Ax2, gp_Circ, gp_Dir, gp_Pnt, gp_Pnt2d, gp_Trsf, gp_Vec  # noqa: E402
from OCP.GProp import GProp_GProps  # noqa: E402
from OCP.IFSelect import IFSelect_RetDone  # noqa: E402
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_OUT, TopAbs_SOLID  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402
from OCP.TopoDS import TopoDS, TopoDS_Compound  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from cadlink.cli import main  # noqa: E402
from cadlink.detector import check_solids  # noqa: E402
from cadlink.entities import Transform  # noqa: E402
from cadlink.scene import load_scene  # noqa: E402

MM = 1e-3
RNG_SEED = 17


# ---------------------------------------------------------------------------
# OCCT helpers (millimetres)
# ---------------------------------------------------------------------------
def _explore(shape, kind, cast) -> list:
    out, ex = [], TopExp_Explorer(shape, kind)
    while ex.More():
        item = cast(ex.Current())
        if not any(item.IsSame(o) for o in out):
            out.append(item)
        ex.Next()
    return out


def _faces(shape) -> list:
    out, ex = [], TopExp_Explorer(shape, TopAbs_FACE)
    while ex.More():
        out.append(TopoDS.Face(ex.Current()))
        ex.Next()
    return out


def _solid(shape):
    solids = _explore(shape, TopAbs_SOLID, TopoDS.Solid)
    assert len(solids) == 1
    return solids[0]


def _surface_type(face) -> str:
    return str(BRepAdaptor_Surface(face).GetType()).split(".")[-1].removeprefix("GeomAbs_")


def _volume(shape) -> float:
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    return props.Mass()


def _write_step(shape, path: str) -> str:
    writer = STEPControl_Writer()
    writer.Transfer(shape, STEPControl_AsIs)
    assert writer.Write(path) == IFSelect_RetDone
    return path


def _compound(*shapes):
    comp, builder = TopoDS_Compound(), BRep_Builder()
    builder.MakeCompound(comp)
    for s in shapes:
        builder.Add(comp, s)
    return comp


def _fillet(shape, edges):
    f = BRepFilletAPI_MakeFillet(shape)
    for args in edges:
        f.Add(*args)
    f.Build()
    assert f.IsDone()
    return _solid(f.Shape())


# ---------------------------------------------------------------------------
# the parts
# ---------------------------------------------------------------------------
def make_bump():
    """A bicubic B-spline bump (4 x 4 spans, interpolated) extruded 12 mm
    down: B-spline top and bottom, four extrusions of B-spline curves."""
    n = 7
    grid = Array2_gp_Pnt(1, n, 1, n)
    for i in range(n):
        for j in range(n):
            x, y = 30.0 * i / (n - 1), 20.0 * j / (n - 1)
            grid.SetValue(i + 1, j + 1,
                          gp_Pnt(x, y, 10.0 + 2.0 * math.sin(x / 5.0) * math.cos(y / 7.0)))
    srf = GeomAPI_PointsToBSplineSurface(grid, 3, 3, GeomAbs_C2, 1e-6).Surface()
    assert srf.NbUKnots() > 2 and srf.NbVKnots() > 2
    face = BRepBuilderAPI_MakeFace(srf, 1e-6).Face()
    return _solid(BRepPrimAPI_MakePrism(face, gp_Vec(0, 0, -12.0)).Shape())


def _spline(points):
    pts = Array1_gp_Pnt(1, len(points))
    for i, p in enumerate(points):
        pts.SetValue(i + 1, gp_Pnt(*map(float, p)))
    return GeomAPI_PointsToBSpline(pts).Curve()


def make_pipe():
    """A 3 mm circle swept along a cubic B-spline spine: a B-spline tube and
    two planar ends."""
    spine = _spline(((0, 0, 0), (10, 5, 10), (20, -5, 20), (30, 0, 25)))
    wire = BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(spine).Edge()).Wire()
    circ = gp_Circ(gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(spine.DN(spine.FirstParameter(), 1))), 3.0)
    profile = BRepBuilderAPI_MakeFace(
        BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(circ).Edge()).Wire()).Face()
    return _solid(BRepOffsetAPI_MakePipe(wire, profile).Shape())


def make_varfillet():
    """A box with a variable-radius fillet (2 to 4 mm: a B-spline blend) and
    a constant one (a cylinder)."""
    box = BRepPrimAPI_MakeBox(30.0, 20.0, 10.0).Shape()
    edges = _explore(box, TopAbs_EDGE, TopoDS.Edge)
    return _fillet(box, [(2.0, 4.0, edges[0]), (3.0, edges[5])])


def make_cylbox():
    """A slanted cylinder standing out of a box's top, the ellipse where they
    meet filleted (1 mm): a B-spline blend."""
    box = BRepPrimAPI_MakeBox(30.0, 20.0, 10.0).Shape()
    cyl = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(15, 10, 5), gp_Dir(0.3, 0, 1)), 4.0,
                                   15.0).Shape()
    fuse = BRepAlgoAPI_Fuse(box, cyl)
    fuse.Build()
    union = fuse.Shape()
    seams = [e for e in _explore(union, TopAbs_EDGE, TopoDS.Edge)
             if str(BRepAdaptor_Curve(e).GetType()).split("_")[-1] in ("BSplineCurve", "Ellipse")]
    assert seams
    return _fillet(union, [(1.0, e) for e in seams])


def make_offset_bump():
    """The bump offset outward by 1 mm (BRepOffsetAPI_MakeOffsetShape):
    offset surfaces of B-splines, B-spline, cylinder, sphere and plane
    joints."""
    off = BRepOffsetAPI_MakeOffsetShape()
    off.PerformByJoin(make_bump(), 1.0, 1e-7)
    return _solid(off.Shape())


def make_revolved():
    """Three quarters of a turn about z of a profile in the xz plane with a
    cubic B-spline side (several spans) and a rational quadratic B-spline
    top: two surfaces of revolution, planes, a cone."""
    side = _spline(((12, 0, 0), (9, 0, 6), (13, 0, 12), (8, 0, 20)))
    wire = BRepBuilderAPI_MakeWire()
    for a, b in (((2, 0, 0), (12, 0, 0)),):
        wire.Add(BRepBuilderAPI_MakeEdge(gp_Pnt(*a), gp_Pnt(*b)).Edge())
    wire.Add(BRepBuilderAPI_MakeEdge(side).Edge())
    top = _spline(((8, 0, 20), (5, 0, 22.5), (2, 0, 23)))
    wire.Add(BRepBuilderAPI_MakeEdge(top).Edge())
    wire.Add(BRepBuilderAPI_MakeEdge(gp_Pnt(2, 0, 23), gp_Pnt(2, 0, 0)).Edge())
    assert wire.IsDone()
    face = BRepBuilderAPI_MakeFace(wire.Wire(), True).Face()
    revol = BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)),
                                  1.5 * math.pi)
    revol.Build()
    return _solid(revol.Shape())


def make_revolved_circle(alpha: float = 0.7):
    """A torus whose face is a surface of revolution of a circle (the way
    some CAD systems write tori): the circle's angle starts ``alpha`` off the
    radial direction and runs clockwise, so OCCT's v is ``alpha - theta``."""
    shape = BRepPrimAPI_MakeTorus(10.0, 3.0).Shape()
    (face,) = _faces(shape)
    circle = Geom_Circle(gp_Ax2(gp_Pnt(10, 0, 0), gp_Dir(0, 1, 0),
                                gp_Dir(math.cos(alpha), 0, math.sin(alpha))), 3.0)
    surface = Geom_SurfaceOfRevolution(circle, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)))
    BRep_Builder().UpdateFace(face, surface, TopLoc_Location(), 1e-7)
    return _solid(shape)


def make_extruded_circle():
    """A cylinder whose side is written as an extrusion of a clockwise circle
    (its normal against the extrusion): a cylinder with a left-handed
    placement."""
    shape = BRepPrimAPI_MakeCylinder(5.0, 12.0).Shape()
    circle = Geom_Circle(gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(0, 0, -1), gp_Dir(1, 0, 0)), 5.0)
    side = Geom_SurfaceOfLinearExtrusion(circle, gp_Dir(0, 0, 1))
    for face in _faces(shape):
        if type(BRep_Tool.Surface_s(face)).__name__ == "Geom_CylindricalSurface":
            BRep_Builder().UpdateFace(face, side, TopLoc_Location(), 1e-7)
    return _solid(shape)


def make_extruded():
    """A closed periodic B-spline outline extruded 8 mm: a periodic
    extrusion and two planes."""
    h = HArray1_gp_Pnt(1, 6)
    for i in range(6):
        a = 2 * math.pi * i / 6
        r = 10.0 + 3.0 * math.cos(3 * a)
        h.SetValue(i + 1, gp_Pnt(r * math.cos(a), r * math.sin(a), 0.0))
    interp = GeomAPI_Interpolate(h, True, 1e-9)
    interp.Perform()
    curve = interp.Curve()
    assert curve.IsPeriodic()
    wire = BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(curve).Edge()).Wire()
    face = BRepBuilderAPI_MakeFace(wire, True).Face()
    return _solid(BRepPrimAPI_MakePrism(face, gp_Vec(0, 0, 8.0)).Shape())


def make_nurbs_plate():
    """A plate with two drilled holes, converted to NURBS: B-spline planes
    with circular inner wires (rational B-spline pcurves: curve-edge holes)
    and periodic B-spline hole walls."""
    shape = BRepPrimAPI_MakeBox(40.0, 30.0, 8.0).Shape()
    for x, y, r in ((12.0, 15.0, 5.0), (28.0, 12.0, 3.0)):
        drill = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(x, y, -5.0), gp_Dir(0, 0, 1)), r,
                                         20.0).Shape()
        cut = BRepAlgoAPI_Cut(shape, drill)
        cut.Build()
        shape = cut.Shape()
    return _solid(BRepBuilderAPI_NurbsConvert(_solid(shape), True).Shape())


def make_nurbs_peg():
    """A cylinder with its top edge filleted (a torus), converted to NURBS:
    periodic B-spline side and blend, B-spline caps trimmed by circles."""
    cyl = BRepPrimAPI_MakeCylinder(6.0, 20.0).Shape()
    top = [e for e in _explore(cyl, TopAbs_EDGE, TopoDS.Edge)
           if str(BRepAdaptor_Curve(e).GetType()).endswith("Circle")
           and BRepAdaptor_Curve(e).Value(0.0).Z() > 19.0]
    return _solid(BRepBuilderAPI_NurbsConvert(_fillet(cyl, [(2.0, top[0])]), True).Shape())


def _offset_basis(g, d: float):
    """The analytic surface whose offset by d (along S_u x S_v) is ``g``: a
    plane d below, a radius d smaller, a cone's apex moved back."""
    name = type(g).__name__
    if name == "Geom_Plane":
        pos = g.Pln().Position()
        z = pos.Direction()
        n = gp_Vec(z.X(), z.Y(), z.Z()) if pos.Direct() else gp_Vec(-z.X(), -z.Y(), -z.Z())
        return Geom_Plane(pos.Translated(n.Multiplied(-d)))
    if name == "Geom_ConicalSurface":
        c = g.Cone()
        pos, a = c.Position(), c.SemiAngle()
        e = d if pos.Direct() else -d
        z = pos.Direction()
        moved = pos.Translated(gp_Vec(z.X(), z.Y(), z.Z()).Multiplied(e * math.sin(a)))
        return Geom_ConicalSurface(moved, a, c.RefRadius() - e * math.cos(a))
    make, get, radius = {
        "Geom_CylindricalSurface": (Geom_CylindricalSurface, "Cylinder", "Radius"),
        "Geom_SphericalSurface": (Geom_SphericalSurface, "Sphere", "Radius"),
        "Geom_ToroidalSurface": (Geom_ToroidalSurface, "Torus", "MinorRadius")}[name]
    c = getattr(g, get)()
    e = d if c.Position().Direct() else -d
    if name == "Geom_ToroidalSurface":
        return make(c.Position(), c.MajorRadius(), c.MinorRadius() - e)
    return make(c.Position(), getattr(c, radius)() - e)


def make_offset(shape, d: float = 1.5):
    """``shape`` with every face's surface replaced by an offset surface (of
    an analytic basis) of the same geometry and parameters: the pcurves stay
    valid."""
    builder = BRep_Builder()
    for face in _faces(shape):
        g = BRep_Tool.Surface_s(face)
        builder.UpdateFace(face, Geom_OffsetSurface(_offset_basis(g, d), d),
                           TopLoc_Location(), 1e-7)
    return _solid(shape)


PARTS = {"bump": make_bump, "pipe": make_pipe, "varfillet": make_varfillet,
         "cylbox": make_cylbox, "offset_bump": make_offset_bump, "revolved": make_revolved,
         "revolved_circle": make_revolved_circle, "extruded": make_extruded,
         "extruded_circle": make_extruded_circle,
         "nurbs_plate": make_nurbs_plate, "nurbs_peg": make_nurbs_peg,
         "offset_cylinder": lambda: make_offset(BRepPrimAPI_MakeCylinder(6.0, 15.0).Shape()),
         "offset_cone": lambda: make_offset(BRepPrimAPI_MakeCone(3.0, 6.0, 10.0).Shape()),
         "offset_torus": lambda: make_offset(BRepPrimAPI_MakeTorus(10.0, 3.0).Shape())}
# The OCCT face types each part must hold (what the mapping is tested on).
HOLDS = {"bump": {"BSplineSurface", "SurfaceOfExtrusion"}, "pipe": {"BSplineSurface"},
         "varfillet": {"BSplineSurface"}, "cylbox": {"BSplineSurface"},
         "offset_bump": {"OffsetSurface", "BSplineSurface"},
         "revolved": {"SurfaceOfRevolution"}, "revolved_circle": {"SurfaceOfRevolution"},
         "extruded": {"SurfaceOfExtrusion"}, "extruded_circle": {"SurfaceOfExtrusion"},
         "nurbs_plate": {"BSplineSurface"},
         "nurbs_peg": {"BSplineSurface"},
         "offset_cylinder": {"OffsetSurface"}, "offset_cone": {"OffsetSurface"},
         "offset_torus": {"OffsetSurface"}}
KINDS = {"Plane": {"plane"}, "Cylinder": {"cylinder"}, "Cone": {"cone"}, "Sphere": {"sphere"},
         "Torus": {"torus"}, "BSplineSurface": {"nurbs"}, "BezierSurface": {"nurbs"},
         "SurfaceOfExtrusion": {"nurbs", "cylinder"},
         "SurfaceOfRevolution": {"curveRevolution", "torus", "sphere"},
         "OffsetSurface": {"offset", "plane", "cylinder", "cone", "sphere", "torus"}}


@pytest.fixture(scope="module")
def parts():
    return {name: make() for name, make in PARTS.items()}


@pytest.fixture(scope="module")
def files(parts, tmp_path_factory):
    d = tmp_path_factory.mktemp("step_nurbs")
    return {name: _write_step(shape, str(d / f"{name}.step")) for name, shape in parts.items()}


@pytest.fixture(scope="module")
def imported(files):
    step = pytest.importorskip("cadlink.step")
    return {name: step.import_step(path) for name, path in files.items()}


# ---------------------------------------------------------------------------
# faces
# ---------------------------------------------------------------------------
def test_parts_hold_the_face_types(parts):
    for name, shape in parts.items():
        types = {_surface_type(f) for f in _faces(shape)}
        assert HOLDS[name] <= types, (name, types)


@pytest.mark.parametrize("name", PARTS)
def test_every_face_mapped(imported, parts, name):
    """No face left over; each face has a kind its OCCT type maps to, and
    exactly (deviation 0 for the surface)."""
    imp = imported[name]
    assert imp.unmapped == [], imp.unmapped
    (sm,) = imp.solids
    assert len(sm.faces) == len(_faces(parts[name]))
    assert sm.solid.closed
    for fm in sm.faces:
        t = _surface_type(fm.face)
        assert fm.kind in KINDS[t], (name, fm.index, t, fm.kind)


def _occ_d1(face, u, v) -> np.ndarray:
    """OCCT's point and first partials ``(n, 3, 3)`` on the face (an imported
    face: metres, like the file's lengths once read)."""
    srf = BRepAdaptor_Surface(face)
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    out = np.empty((len(u), 3, 3))
    for k in range(len(u)):
        srf.D1(float(u[k]), float(v[k]), p, du, dv)
        out[k] = [(p.X(), p.Y(), p.Z()), (du.X(), du.Y(), du.Z()), (dv.X(), dv.Y(), dv.Z())]
    return out


@pytest.mark.parametrize("name", PARTS)
def test_faces_agree_with_occt(imported, name):
    """Points and first partials at random (u, v) of each face's parameter
    box, through ``to_uv`` (affine: its Jacobian from two probes), equal
    OCCT's to 1e-9 of the part's size."""
    rng = np.random.default_rng(RNG_SEED)
    (sm,) = imported[name].solids
    lo, hi = sm.solid.bounds()
    size = float(np.linalg.norm(hi - lo))
    for fm in sm.faces:
        u0, u1, v0, v1 = BRepTools.UVBounds_s(fm.face)
        u, v = rng.uniform(u0, u1, 40), rng.uniform(v0, v1, 40)
        occ = _occ_d1(fm.face, u, v)
        uv = fm.to_uv(u, v)
        J = np.column_stack([fm.to_uv(np.array([1.0]), np.array([0.0]))[0]
                             - fm.to_uv(np.array([0.0]), np.array([0.0]))[0],
                             fm.to_uv(np.array([0.0]), np.array([1.0]))[0]
                             - fm.to_uv(np.array([0.0]), np.array([0.0]))[0]])
        ev = fm.entity.evaluate(uv[:, 0], uv[:, 1], 1, sm.solid.pose)
        where = f"{name} face {fm.index} ({fm.kind})"
        err = np.abs(ev.p - occ[:, 0]).max()
        assert err <= 1e-9 * size, f"{where}: points off by {err:.3g} m"
        # chain rule: d/du_occt = J[0, 0] x_u + J[1, 0] x_v
        du = J[0, 0] * ev.du + J[1, 0] * ev.dv
        dv = J[0, 1] * ev.du + J[1, 1] * ev.dv
        scale = np.abs(occ[:, 1:]).max()
        assert np.abs(du - occ[:, 1]).max() <= 1e-9 * max(scale, size), where
        assert np.abs(dv - occ[:, 2]).max() <= 1e-9 * max(scale, size), where


def _edge_samples(face) -> np.ndarray:
    """Dense points of a face's edges ``(n, 3)`` (m)."""
    out = []
    for edge in _explore(face, TopAbs_EDGE, TopoDS.Edge):
        c = BRepAdaptor_Curve(edge)
        for t in np.linspace(c.FirstParameter(), c.LastParameter(), 2001):
            p = c.Value(float(t))
            out.append((p.X(), p.Y(), p.Z()))
    return np.array(out)


BAND = 1e-4   # m: samples this close to a face's edges are not judged


@pytest.mark.parametrize("name", PARTS)
def test_trimming_agrees_with_occt(imported, name):
    """Random (u, v) of each face's parameter box: material exactly where
    OCCT's classifier says IN (OUT: not material), away from the edges; the
    loops' curve edges are OCCT's pcurves."""
    rng = np.random.default_rng(RNG_SEED + 1)
    (sm,) = imported[name].solids
    judged = 0
    for fm in sm.faces:
        u0, u1, v0, v1 = BRepTools.UVBounds_s(fm.face)
        u, v = rng.uniform(u0, u1, 60), rng.uniform(v0, v1, 60)
        occ = _occ_d1(fm.face, u, v)[:, 0]
        far = cKDTree(_edge_samples(fm.face)).query(occ)[0] > BAND
        state = np.array([BRepClass_FaceClassifier(fm.face, gp_Pnt2d(float(a), float(b)),
                                                   1e-9).State()
                          for a, b in zip(u, v, strict=True)])
        material = np.asarray(fm.entity.material(fm.to_uv(u, v), fm.holes))
        where = f"{name} face {fm.index} ({fm.kind})"
        inside, outside = far & (state == TopAbs_IN), far & (state == TopAbs_OUT)
        assert np.all(material[inside] == 1), where
        assert np.all(material[outside] == 0), where
        judged += int(inside.sum() + outside.sum())
    assert judged > 0


def test_pcurves_are_exact_curve_edges(imported):
    """The B-spline and conic pcurves of these parts are nurbs loop edges
    (no polylines): some faces of the pipe, the fillets, the offset, the
    revolved and the extruded parts have them, and the loops close OCCT's
    pcurve gaps only (deviation ~ 0)."""
    for name in ("pipe", "varfillet", "cylbox", "offset_bump", "revolved", "extruded",
                 "nurbs_plate", "nurbs_peg"):
        (sm,) = imported[name].solids
        curved = [fm for fm in sm.faces
                  if any(loop.has_curves for e in (fm.entity, *fm.holes)
                         for loop in e.region.loops)]
        assert curved, name
        assert max(fm.deviation for fm in sm.faces) <= 1e-9, name


@pytest.mark.parametrize("name", PARTS)
def test_scene_round_trip(imported, files, name):
    """The scene read from the STEP file (through its USD, in memory) holds
    the same entities: equal surfaces (nurbs, curveRevolution and offset
    attributes) and regions (curve edges included), points equal at random
    parameters."""
    rng = np.random.default_rng(RNG_SEED + 2)
    (sm,) = imported[name].solids
    (ss,) = load_scene(files[name]).solids
    got = {e.name: e for e in ss.solid.entities}
    for fm in sm.faces:
        for e in (fm.entity, *fm.holes):
            other = got[e.name]
            a, b = other.region, e.region
            assert (a.u_range, a.v_range) == (b.u_range, b.v_range), e.name
            assert a.loops == b.loops, e.name
            if e.surface is not None and not e.is_negative:
                assert other.surface == e.surface, e.name
                u0, u1, v0, v1 = BRepTools.UVBounds_s(fm.face)
                uv = fm.to_uv(rng.uniform(u0, u1, 20), rng.uniform(v0, v1, 20))
                np.testing.assert_allclose(other.points(uv[:, 0], uv[:, 1]),
                                           e.points(uv[:, 0], uv[:, 1]), rtol=0, atol=1e-12)


def test_cli_import_step_maps_every_face(files, tmp_path, capsys):
    out = tmp_path / "cylbox.usda"
    assert main(["import-step", files["cylbox"], "--out", str(out)]) == 0
    assert out.is_file()
    assert "not mapped" not in capsys.readouterr().out


# ---------------------------------------------------------------------------
# verdicts near contact against OCCT
# ---------------------------------------------------------------------------
def _trsf(R: np.ndarray, t: np.ndarray) -> gp_Trsf:
    trsf = gp_Trsf()
    trsf.SetValues(*R[0], t[0], *R[1], t[1], *R[2], t[2])
    return trsf


def _moved(shape, R, t):
    return BRepBuilderAPI_Transform(shape, _trsf(R, t), True).Shape()


def _occ_distance(a, b) -> float:
    d = BRepExtrema_DistShapeShape(a, b)
    d.Perform()
    assert d.IsDone()
    return d.Value()


def _common(a, b) -> float:
    op = BRepAlgoAPI_Common(a, b)
    op.Build()
    assert op.IsDone()
    return _volume(op.Shape())


def _approach(a, b, R, start, direction, steps: int = 6) -> tuple[float, float]:
    """Translate b (rotated by R) from ``start`` along ``direction`` towards a
    by OCCT's distance at each step (conservative advancement: a step of the
    current distance cannot make them overlap); returns the travel s (mm)
    and the distance left there."""
    s = 0.0
    for _ in range(steps):
        dist = _occ_distance(a, _moved(b, R, start + s * direction))
        if dist < 1e-3:
            break
        s += dist
    return s, dist


def _box(shape) -> tuple[np.ndarray, np.ndarray]:
    box = Bnd_Box()
    BRepBndLib.Add_s(shape, box)
    p, q = box.CornerMin(), box.CornerMax()
    return np.array([p.X(), p.Y(), p.Z()]), np.array([q.X(), q.Y(), q.Z()])


# (fixed part, moving part, (dx, dy) mm off the boxes' centres): the moving
# one is dropped onto the fixed one from above, then placed 0.3 mm short of
# OCCT's contact, 0.05 mm and 0.3 mm past it. The NURBS peg (radius 6) lands
# on the rim of the plate's 5 mm hole: a ring of B-spline plane trimmed by
# curve edges on both.
PAIRS = [("varfillet", "revolved", (0.0, 0.0)), ("pipe", "bump", (0.0, 0.0)),
         ("nurbs_plate", "nurbs_peg", (-8.0, 0.0))]
DELTAS = (-0.3, 0.05, 0.3)
TIE_DISTANCE = 1e-3      # mm
TIE_VOLUME = 1e-4        # mm^3


@pytest.mark.parametrize(("fixed", "moving", "shift"), PAIRS,
                         ids=[f"{a}-{b}" for a, b, _ in PAIRS])
def test_verdicts_agree_with_occt(parts, imported, fixed, moving, shift):
    """Near-contact placements: cadlink collides exactly where OCCT's common
    volume is > 0 and is free where OCCT's distance is > 0 (ties skipped)."""
    A, B = parts[fixed], parts[moving]
    la, ha = _box(A)
    lb, hb = _box(B)
    start = 0.5 * (la + ha) - 0.5 * (lb + hb)
    start[:2] += shift
    start[2] = ha[2] - lb[2] + 5.0
    down = np.array([0.0, 0.0, -1.0])
    travel, left = _approach(A, B, np.eye(3), start, down)
    sa, sb = imported[fixed].solids[0].solid, imported[moving].solids[0].solid
    seen = set()
    for delta in DELTAS:
        at = start + (travel + left + delta) * down
        placed = _moved(B, np.eye(3), at)
        dist, common = _occ_distance(A, placed), _common(A, placed)
        if dist < TIE_DISTANCE and common < TIE_VOLUME:
            continue                                   # a tie for OCCT
        occt = common >= TIE_VOLUME
        t0 = time.perf_counter()
        res = check_solids(sa, sb, pose_b=Transform(np.eye(3), at * MM) @ sb.pose)
        where = (f"{fixed}/{moving} at {delta:+} mm: OCCT distance {dist:.3g} mm, common "
                 f"{common:.3g} mm^3; cadlink {res.colliding} ({res.kind}, "
                 f"{time.perf_counter() - t0:.2f} s)")
        assert res.colliding == occt, where
        seen.add(occt)
    assert seen == {True, False}


def test_cli_check_on_a_step_pair(parts, tmp_path, capsys):
    """``cadlink check`` of a STEP file holding the NURBS plate and peg:
    exit 1 where OCCT finds them overlapping (0.3 mm past contact), 0 where
    its distance is 0.3 mm."""
    A, B = parts["nurbs_plate"], parts["nurbs_peg"]
    la, ha = _box(A)
    lb, hb = _box(B)
    start = 0.5 * (la + ha) - 0.5 * (lb + hb) + np.array([-8.0, 0.0, 0.0])
    start[2] = ha[2] - lb[2] + 5.0
    down = np.array([0.0, 0.0, -1.0])
    travel, left = _approach(A, B, np.eye(3), start, down)
    for delta, code in ((0.3, 1), (-0.3, 0)):
        placed = _moved(B, np.eye(3), start + (travel + left + delta) * down)
        assert (_common(A, placed) > TIE_VOLUME) == (code == 1)
        path = _write_step(_compound(A, placed), str(tmp_path / f"pair{code}.step"))
        capsys.readouterr()
        assert main(["check", path, "--no-progress"]) == code, capsys.readouterr().out
