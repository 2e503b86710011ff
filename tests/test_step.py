"""STEP import (cadlink.step) against OpenCASCADE itself.

The fixtures build solids with OCCT (millimetres, OCCT's default unit) and
write them as STEP files; the tests import them with :func:`cadlink.step.import_step`
and compare, face by face and solid by solid, with what OCCT says about the
same shapes: points of every face, in/out classification of its trimming,
volumes, and interference verdicts (``BRepAlgoAPI_Common``).
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter

import numpy as np
import pytest

OCP = pytest.importorskip(
    "OCP", reason="STEP import needs OpenCASCADE (pip install 'cadlink[step]')")

import trimesh  # noqa: E402
from OCP.Bnd import Bnd_Box  # noqa: E402
from OCP.BRep import BRep_Builder  # noqa: E402
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface  # noqa: E402
from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Cut  # noqa: E402
from OCP.BRepBndLib import BRepBndLib  # noqa: E402
from OCP.BRepBuilderAPI import (  # noqa: E402
    BRepBuilderAPI_MakeEdge,
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakeWire,
    BRepBuilderAPI_NurbsConvert,
    BRepBuilderAPI_Transform,
)
from OCP.BRepClass import BRepClass_FaceClassifier  # noqa: E402
from OCP.BRepFilletAPI import BRepFilletAPI_MakeFillet  # noqa: E402
from OCP.BRepGProp import BRepGProp  # noqa: E402
from OCP.BRepPrimAPI import (  # noqa: E402
    BRepPrimAPI_MakeBox,
    BRepPrimAPI_MakeCylinder,
    BRepPrimAPI_MakePrism,
    BRepPrimAPI_MakeRevol,
)
from OCP.BRepTools import BRepTools  # noqa: E402
from OCP.collections import Array1_gp_Pnt, HArray1_gp_Pnt  # noqa: E402
from OCP.GC import GC_MakeArcOfCircle, GC_MakeArcOfEllipse  # noqa: E402
from OCP.Geom import Geom_BezierCurve  # noqa: E402
from OCP.GeomAPI import GeomAPI_Interpolate  # noqa: E402
from OCP.gp import (  # noqa: E402
    gp_Ax1,
    gp_Ax2,
    gp_Dir,
    gp_Elips,
    gp_Pnt,
    gp_Pnt2d,
    gp_Trsf,
    gp_Vec,
)
from OCP.GProp import GProp_GProps  # noqa: E402
from OCP.IFSelect import IFSelect_RetDone  # noqa: E402
from OCP.STEPCAFControl import STEPCAFControl_Writer  # noqa: E402
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer  # noqa: E402
from OCP.TCollection import TCollection_ExtendedString  # noqa: E402
from OCP.TDataStd import TDataStd_Name  # noqa: E402
from OCP.TDocStd import TDocStd_Document  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_OUT, TopAbs_SOLID  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402
from OCP.TopoDS import TopoDS, TopoDS_Compound  # noqa: E402
from OCP.XCAFDoc import XCAFDoc_DocumentTool  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from cadlink.cli import main  # noqa: E402
from cadlink.detector import check_solids  # noqa: E402
from cadlink.entities import CadlinkError, Transform  # noqa: E402
from cadlink.incomplete import Incomplete  # noqa: E402
from cadlink.scene import load_scene  # noqa: E402

MM = 1e-3  # metres per millimetre (the unit of every fixture file)

# Plate: 100 x 60 x 10 mm with three drilled holes (centre x, y, radius).
PLATE = (100.0, 60.0, 10.0)
HOLES = ((25.0, 30.0, 8.0), (75.0, 30.0, 8.0), (50.0, 12.0, 4.0))
# Peg: radius 7.9 mm (0.1 mm clearance in an 8 mm hole), 30 mm long, its
# top circular edge filleted (a torus face).
PEG_R, PEG_H, PEG_FILLET = 7.9, 30.0, 2.0
# Filleted block: 40 x 30 x 20 mm, every edge rounded with radius 4 mm.
BLOCK, BLOCK_FILLET = (40.0, 30.0, 20.0), 4.0


# ---------------------------------------------------------------------------
# OCCT helpers
# ---------------------------------------------------------------------------
def _faces(shape) -> list:
    """Faces in TopExp_Explorer order (the order of FaceMap.index)."""
    out, ex = [], TopExp_Explorer(shape, TopAbs_FACE)
    while ex.More():
        out.append(TopoDS.Face(ex.Current()))
        ex.Next()
    return out


def _edges(shape) -> list:
    """Distinct edges (the explorer meets each once per face)."""
    out, ex = [], TopExp_Explorer(shape, TopAbs_EDGE)
    while ex.More():
        edge = TopoDS.Edge(ex.Current())
        if not any(edge.IsSame(e) for e in out):
            out.append(edge)
        ex.Next()
    return out


def _solid(shape):
    """The one solid of a shape (booleans and fillets return compounds)."""
    ex, out = TopExp_Explorer(shape, TopAbs_SOLID), []
    while ex.More():
        out.append(TopoDS.Solid(ex.Current()))
        ex.Next()
    assert len(out) == 1
    return out[0]


def _surface_type(face) -> str:
    return str(BRepAdaptor_Surface(face).GetType()).split(".")[-1].removeprefix("GeomAbs_")


def _types(shape) -> Counter:
    return Counter(_surface_type(f) for f in _faces(shape))


def _volume(shape) -> float:
    """OCCT's volume by its adaptive integration (the default fixed-order
    rule is 0.9 % off on a NURBS-converted cylinder)."""
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props, 1e-10)
    return props.Mass()


def _trsf(rotvec=(0.0, 0.0, 0.0), translation=(0.0, 0.0, 0.0)) -> gp_Trsf:
    """A gp_Trsf rotating about ``rotvec`` (radians) through the origin, then
    translating (same convention as :meth:`Transform.from_rotvec`)."""
    rot = gp_Trsf()
    angle = float(np.linalg.norm(rotvec))
    if angle > 0:
        axis = np.asarray(rotvec, dtype=float) / angle
        rot.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(*axis)), angle)
    move = gp_Trsf()
    move.SetTranslation(gp_Vec(*map(float, translation)))
    return move.Multiplied(rot)


def _moved(shape, trsf: gp_Trsf):
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()


def _common_volume(a, b) -> float:
    op = BRepAlgoAPI_Common(a, b)
    op.Build()
    assert op.IsDone()
    return _volume(op.Shape())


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


# ---------------------------------------------------------------------------
# fixture shapes (millimetres)
# ---------------------------------------------------------------------------
def make_plate():
    """A box with drilled through holes: planes with circular inner wires and
    cylindrical hole walls."""
    shape = BRepPrimAPI_MakeBox(*PLATE).Shape()
    for x, y, r in HOLES:
        drill = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(x, y, -5.0), gp_Dir(0, 0, 1)), r,
                                         PLATE[2] + 10.0).Shape()
        cut = BRepAlgoAPI_Cut(shape, drill)
        cut.Build()
        assert cut.IsDone()
        shape = cut.Shape()
    return _solid(shape)


def make_block():
    """A box with every edge filleted: cylinders on the edges, spheres at the
    corners."""
    box = BRepPrimAPI_MakeBox(*BLOCK).Shape()
    fillet = BRepFilletAPI_MakeFillet(box)
    for edge in _edges(box):
        fillet.Add(BLOCK_FILLET, edge)
    fillet.Build()
    assert fillet.IsDone()
    return _solid(fillet.Shape())


def make_peg(radius: float = PEG_R):
    """A cylinder standing on z = 0 with its top circular edge filleted (a
    torus); axis along z through the origin."""
    cyl = BRepPrimAPI_MakeCylinder(radius, PEG_H).Shape()
    fillet = BRepFilletAPI_MakeFillet(cyl)
    top = [e for e in _edges(cyl)
           if str(_edge_type(e)).endswith("Circle") and _edge_z(e) > PEG_H - 1e-6]
    assert len(top) == 1
    fillet.Add(PEG_FILLET, top[0])
    fillet.Build()
    assert fillet.IsDone()
    return _solid(fillet.Shape())


def _edge_type(edge):
    return BRepAdaptor_Curve(edge).GetType()


def _edge_z(edge) -> float:
    c = BRepAdaptor_Curve(edge)
    return c.Value(0.5 * (c.FirstParameter() + c.LastParameter())).Z()


def make_revolved():
    """A full revolution about z of a profile in the xz plane: a flat bottom
    (plane), a straight side (cylinder), a slanted line (cone), a cubic
    Bezier (surface of revolution), a quarter arc (sphere-like blend; OCCT
    makes it a torus or a sphere) and a flat top."""
    def p(x, z):
        return gp_Pnt(x, 0.0, z)

    wire = BRepBuilderAPI_MakeWire()

    def line(a, b):
        wire.Add(BRepBuilderAPI_MakeEdge(p(*a), p(*b)).Edge())

    line((0.0, 0.0), (20.0, 0.0))        # bottom disc: plane
    line((20.0, 0.0), (20.0, 10.0))      # side: cylinder
    line((20.0, 10.0), (14.0, 22.0))     # cone
    poles = Array1_gp_Pnt(1, 4)
    for i, (x, z) in enumerate(((14.0, 22.0), (9.0, 28.0), (13.0, 34.0), (10.0, 40.0))):
        poles.SetValue(i + 1, p(x, z))
    wire.Add(BRepBuilderAPI_MakeEdge(Geom_BezierCurve(poles)).Edge())  # revolution
    # quarter circle centred on (6, 40): from (10, 40) to (6, 44): a torus
    arc = GC_MakeArcOfCircle(p(10.0, 40.0), p(6.0 + 4.0 * math.cos(math.pi / 4), 40.0
                                             + 4.0 * math.sin(math.pi / 4)), p(6.0, 44.0))
    wire.Add(BRepBuilderAPI_MakeEdge(arc.Value()).Edge())
    line((6.0, 44.0), (0.0, 44.0))       # top disc: plane
    line((0.0, 44.0), (0.0, 0.0))        # on the axis
    assert wire.IsDone()
    face = BRepBuilderAPI_MakeFace(wire.Wire(), True).Face()
    revol = BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 2 * math.pi)
    revol.Build()
    assert revol.IsDone()
    return _solid(revol.Shape())


def _profile_face(points, curve=None, at=None):
    """A planar face bounded by straight segments through ``points`` (gp_Pnt,
    closed), with ``curve`` (a Geom curve) in place of segment ``at``."""
    wire = BRepBuilderAPI_MakeWire()
    for k, (a, b) in enumerate(zip(points, points[1:] + points[:1], strict=True)):
        if k == at:
            wire.Add(BRepBuilderAPI_MakeEdge(curve).Edge())
        else:
            wire.Add(BRepBuilderAPI_MakeEdge(a, b).Edge())
    assert wire.IsDone()
    return BRepBuilderAPI_MakeFace(wire.Wire(), True).Face()


def make_vase():
    """A revolution about z of a profile whose side is a C2 cubic B-spline of
    several spans (interpolated): revolved exactly (a curveRevolution of the
    B-spline itself)."""
    side = ((15.0, 0.0), (12.0, 8.0), (16.0, 16.0), (10.0, 24.0), (8.0, 32.0))
    through = HArray1_gp_Pnt(1, len(side))
    for i, (x, z) in enumerate(side):
        through.SetValue(i + 1, gp_Pnt(x, 0.0, z))
    interp = GeomAPI_Interpolate(through, False, 1e-9)
    interp.Perform()
    assert interp.IsDone() and interp.Curve().NbKnots() > 2
    pts = [gp_Pnt(0, 0, 0), gp_Pnt(15, 0, 0), gp_Pnt(8, 0, 32), gp_Pnt(0, 0, 32)]
    face = _profile_face(pts, interp.Curve(), at=1)
    revol = BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 2 * math.pi)
    revol.Build()
    return _solid(revol.Shape())


def make_prism():
    """An extrusion along z of a profile with a cubic Bezier side: planes and
    one surface of linear extrusion (a degree-1 nurbs)."""
    poles = Array1_gp_Pnt(1, 4)
    for i, (x, y) in enumerate(((30.0, 0.0), (40.0, 5.0), (35.0, 15.0), (30.0, 20.0))):
        poles.SetValue(i + 1, gp_Pnt(x, y, 0.0))
    pts = [gp_Pnt(0, 0, 0), gp_Pnt(30, 0, 0), gp_Pnt(30, 20, 0), gp_Pnt(0, 20, 0)]
    face = _profile_face(pts, Geom_BezierCurve(poles), at=1)
    return _solid(BRepPrimAPI_MakePrism(face, gp_Vec(0, 0, 15.0)).Shape())


def make_nurbs_box():
    """A box converted to NURBS: six single-span, non-rational B-spline
    faces (cadlink's nurbs surfaces)."""
    box = BRepPrimAPI_MakeBox(30.0, 20.0, 10.0).Shape()
    return _solid(BRepBuilderAPI_NurbsConvert(box, True).Shape())


def make_nurbs_cylinder():
    """A cylinder converted to NURBS: its side becomes a periodic B-spline of
    several spans (a nurbs surface, periodic in u)."""
    cyl = BRepPrimAPI_MakeCylinder(5.0, 10.0).Shape()
    return _solid(BRepBuilderAPI_NurbsConvert(cyl, True).Shape())


def make_elliptic_prism():
    """Half an elliptic cylinder (an extrusion of an ellipse's arc) closed by
    planes: the ellipse is not exactly a B-spline in its own (angle)
    parameter, so cadlink does not map that face (it must be reported)."""
    ellipse = gp_Elips(gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 10.0, 5.0)
    arc = GC_MakeArcOfEllipse(ellipse, -math.pi / 2, math.pi / 2, True).Value()
    face = _profile_face([gp_Pnt(0, -5, 0), gp_Pnt(0, 5, 0)], arc, at=0)
    return _solid(BRepPrimAPI_MakePrism(face, gp_Vec(0, 0, 15.0)).Shape())


# Assembly: two named parts placed by components (mm; rotations about the
# origin, then translations).
ASSEMBLY = {
    "Base": dict(rotvec=(0.0, 0.0, 0.3), translation=(10.0, -5.0, 2.0)),
    "Pin": dict(rotvec=(math.pi / 2, 0.0, 0.0), translation=(30.0, 20.0, 60.0)),
}


def _assembly_parts():
    return {"Base": BRepPrimAPI_MakeBox(50.0, 40.0, 10.0).Shape(),
            "Pin": BRepPrimAPI_MakeCylinder(5.0, 30.0).Shape()}


def write_assembly(path: str) -> str:
    doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    root = tool.NewShape()
    TDataStd_Name.Set_s(root, TCollection_ExtendedString("Cell"))
    for name, shape in _assembly_parts().items():
        label = tool.AddShape(shape, False)
        TDataStd_Name.Set_s(label, TCollection_ExtendedString(name))
        comp = tool.AddComponent(root, label, TopLoc_Location(_trsf(**ASSEMBLY[name])))
        TDataStd_Name.Set_s(comp, TCollection_ExtendedString(name))
    tool.UpdateAssemblies()
    writer = STEPCAFControl_Writer()
    writer.SetNameMode(True)
    assert writer.Transfer(doc, STEPControl_AsIs)
    assert writer.Write(path) == IFSelect_RetDone
    return path


@pytest.fixture(scope="module")
def shapes():
    """The OCCT shapes of the fixtures, in millimetres, as written."""
    return {"plate": make_plate(), "block": make_block(), "peg": make_peg(),
            "revolved": make_revolved(), "vase": make_vase(), "prism": make_prism(),
            "nurbs_box": make_nurbs_box(), "nurbs_cylinder": make_nurbs_cylinder(),
            "elliptic": make_elliptic_prism()}


@pytest.fixture(scope="module")
def step_files(tmp_path_factory, shapes):
    """STEP files of the fixtures (AP214, millimetres), by fixture name."""
    d = tmp_path_factory.mktemp("step")
    files = {name: _write_step(shape, str(d / f"{name}.step")) for name, shape in shapes.items()}
    files["assembly"] = write_assembly(str(d / "assembly.step"))
    hit = _moved(shapes["peg"], _trsf(translation=(HOLES[0][0] + 0.2, HOLES[0][1], -10.0)))
    free = _moved(shapes["peg"], _trsf(translation=(HOLES[0][0], HOLES[0][1], -10.0)))
    files["pair_hit"] = _write_step(_compound(shapes["plate"], hit), str(d / "pair_hit.step"))
    files["pair_free"] = _write_step(_compound(shapes["plate"], free), str(d / "pair_free.step"))
    return files


@pytest.fixture(scope="module")
def step():
    return pytest.importorskip("cadlink.step")


@pytest.fixture(scope="module")
def imported(step, step_files):
    """Every fixture file imported once, by fixture name."""
    return {name: step.import_step(path) for name, path in step_files.items()}


# Single-solid files every face of which cadlink maps.
SINGLE = ("plate", "block", "peg", "revolved", "vase", "prism", "nurbs_box", "nurbs_cylinder")
FIXTURES = (*SINGLE, "elliptic", "assembly", "pair_hit", "pair_free")


# ---------------------------------------------------------------------------
# the fixtures themselves (what OCCT produces)
# ---------------------------------------------------------------------------
def test_fixture_surface_types(shapes):
    """The fixtures cover the surface kinds the importer must map."""
    assert _types(shapes["plate"]) == {"Plane": 6, "Cylinder": len(HOLES)}
    assert _types(shapes["block"]) == {"Plane": 6, "Cylinder": 12, "Sphere": 8}
    assert _types(shapes["peg"]) == {"Plane": 2, "Cylinder": 1, "Torus": 1}
    rev = _types(shapes["revolved"])
    assert {"Plane", "Cylinder", "Cone", "SurfaceOfRevolution"} <= set(rev)
    assert rev["SurfaceOfRevolution"] == 1 and rev["Torus"] == 1
    assert _types(shapes["vase"]) == {"Plane": 2, "SurfaceOfRevolution": 1}
    assert _types(shapes["prism"]) == {"Plane": 5, "SurfaceOfExtrusion": 1}
    assert _types(shapes["nurbs_box"]) == {"BSplineSurface": 6}
    assert _types(shapes["nurbs_cylinder"]) == {"BSplineSurface": 3}
    assert _types(shapes["elliptic"]) == {"Plane": 3, "SurfaceOfExtrusion": 1}


# ---------------------------------------------------------------------------
# helpers on imported solids
# ---------------------------------------------------------------------------
# Surface kinds the importer represents exactly (no fitting: nurbs are OCCT's
# B-splines, Bezier surfaces and extrusions of B-spline curves, curveRevolution
# its revolved B-spline curves): their points must equal OCCT's to rounding.
# Any other kind must stay within its reported deviation (allow twice that).
EXACT_KINDS = {"plane", "cylinder", "cone", "sphere", "torus", "nurbs", "curveRevolution",
               "offset"}
POINT_TOL = 1e-9  # m
# OUT samples (and IN ones on approximated trims) closer than this to the
# face's boundary are not judged.
BAND = 1e-4  # m
# Fixtures with trimmed faces and the fewest OUT samples their faces must
# give (so that the OUT check is not vacuous).
TRIMMED = {"plate": 50, "peg": 100, "revolved": 100, "vase": 100, "prism": 100,
           "elliptic": 100, "assembly": 100, "pair_hit": 150, "pair_free": 150}
# Metres per unit of StepSolid.shape (the importer places it in metres).
SHAPE_M = 1.0


def _solids(imp) -> dict:
    return {s.name: s for s in imp.solids}


def _only(imp):
    assert len(imp.solids) == 1, [s.name for s in imp.solids]
    return imp.solids[0]


def _grid(face, n: int = 25):
    """Cell-centred (u, v) samples over the face's parameter box, the box
    and the cell size."""
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    us = u0 + (u1 - u0) * (np.arange(n) + 0.5) / n
    vs = v0 + (v1 - v0) * (np.arange(n) + 0.5) / n
    U, V = np.meshgrid(us, vs, indexing="ij")
    return U, V, (u1 - u0) / n, (v1 - v0) / n


def _classify(face, u, v) -> np.ndarray:
    """OCCT's TopAbs state of each parameter point on the trimmed face."""
    out = np.empty(u.shape, dtype=object)
    for idx in np.ndindex(u.shape):
        out[idx] = BRepClass_FaceClassifier(face, gp_Pnt2d(float(u[idx]), float(v[idx])),
                                            1e-9).State()
    return out


def _occ_points(face, u, v) -> np.ndarray:
    srf = BRepAdaptor_Surface(face)
    pts = np.empty((*u.shape, 3))
    for idx in np.ndindex(u.shape):
        p = srf.Value(float(u[idx]), float(v[idx]))
        pts[idx] = (p.X(), p.Y(), p.Z())
    return pts * SHAPE_M


def _boundary_distance(face, points: np.ndarray) -> np.ndarray:
    """3D distance of each point ``(n, 3)`` (m) to the face's edges, sampled
    densely (over-estimates by at most half a sample spacing, < 0.03 mm)."""
    samples = []
    for edge in _edges(face):
        c = BRepAdaptor_Curve(edge)
        ts = np.linspace(c.FirstParameter(), c.LastParameter(), 2001)
        samples += [(p.X(), p.Y(), p.Z()) for p in (c.Value(float(x)) for x in ts)]
    tree = cKDTree(np.array(samples) * SHAPE_M)
    return tree.query(points)[0]


# ---------------------------------------------------------------------------
# 2. face by face against OCCT
# ---------------------------------------------------------------------------
def test_all_faces_accounted_for(imported):
    """Every OCCT face of every solid is either mapped or reported in
    ``unmapped`` naming it; none is silently dropped."""
    for name, imp in imported.items():
        mapped = sum(len(s.faces) for s in imp.solids)
        total = sum(len(_faces(s.shape)) for s in imp.solids)
        assert mapped + len(imp.unmapped) == total, (name, mapped, imp.unmapped, total)
        for sm in imp.solids:
            assert sorted(f.index for f in sm.faces) == sorted(set(f.index for f in sm.faces))
            faces = _faces(sm.shape)
            for fm in sm.faces:
                assert fm.face.IsSame(faces[fm.index]), (name, sm.name, fm.index)
        for rec in imp.unmapped:
            assert isinstance(rec, Incomplete) and rec.what.startswith("face "), rec
            assert rec.path in {s.path for s in imp.solids} and rec.why, rec


@pytest.mark.parametrize("name", SINGLE)
def test_fixture_faces_mapped(imported, name):
    """The importer maps every face of these fixtures (planes, cylinders,
    cones, spheres, tori, surfaces of revolution and extrusion, B-splines),
    each with the cadlink kind of its OCCT type."""
    imp = imported[name]
    assert imp.unmapped == []
    sm = _only(imp)
    kinds = {"Plane": "plane", "Cylinder": "cylinder", "Cone": "cone", "Sphere": "sphere",
             "Torus": "torus", "SurfaceOfRevolution": "curveRevolution",
             "SurfaceOfExtrusion": "nurbs", "BSplineSurface": "nurbs"}
    for fm in sm.faces:
        assert fm.kind == kinds[_surface_type(fm.face)], (name, fm.index, fm.kind)


@pytest.mark.parametrize("name", FIXTURES)
def test_faces_agree_with_occt(imported, name):
    """On a grid over each face's parameter box: the entity's world points
    equal OCCT's, OCCT's IN samples are material and OUT samples (clear of
    the boundary) are not."""
    imp = imported[name]
    checked, counts = 0, Counter()
    for sm in imp.solids:
        pose = sm.solid.pose
        for fm in sm.faces:
            U, V, _, _ = _grid(fm.face)
            states = _classify(fm.face, U, V)
            occ = _occ_points(fm.face, U, V).reshape(-1, 3)
            uv = np.asarray(fm.to_uv(U.ravel(), V.ravel()), dtype=float)
            assert uv.shape == (U.size, 2)
            where = f"{name}: {sm.name} face {fm.index} ({fm.kind})"
            got = fm.entity.points(uv[:, 0], uv[:, 1], pose)
            err = float(np.max(np.linalg.norm(got - occ, axis=1)))
            tol = POINT_TOL if fm.kind in EXACT_KINDS else POINT_TOL + 2.0 * fm.deviation
            assert err <= tol, f"{where}: points off by {err:.3g} m"
            material = np.asarray(fm.entity.material(uv, fm.holes)).reshape(U.shape)
            # samples within the band of the boundary are left out where the
            # trimming is approximated (IN) and always (OUT)
            far = (_boundary_distance(fm.face, occ) > BAND + 2.0 * fm.deviation).reshape(U.shape)
            inside = states == TopAbs_IN
            if fm.deviation > 0:
                inside &= far
            counts["in"] += int(inside.sum())
            bad = inside & (material != 1)
            assert not bad.any(), (
                f"{where}: {int(bad.sum())} of {int(inside.sum())} IN samples not material, "
                f"e.g. OCCT (u, v) {np.column_stack([U[bad], V[bad]])[:3].tolist()}")
            outside = (states == TopAbs_OUT) & far
            counts["out"] += int(outside.sum())
            bad = outside & (material != 0)
            assert not bad.any(), (
                f"{where}: {int(bad.sum())} of {int(outside.sum())} OUT samples are material, "
                f"e.g. OCCT (u, v) {np.column_stack([U[bad], V[bad]])[:3].tolist()}")
            checked += 1
    assert checked == sum(len(s.faces) for s in imp.solids) > 0
    assert counts["in"] > 0
    if name in TRIMMED:   # faces with inner wires or non-rectangular outlines
        assert counts["out"] >= TRIMMED[name], counts


def test_plate_top_has_holes(imported):
    """The plate's top and bottom faces carry one negative entity per drilled
    hole (their inner wires); the hole walls are cylinders of the holes'
    radii."""
    sm = _only(imported["plate"])
    planes = [f for f in sm.faces if f.kind == "plane"]
    with_holes = [f for f in planes if len(f.holes) == len(HOLES)]
    assert len(with_holes) == 2
    assert all(h.is_negative and h.host is f.entity for f in with_holes for h in f.holes)
    walls = [f for f in sm.faces if f.kind == "cylinder"]
    radii = sorted(round(f.entity.surface.radius / MM, 6) for f in walls)
    assert radii == sorted(r for _, _, r in HOLES)
    # the solid holds every entity: positives and the holes
    ents = {id(e) for e in sm.solid.entities}
    assert all(id(f.entity) in ents and all(id(h) in ents for h in f.holes) for f in sm.faces)


# ---------------------------------------------------------------------------
# 3. units and volumes
# ---------------------------------------------------------------------------
def test_units_are_metres(imported, shapes):
    imp = imported["plate"]
    assert imp.meters_per_unit == 1.0
    sm = _only(imp)
    lo, hi = sm.solid.bounds()
    np.testing.assert_allclose(hi - lo, np.array(PLATE) * MM, atol=1e-9)
    verts, faces = sm.mesh
    verts, faces = np.asarray(verts), np.asarray(faces)
    assert verts.ndim == 2 and verts.shape[1] == 3 and faces.shape[1] == 3
    world = sm.solid.pose.apply(verts)
    np.testing.assert_allclose(world.max(axis=0) - world.min(axis=0), np.array(PLATE) * MM,
                               atol=1e-6)
    assert _volume(sm.shape) * SHAPE_M**3 == pytest.approx(_volume(shapes["plate"]) * MM**3,
                                                           rel=1e-9)


@pytest.mark.parametrize("name", SINGLE)
def test_volume_matches_occt(imported, shapes, name):
    """cadlink's tessellation of the imported solid (world pose) encloses
    OCCT's volume of the shape as written; OCCT's own mesh of it too."""
    imp = imported[name]
    sm = _only(imp)
    want = _volume(shapes[name]) * MM**3
    mesh = sm.solid.tessellate(1e-5, sm.solid.pose)
    assert mesh.is_watertight, name
    assert abs(mesh.volume) == pytest.approx(want, rel=1e-3)
    assert _volume(sm.shape) * SHAPE_M**3 == pytest.approx(want, rel=1e-9)
    occ_mesh = trimesh.Trimesh(*sm.mesh, process=True)
    assert abs(occ_mesh.volume) == pytest.approx(want, rel=2e-2)


# ---------------------------------------------------------------------------
# 4. verdicts against BRepAlgoAPI_Common
# ---------------------------------------------------------------------------
def _placement(rotvec=(0.0, 0.0, 0.0), translation=(0.0, 0.0, 0.0), pivot=None):
    """A world motion (mm): rotate about ``pivot`` (default the origin) by
    ``rotvec``, then translate; as a gp_Trsf (mm) and a Transform (m)."""
    pivot = np.zeros(3) if pivot is None else np.asarray(pivot, dtype=float)
    R = Transform.from_rotvec(rotvec).matrix3
    t = pivot - R @ pivot + np.asarray(translation, dtype=float)
    trsf = gp_Trsf()
    trsf.SetValues(*R[0], t[0], *R[1], t[1], *R[2], t[2])
    return trsf, Transform(R, t * MM)


HX, HY, HR = HOLES[0]
# (case, motion of the peg (mm) from where its file puts it, expected collision).
PEG_CASES = [
    ("clearance 0.1 mm", dict(translation=(HX, HY, -10.0)), False),
    ("interference 0.1 mm", dict(translation=(HX + 0.2, HY, -10.0)), True),
    ("clearance 0.05 mm", dict(translation=(HX - 0.05, HY, -10.0)), False),
    ("diagonal interference", dict(translation=(HX + 0.15, HY + 0.15, -10.0)), True),
    ("tilted 0.005 rad", dict(rotvec=(0.005, 0.0, 0.0), translation=(HX, HY, -15.0),
                              pivot=(0.0, 0.0, 20.0)), False),
    ("tilted 0.04 rad", dict(rotvec=(0.04, 0.0, 0.0), translation=(HX, HY, -15.0),
                             pivot=(0.0, 0.0, 20.0)), True),
    ("too big for the small hole", dict(translation=(HOLES[2][0], HOLES[2][1], -10.0)), True),
    ("standing 0.1 mm above", dict(translation=(50.0, 45.0, PLATE[2] + 0.1)), False),
    ("sunk 0.5 mm", dict(translation=(50.0, 45.0, PLATE[2] - 0.5)), True),
    ("lying across, apart", dict(rotvec=(0.0, math.pi / 2, 0.0),
                                 translation=(20.0, 50.0, PLATE[2] + PEG_R + 0.2)), False),
    ("lying across, touching 0.2 mm", dict(rotvec=(0.0, math.pi / 2, 0.0),
                                           translation=(20.0, 50.0, PLATE[2] + PEG_R - 0.2)),
     True),
    ("far away", dict(translation=(300.0, 0.0, 0.0)), False),
]
# The revolved part next to the filleted block's x = 40 mm face.
REV_CASES = [
    ("0.3 mm gap", dict(translation=(BLOCK[0] + 20.3, 15.0, 5.0)), False),
    ("0.3 mm overlap", dict(translation=(BLOCK[0] + 19.7, 15.0, 5.0)), True),
    ("upside down on the top", dict(rotvec=(math.pi, 0.0, 0.0),
                                    translation=(20.0, 15.0, BLOCK[2] + 44.0 + 0.2)), False),
    ("upside down, sunk", dict(rotvec=(math.pi, 0.0, 0.0),
                               translation=(20.0, 15.0, BLOCK[2] + 44.0 - 0.2)), True),
]


def _verdict_case(imported, shapes, fixed: str, moving: str, motion: dict, expected: bool):
    a, b = _only(imported[fixed]), _only(imported[moving])
    trsf, move = _placement(**motion)
    common = _common_volume(shapes[fixed], _moved(shapes[moving], trsf)) * MM**3
    occt = common > 1e-12
    assert occt == expected, f"fixture: OCCT common volume {common:.3g} m^3"
    res = check_solids(a.solid, b.solid, pose_b=move @ b.solid.pose)
    assert res.colliding == occt, (f"cadlink {res.colliding} ({res.kind}), OCCT common "
                                   f"volume {common:.3g} m^3")


@pytest.mark.parametrize(("case", "motion", "expected"), PEG_CASES,
                         ids=[c[0] for c in PEG_CASES])
def test_peg_and_plate_verdicts(imported, shapes, case, motion, expected):
    _verdict_case(imported, shapes, "plate", "peg", motion, expected)


@pytest.mark.parametrize(("case", "motion", "expected"), REV_CASES,
                         ids=[c[0] for c in REV_CASES])
def test_block_and_revolved_verdicts(imported, shapes, case, motion, expected):
    _verdict_case(imported, shapes, "block", "revolved", motion, expected)


def test_pair_files(imported):
    """Two solids of one file keep their relative placement: the peg written
    0.2 mm off the hole's centre collides, the centred one does not."""
    for name, expected in (("pair_hit", True), ("pair_free", False)):
        imp = imported[name]
        assert imp.unmapped == []
        assert len(imp.solids) == 2
        assert len({s.path for s in imp.solids}) == 2
        a, b = (s.solid for s in imp.solids)
        assert check_solids(a, b).colliding is expected, name


# ---------------------------------------------------------------------------
# 5. assembly: names and placements
# ---------------------------------------------------------------------------
def test_assembly_names_and_placements(imported):
    imp = imported["assembly"]
    assert imp.unmapped == []
    assert imp.meters_per_unit == 1.0
    assert len(imp.solids) == len(ASSEMBLY)
    parts = _assembly_parts()
    for name, placement in ASSEMBLY.items():
        found = [s for s in imp.solids if name in s.path.rsplit("/", 1)[-1]]
        assert len(found) == 1, (name, [s.path for s in imp.solids])
        sm = found[0]
        assert sm.path.startswith("/") and name in sm.name
        trsf, want = _placement(**placement)
        assert sm.solid.pose.isclose(want, atol=1e-12), (name, sm.solid.pose, want)
        # the world geometry is the part moved by its placement, in metres
        lo, hi = sm.solid.bounds()
        box = Bnd_Box()
        BRepBndLib.AddOptimal_s(_moved(parts[name], trsf), box, False, False)
        p0, p1 = box.CornerMin(), box.CornerMax()
        x0, y0, z0, x1, y1, z1 = p0.X(), p0.Y(), p0.Z(), p1.X(), p1.Y(), p1.Z()
        # entity bounds are conservative boxes: they contain OCCT's tight box
        assert np.all(lo <= np.array([x0, y0, z0]) * MM + 1e-9), name
        assert np.all(hi >= np.array([x1, y1, z1]) * MM - 1e-9), name
        tess = sm.solid.tessellate(1e-5, sm.solid.pose)
        np.testing.assert_allclose(tess.bounds, np.array([[x0, y0, z0], [x1, y1, z1]]) * MM,
                                   atol=2e-5)
        assert abs(tess.volume) == pytest.approx(_volume(parts[name]) * MM**3, rel=1e-3)


# ---------------------------------------------------------------------------
# 6. USD round trip and the command line
# ---------------------------------------------------------------------------
def _same_scene(scene, imp):
    got = {s.path: s for s in scene.solids}
    assert set(got) == {s.path for s in imp.solids}
    for sm in imp.solids:
        ss = got[sm.path]
        assert ss.solid.pose.isclose(sm.solid.pose, atol=1e-9), sm.path
        assert len(ss.solid.positives) == len(sm.solid.positives), sm.path
        assert len(ss.solid.negatives) == len(sm.solid.negatives), sm.path
        assert ss.solid.closed == sm.solid.closed, sm.path


@pytest.mark.parametrize("name", ["plate", "assembly", "pair_hit", "pair_free",
                                  "elliptic"])
def test_usd_round_trip(step, imported, step_files, tmp_path, name):
    imp = imported[name]
    out = tmp_path / f"{name}.usda"
    step.write_usd(imp, out)
    assert out.is_file()
    if imp.unmapped:      # the written scene names its omissions: refused as the STEP file is
        with pytest.raises(CadlinkError, match="cannot be read completely"):
            load_scene(str(out))
    scene = load_scene(str(out), allow_incomplete=bool(imp.unmapped))
    assert [str(r) for r in scene.incomplete] == [str(r) for r in imp.unmapped]
    assert scene.meters_per_unit == 1.0
    _same_scene(scene, imp)
    for ss in scene.solids:
        assert ss.mesh is not None, f"{ss.path}: no cadlink:role = mesh child"
        sm = next(s for s in imp.solids if s.path == ss.path)
        assert len(ss.mesh[1]) == len(sm.mesh[1])
    if name.startswith("pair"):
        a, b = scene.posed()
        assert check_solids(a, b).colliding is (name == "pair_hit")
    # an existing file is not replaced without force
    before = out.read_bytes()
    with pytest.raises(CadlinkError, match=r"(?i)exist"):
        step.write_usd(imp, out)
    assert out.read_bytes() == before
    step.write_usd(imp, out, force=True)
    # load_scene reads the STEP file itself too
    _same_scene(load_scene(step_files[name], allow_incomplete=True), imp)


def test_cli_import_step(step_files, tmp_path, capsys):
    out = tmp_path / "plate.usda"
    assert main(["import-step", step_files["plate"], "--out", str(out)]) == 0
    assert out.is_file()
    scene = load_scene(str(out))
    assert len(scene.solids) == 1
    assert len(scene.solids[0].solid.positives) == len(HOLES) + 6
    capsys.readouterr()
    before = out.read_bytes()
    assert main(["import-step", step_files["block"], "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert out.read_bytes() == before
    assert main(["import-step", step_files["block"], "--out", str(out), "--force"]) == 0
    assert out.read_bytes() != before
    assert len(load_scene(str(out)).solids[0].solid.positives) == 26


def test_cli_bad_step(tmp_path, capsys):
    bad = tmp_path / "garbage.step"
    bad.write_text("this is not ISO 10303-21\n")
    out = tmp_path / "garbage.usda"
    for argv in (["import-step", str(bad), "--out", str(out)],
                 ["import-step", str(tmp_path / "missing.step"), "--out", str(out)],
                 ["check", str(bad)]):
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith("cadlink: error:"), err
    assert not out.exists()


def test_cli_check_step(step_files, capsys):
    """``cadlink check`` reads STEP files directly."""
    assert main(["check", step_files["pair_hit"], "--no-progress"]) == 1
    assert main(["check", step_files["pair_free"], "--no-progress"]) == 0
    assert main(["check", step_files["assembly"], "--no-progress"]) == 0


# ---------------------------------------------------------------------------
# 7. faces that cannot be mapped are reported
# ---------------------------------------------------------------------------
def test_unmapped_faces_are_named(imported, shapes):
    """The elliptic prism's extruded ellipse has no exact cadlink surface: it
    is reported, naming the solid and the face, and the solid keeps its other
    faces (and is no longer closed)."""
    imp = imported["elliptic"]
    sm = _only(imp)
    n = len(_faces(shapes["elliptic"]))
    assert len(sm.faces) + len(imp.unmapped) == n == 4
    assert len(imp.unmapped) == 1
    missing = sorted(set(range(n)) - {f.index for f in sm.faces})
    assert len(missing) == 1
    rec = imp.unmapped[0]
    assert rec.path == sm.path and rec.what == f"face {missing[0]} (SurfaceOfExtrusion)", rec
    assert str(rec).startswith(f"{sm.path}: face {missing[0]} (SurfaceOfExtrusion): ")
    assert "Ellipse" in rec.why, rec
    assert _surface_type(_faces(sm.shape)[missing[0]]) == "SurfaceOfExtrusion"
    assert not sm.solid.closed
    assert [f.kind for f in sm.faces] == ["plane"] * 3


@pytest.fixture(scope="module")
def partial_pair(step_files, shapes, tmp_path_factory):
    """Two overlapping elliptic prisms (each with an unmapped face) beside a
    plate far away: a STEP file that cannot be read completely."""
    d = tmp_path_factory.mktemp("partial")
    cyl = shapes["elliptic"]
    return _write_step(_compound(cyl, _moved(cyl, _trsf(translation=(3.0, 0.0, 4.0))),
                                 _moved(shapes["plate"], _trsf(translation=(500.0, 0.0, 0.0)))),
                       str(d / "partial.step"))


def test_unmapped_face_is_bad_input_by_default(partial_pair, tmp_path, capsys):
    """check, plan and crossval refuse a STEP file with an unmapped face
    (exit 2, naming the face and its type) instead of deciding on the rest;
    import-step writes the rest and exits 1, listing it."""
    out = tmp_path / "partial.usda"
    assert main(["import-step", partial_pair, "--out", str(out)]) == 1
    assert out.is_file()
    assert "SurfaceOfExtrusion" in capsys.readouterr().out
    with pytest.raises(CadlinkError, match=r"face \d+ \(SurfaceOfExtrusion\)"):
        load_scene(partial_pair)
    for cmd in (["check"], ["crossval", "--chord", "0.01"], ["plan", "--trajectory", "x.csv"]):
        assert main([*cmd, partial_pair, "--no-progress"]) == 2, cmd
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert "SurfaceOfExtrusion" in err and "--allow-incomplete" in err, err


def test_allow_incomplete_lists_the_omissions(partial_pair, tmp_path, capsys):
    scene = load_scene(partial_pair, allow_incomplete=True)
    assert len(scene.incomplete) == 2
    partial = {r.path for r in scene.incomplete}
    assert len(partial) == 2 and partial < {s.path for s in scene.solids}
    rep = tmp_path / "r.json"
    code = main(["check", partial_pair, "--allow-incomplete", "--no-progress", "--json",
                 str(rep)])
    assert code in (0, 1)
    out = capsys.readouterr().out
    first = out.splitlines()[0]
    assert first.startswith("INCOMPLETE INPUT: 2 omissions"), out
    d = json.loads(rep.read_text())
    assert d["summary"]["incomplete"] == 2
    assert sorted(r["path"] for r in d["incomplete"]) == sorted(partial)
    assert all(set(r) == {"path", "what", "why"} and "SurfaceOfExtrusion" in r["what"]
               for r in d["incomplete"])
    pairs = [p for f in d["frames"] for p in f["pairs"]]
    assert pairs and all(p["complete"] is False for p in pairs)   # the two cylinders
    code = main(["crossval", partial_pair, "--allow-incomplete", "--chord", "0.01",
                 "--no-progress", "--json", str(rep)])
    assert code in (0, 1)
    assert capsys.readouterr().out.startswith("INCOMPLETE INPUT")
    d = json.loads(rep.read_text())
    assert d["summary"]["incomplete"] == 2
    assert all(p["complete"] is False for f in d["frames"] for p in f["pairs"])


def test_complete_input_has_no_omissions(step_files, tmp_path):
    rep = tmp_path / "r.json"
    assert main(["check", step_files["pair_hit"], "--no-progress", "--json", str(rep)]) == 1
    d = json.loads(rep.read_text())
    assert d["incomplete"] == [] and d["summary"]["incomplete"] == 0
    assert all("complete" not in p for f in d["frames"] for p in f["pairs"])


# ---------------------------------------------------------------------------
# tolerance and errors of import_step
# ---------------------------------------------------------------------------
def test_deviation_within_tolerance(imported):
    """Nothing is approximated: the only deviation is OCCT's own gap between
    consecutive pcurves (closed by the loops), far below the tolerance."""
    for name, imp in imported.items():
        for sm in imp.solids:
            for fm in sm.faces:
                assert 0.0 <= fm.deviation <= 1e-3 * imp.tolerance, (name, sm.name, fm.index)
    assert imported["plate"].deviation == 0.0
    assert imported["vase"].deviation == 0.0    # a multi-span profile, revolved exactly
    for fm in _only(imported["prism"]).faces:   # its Bezier edge trims planes exactly
        if fm.kind == "plane" and fm.entity.region.loops:
            assert fm.entity.region.loops[0].has_curves, fm.index


def test_finer_tolerance(step, step_files, shapes):
    """The tolerance is the tessellation's: faces map the same (exactly),
    still agree with OCCT, and the tessellation closes at a finer chord."""
    imp = step.import_step(step_files["prism"], tolerance=1e-6)
    assert imp.tolerance == 1e-6
    assert imp.deviation <= 1e-9
    test_faces_agree_with_occt({"prism": imp}, "prism")
    sm = _only(imp)
    mesh = sm.solid.tessellate(1e-5, sm.solid.pose)
    assert mesh.is_watertight
    assert abs(mesh.volume) == pytest.approx(_volume(shapes["prism"]) * MM**3, rel=1e-4)


def test_import_errors(step, tmp_path):
    with pytest.raises(CadlinkError, match="no such file"):
        step.import_step(tmp_path / "missing.step")
    bad = tmp_path / "bad.step"
    bad.write_text("ISO-10303-21;\nnot really\n")
    with pytest.raises(CadlinkError):
        step.import_step(bad)


def test_load_scene_step_in_memory(step_files, imported):
    """``load_scene`` of a STEP file writes nothing next to it."""
    folder = os.path.dirname(step_files["assembly"])
    before = sorted(os.listdir(folder))
    scene = load_scene(step_files["assembly"])
    assert sorted(os.listdir(folder)) == before
    assert scene.meters_per_unit == 1.0
    _same_scene(scene, imported["assembly"])
    assert all(s.mesh is not None for s in scene.solids)
