"""STEP import through OpenCASCADE (OCP): CAD parts become exact entities.

:func:`import_step` reads an AP203/AP214/AP242 file with OCCT's XCAF reader
(lengths in metres: ``metersPerUnit = 1``), walks the assembly tree
(component names and placements kept), and maps every face of every solid
to a positive entity in the solid's own frame, its inner wires to negative
entities:

- planes, cylinders, cones, spheres and tori exactly (the face's
  ``gp_Ax3`` is the entity frame; OCCT's parameters map to cadlink's by
  :attr:`FaceMap.to_uv`: identity for planes, cylinders and spheres, the
  axial parameter scaled for cones, u and v swapped for tori, the axial one
  negated where the placement is left-handed);
- B-spline and Bezier surfaces of any degree and number of spans, rational
  or not, periodic or not, as ``nurbs`` (OCCT's flat knots, poles and
  weights; a periodic direction is made non-periodic by OCCT, which keeps
  the surface and its parameters, then flagged periodic);
- surfaces of linear extrusion of a B-spline, Bezier or line as a degree-1
  ``nurbs`` (rows ``P_i + v0 W`` and ``P_i + v1 W``), of a circle along its
  axis as a cylinder; surfaces of revolution of a B-spline, Bezier or line
  as ``curveRevolution`` about the axis, of a circle in a plane holding the
  axis as a torus (a sphere when centred on it);
- offset surfaces: of planes, cylinders, cones, spheres and tori the same
  kind offset (a shifted plane, a radius changed, a cone's apex moved), of
  any other mapped surface the ``offset`` kind.

Every one keeps OCCT's parameters (the identity (u, v) map for all but the
analytic kinds): nothing is interpolated. Other faces (extrusions and
revolutions of conics not covered above or of offset curves, other surface
types, trimming curves that are not exactly B-splines) are **not** mapped;
each is named in :attr:`StepImport.unmapped`, never dropped silently.

Trimming: a face whose boundary lies on its parameter rectangle's sides
(a drilled hole's wall, a fillet strip, a rectangular face) gets ranges
(a whole period becomes no range); any other face gets its outer wire as a
loop in its (u, v) plane, exactly — lines and circles of the parameter plane
as straight and arc edges (arcs when the parameter map keeps circles
circles), B-spline, Bezier and conic pcurves as ``nurbs`` edges (OCCT's
B-spline of the edge's piece, its poles through the affine ``to_uv``). The
deviation reported is OCCT's own gap between consecutive pcurves, which the
loop closes. Each solid also gets OCCT's own tessellation (``BRepMesh`` at
the tolerance), written as its ``cadlink:role = "mesh"`` mesh.

OCP is an optional dependency (``pip install 'cadlink[step]'``); the rest
of cadlink imports and runs without it.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, UsdGeom, Vt

from cadlink.entities import (
    CadlinkError,
    Cone,
    CurveRevolution,
    Cylinder,
    Entity,
    GeometryError,
    Loop,
    Nurbs,
    NurbsCurve,
    Offset,
    Plane,
    Region,
    SceneError,
    Solid,
    Sphere,
    Torus,
    Transform,
)
from cadlink.entities.surface import TWO_PI

from .incomplete import Incomplete
from .io import export_layer, validate_outputs
from .usd import author_solid, new_stage

__all__ = [
    "STEP_SUFFIXES",
    "FaceMap",
    "StepImport",
    "StepSolid",
    "import_step",
    "require_ocp",
    "step_stage",
    "write_usd",
]

STEP_SUFFIXES = (".step", ".stp")
_INSTALL = "pip install 'cadlink[step]'"


def require_ocp() -> None:
    """Raise a clear :class:`CadlinkError` when OCP is not installed."""
    try:
        import OCP  # noqa: F401
    except ImportError:
        raise CadlinkError("reading STEP needs OpenCASCADE's Python bindings (OCP), an "
                           f"optional extra: {_INSTALL}") from None


@dataclass
class FaceMap:
    """One STEP face and the entities it became.

    Attributes
    ----------
    index : int
        Position of the face in ``TopExp_Explorer(solid, TopAbs_FACE)``.
    face : TopoDS_Face
        The face of the solid as placed in the world.
    kind : str
        The cadlink surface kind.
    entity : Entity
        The positive entity (solid frame).
    holes : list of Entity
        Negative entities from the face's inner wires.
    deviation : float
        The largest gap in space between consecutive pcurves of the face's
        wires (OCCT's edge tolerance), which its loops close; 0 for most.
    to_uv : callable
        ``to_uv(u, v) -> (n, 2)``: OCCT's face parameters to the entity's.
    """

    index: int
    face: object
    kind: str
    entity: Entity
    holes: list[Entity]
    deviation: float
    to_uv: Callable


@dataclass
class StepSolid:
    """One solid of the STEP file."""

    name: str
    path: str
    solid: Solid
    shape: object                     # TopoDS_Solid placed in the world
    mesh: tuple[np.ndarray, np.ndarray]
    faces: list[FaceMap] = field(default_factory=list)


@dataclass
class StepImport:
    file: str
    solids: list[StepSolid]
    unmapped: list[Incomplete]        # the faces left out: solid path, face, reason
    tolerance: float
    meters_per_unit: float = 1.0

    @property
    def deviation(self) -> float:
        """The largest deviation (pcurve gap closed) over every face."""
        return max((f.deviation for s in self.solids for f in s.faces), default=0.0)


# ---------------------------------------------------------------------------
# reading and walking
# ---------------------------------------------------------------------------
def _identifier(name: str, used: set[str]) -> str:
    base = Tf.MakeValidIdentifier(name or "Part")
    out, k = base, 1
    while out in used:
        out, k = f"{base}_{k}", k + 1
    used.add(out)
    return out


def _label_name(label) -> str:
    from OCP.TDataStd import TDataStd_Name

    attr = TDataStd_Name()
    if label.FindAttribute(TDataStd_Name.GetID_s(), attr):
        name = attr.Get().ToExtString()
        # OCCT names unnamed components by their label entry, "=>[0:1:1:2]"
        return "" if name.startswith("=>") else name
    return ""


def _transform(trsf, file: str, what: str) -> Transform:
    if abs(trsf.ScaleFactor() - 1.0) > 1e-9 or trsf.IsNegative():
        raise SceneError(f"{what}: placement is not a rigid motion (scale "
                         f"{trsf.ScaleFactor():g})", file)
    M = np.array([[trsf.Value(i, j) for j in range(1, 5)] for i in range(1, 4)])
    return Transform.from_matrix(np.vstack([M, [0.0, 0.0, 0.0, 1.0]]))


def _read(file: str):
    """``[(path segments, TopoDS_Shape in the world)]`` of the file's parts."""
    from OCP.collections import Sequence_TDF_Label
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPCAFControl import STEPCAFControl_Reader
    from OCP.TCollection import TCollection_ExtendedString
    from OCP.TDF import TDF_Label
    from OCP.TDocStd import TDocStd_Document
    from OCP.TopLoc import TopLoc_Location
    from OCP.XCAFDoc import XCAFDoc_DocumentTool

    doc = TDocStd_Document(TCollection_ExtendedString("MDTV-XCAF"))
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, 1.0)          # metres
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    if reader.ReadFile(file) != IFSelect_RetDone:
        raise SceneError("not a readable STEP file (OpenCASCADE's reader refused it)", file)
    if not reader.Transfer(doc):
        raise SceneError("OpenCASCADE could not transfer the STEP file's shapes", file)
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    out = []

    def walk(label, loc, names):
        if tool.IsAssembly_s(label):
            comps = Sequence_TDF_Label()
            tool.GetComponents_s(label, comps)
            for i in range(1, comps.Length() + 1):
                comp = comps.Value(i)
                ref = TDF_Label()
                if not tool.GetReferredShape_s(comp, ref):
                    continue
                walk(ref, loc.Multiplied(tool.GetLocation_s(comp)),
                     [*names, _label_name(comp) or _label_name(ref)])
        else:
            shape = tool.GetShape_s(label)
            out.append((names, shape.Moved(loc)))

    free = Sequence_TDF_Label()
    tool.GetFreeShapes(free)
    for i in range(1, free.Length() + 1):
        lab = free.Value(i)
        walk(lab, TopLoc_Location(), [_label_name(lab)])
    return out


def import_step(path: str | os.PathLike, tolerance: float = 1e-4) -> StepImport:
    """Read a STEP file and map its solids and faces (see the module docs).

    Parameters
    ----------
    tolerance : float
        Metres: the deflection of OCCT's tessellation (each solid's mesh).

    Raises
    ------
    SceneError
        Missing or unreadable file, no solid in it, non-rigid placements.
    CadlinkError
        OCP is not installed (with the install command).
    """
    file = os.fspath(path)
    if not os.path.isfile(file):
        raise SceneError("no such file", file)
    require_ocp()
    from OCP.TopAbs import TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    tolerance = float(tolerance)
    if not np.isfinite(tolerance) or tolerance <= 0:
        raise SceneError(f"the tolerance must be > 0 (got {tolerance})", file)
    root = _identifier(Path(file).stem, set())
    used: dict[str, set[str]] = {}
    groups: dict[tuple, str] = {}
    solids, unmapped = [], []
    for names, shape in _read(file):
        parts = []
        exp = TopExp_Explorer(shape, TopAbs_SOLID)
        while exp.More():
            parts.append(TopoDS.Solid(exp.Current()))
            exp.Next()
        for k, placed in enumerate(parts):
            segs = [n for n in names if n] or ["Part"]
            parent = "/" + root
            for depth in range(len(segs) - 1):
                key = tuple(segs[:depth + 1])   # one prim per assembly node
                if key not in groups:
                    groups[key] = parent + "/" + _identifier(segs[depth],
                                                             used.setdefault(parent, set()))
                parent = groups[key]
            leaf = segs[-1] + (f"_{k}" if len(parts) > 1 else "")
            prim = parent + "/" + _identifier(leaf, used.setdefault(parent, set()))
            pose = _transform(placed.Location().Transformation(), file, prim)
            local = placed.Located(TopLoc_Location())
            solids.append(_solid(file, prim, placed, local, pose, tolerance, unmapped))
    if not solids:
        raise SceneError("the STEP file holds no solid", file)
    return StepImport(file, solids, unmapped, tolerance)


def _faces(shape) -> list:
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    out = []
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        out.append(TopoDS.Face(exp.Current()))
        exp.Next()
    return out


def _solid(file, prim, placed, local, pose, tol, unmapped) -> StepSolid:
    entities, faces = [], []
    for i, (fw, fl) in enumerate(zip(_faces(placed), _faces(local), strict=True)):
        name = f"{prim}/face{i}"
        try:
            fm = _map_face(fl, name)
        except (_Unmapped, GeometryError) as exc:
            unmapped.append(Incomplete(prim, f"face {i} ({_surface_type(fl)})", str(exc)))
            continue
        fm.index, fm.face = i, fw
        faces.append(fm)
        entities += [fm.entity, *fm.holes]
    if not entities:
        raise SceneError(f"{prim}: no face of the solid could be mapped", file)
    solid = Solid(prim, entities, pose, closed=len(faces) == len(_faces(local)))
    return StepSolid(prim.rsplit("/", 1)[-1], prim, solid, placed, _mesh(local, tol), faces)


class _Unmapped(Exception):
    """A face cadlink cannot represent (the reason is the message)."""


def _surface_type(face) -> str:
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    return str(BRepAdaptor_Surface(face).GetType()).rsplit(".", 1)[-1].replace("GeomAbs_", "")


# ---------------------------------------------------------------------------
# surfaces
# ---------------------------------------------------------------------------
def _frame(ax3) -> tuple[Transform, float]:
    """The right-handed frame of a ``gp_Ax3`` (z = X x Y) and ``flip`` = -1
    when the placement is left-handed (its main direction is -z)."""
    o, x, y = ax3.Location(), ax3.XDirection(), ax3.YDirection()
    X = np.array([x.X(), x.Y(), x.Z()])
    Y = np.array([y.X(), y.Y(), y.Z()])
    Z = np.cross(X, Y)
    R = np.column_stack([X, Y, Z])
    return Transform(R, [o.X(), o.Y(), o.Z()]), (1.0 if ax3.Direct() else -1.0)


def _pnt(p) -> np.ndarray:
    return np.array([p.X(), p.Y(), p.Z()])


def _surface(face):
    """``(surface, frame, to_uv, similar, deviation)`` of a face: ``similar``
    when ``to_uv`` keeps circles circles (arcs stay exact edges)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepTools import BRepTools

    # the face's geometry in its own frame (BRep_Tool gives a located copy)
    return _geometry(BRep_Tool.Surface_s(face), BRepTools.UVBounds_s(face), 0.0)


def _unwrap(g):
    """A trimmed surface or curve's basis (the same parametrization)."""
    while type(g).__name__ in ("Geom_RectangularTrimmedSurface", "Geom_TrimmedCurve"):
        g = g.BasisSurface() if hasattr(g, "BasisSurface") else g.BasisCurve()
    return g


def _geometry(g, bounds, offset: float):
    """The mapping of a ``Geom_Surface`` offset by ``offset`` along its
    ``S_u x S_v`` normal (OCCT's offset surface); ``bounds`` are the face's
    parameter box ``(u0, u1, v0, v1)``."""
    g = _unwrap(g)
    name = type(g).__name__
    if name == "Geom_OffsetSurface":
        return _geometry(g.BasisSurface(), bounds, offset + g.Offset())
    elementary = {"Geom_Plane": "Pln", "Geom_CylindricalSurface": "Cylinder",
                  "Geom_ConicalSurface": "Cone", "Geom_SphericalSurface": "Sphere",
                  "Geom_ToroidalSurface": "Torus"}
    if name in elementary:
        return _elementary(getattr(g, elementary[name])(), offset)
    if name == "Geom_SurfaceOfLinearExtrusion":
        return _extrusion(g, bounds, offset)
    if name == "Geom_BSplineSurface":
        out = _identity(_bspline_surface(g))
    elif name == "Geom_BezierSurface":
        out = _identity(_bezier_surface(g))
    elif name == "Geom_SurfaceOfRevolution":
        if type(_unwrap(g.BasisCurve())).__name__ == "Geom_Circle":
            return _revolved_circle(g, offset)
        out = _revolution(g, bounds)
    else:
        raise _Unmapped(f"no cadlink surface for a {name.removeprefix('Geom_')}")
    return _offset(out, offset)


def _offset(mapped, offset: float):
    """A mapping's surface offset along ``b_u x b_v`` (which the rotation of
    its frame keeps): the ``offset`` kind."""
    if offset == 0.0:
        return mapped
    surface, frame, to_uv, similar, dev = mapped
    return Offset(surface, offset), frame, to_uv, similar, dev


def _identity(surface):
    """A surface whose parameters are OCCT's (no frame: its points are in the
    solid's)."""
    return surface, Transform(), lambda u, v: np.column_stack([u, v]), True, 0.0


def _elementary(gp, offset: float = 0.0):
    """Planes, cylinders, cones, spheres and tori (``gp_Pln``, ...) offset by
    ``offset`` along ``S_u x S_v``: the offset of each is the same kind, with
    the same parameters (a plane shifted, a radius changed, a cone's apex
    moved along its axis)."""
    from OCP.gp import gp_Cone, gp_Cylinder, gp_Pln, gp_Sphere, gp_Torus, gp_Vec

    pos = gp.Position()
    frame, s = _frame(pos)
    # the unit normal S_u x S_v points along +z of the right-handed frame for
    # planes, and outward (away from the axis or centre) times s for the rest
    if isinstance(gp, gp_Pln):
        frame = Transform(frame.matrix3, frame.translation + offset * frame.matrix3[:, 2])
        return Plane(), frame, lambda u, v: np.column_stack([u, v]), True, 0.0
    e = s * offset

    def positive(r: float, what: str) -> float:
        if not r > 0:
            raise _Unmapped(f"the offset ({offset:g}) leaves a {what} of radius {r:g}")
        return r

    if isinstance(gp, gp_Cylinder):
        r = positive(gp.Radius() + e, "cylinder")
        return Cylinder(r), frame, lambda u, v: np.column_stack([u, s * v]), True, 0.0
    if isinstance(gp, gp_Cone):
        a = gp.SemiAngle()
        ref = gp.RefRadius() + e * float(np.cos(a))
        if offset != 0.0:
            if ref < 0:
                raise _Unmapped(f"the offset ({offset:g}) moves the cone past its apex")
            # the outward normal is cos(a) radial - sin(a) axis: the apex moves
            d = pos.Direction()
            pos = pos.Translated(gp_Vec(d.X(), d.Y(), d.Z()).Multiplied(-e * float(np.sin(a))))
            frame, s = _frame(pos)
        ca = float(np.cos(a))
        return (Cone(ref, s * a), frame,
                lambda u, v: np.column_stack([u, s * ca * np.asarray(v)]), False, 0.0)
    if isinstance(gp, gp_Sphere):
        r = positive(gp.Radius() + e, "sphere")
        return Sphere(r), frame, lambda u, v: np.column_stack([u, s * v]), True, 0.0
    if isinstance(gp, gp_Torus):
        r = positive(gp.MinorRadius() + e, "torus tube")
        return (Torus(gp.MajorRadius(), r), frame,
                lambda u, v: np.column_stack([s * np.asarray(v), u]), True, 0.0)
    raise _Unmapped(f"no cadlink surface for {type(gp).__name__}")


def _array(arr) -> np.ndarray:
    return np.array([arr.Value(i) for i in range(arr.Lower(), arr.Upper() + 1)], dtype=float)


def _bspline_surface(bs):
    """A ``Geom_BSplineSurface`` as a :class:`Nurbs`, exactly: its flat knot
    sequences, poles and weights; a periodic direction is first made
    non-periodic (OCCT inserts knots: the same surface, same parameters) and
    flagged periodic on the closed net."""
    uper, vper = bool(bs.IsUPeriodic()), bool(bs.IsVPeriodic())
    if uper or vper:
        bs = bs.Copy()
        if uper:
            bs.SetUNotPeriodic()
        if vper:
            bs.SetVNotPeriodic()
    nu, nv = bs.NbUPoles(), bs.NbVPoles()
    P = np.array([[_pnt(bs.Pole(i, j)) for j in range(1, nv + 1)] for i in range(1, nu + 1)])
    W = None
    if bs.IsURational() or bs.IsVRational():
        W = np.array([[bs.Weight(i, j) for j in range(1, nv + 1)] for i in range(1, nu + 1)])
    return Nurbs(bs.UDegree(), bs.VDegree(), _array(bs.UKnotSequence()),
                 _array(bs.VKnotSequence()), P, W, u_periodic=uper, v_periodic=vper)


def _bezier_surface(bz):
    """A ``Geom_BezierSurface`` (parameters in [0, 1]^2) as a :class:`Nurbs`."""
    p, q = bz.UDegree(), bz.VDegree()
    nu, nv = bz.NbUPoles(), bz.NbVPoles()
    P = np.array([[_pnt(bz.Pole(i, j)) for j in range(1, nv + 1)] for i in range(1, nu + 1)])
    W = None
    if bz.IsURational() or bz.IsVRational():
        W = np.array([[bz.Weight(i, j) for j in range(1, nv + 1)] for i in range(1, nu + 1)])
    return Nurbs(p, q, [0.0] * (p + 1) + [1.0] * (p + 1), [0.0] * (q + 1) + [1.0] * (q + 1),
                 P, W)


def _bspline_curve(c, t0: float, t1: float):
    """``(degree, flat knots, poles (n, 3), weights or None, periodic)`` of a
    Geom curve that is exactly a B-spline *in its own parameter*: B-spline and
    Bezier curves, and lines (over ``[t0, t1]``). Conics are not: their
    rational B-splines are not parametrized by the angle."""
    c = _unwrap(c)
    name = type(c).__name__
    if name == "Geom_Line":
        a, b = _pnt(c.Value(t0)), _pnt(c.Value(t1))
        return 1, np.array([t0, t0, t1, t1]), np.array([a, b]), None, False
    if name == "Geom_BezierCurve":
        p, n = c.Degree(), c.NbPoles()
        P = np.array([_pnt(c.Pole(i)) for i in range(1, n + 1)])
        W = np.array([c.Weight(i) for i in range(1, n + 1)]) if c.IsRational() else None
        return p, np.array([0.0] * (p + 1) + [1.0] * (p + 1)), P, W, False
    if name == "Geom_BSplineCurve":
        periodic = bool(c.IsPeriodic())
        if periodic:
            c = c.Copy()
            c.SetNotPeriodic()
        n = c.NbPoles()
        P = np.array([_pnt(c.Pole(i)) for i in range(1, n + 1)])
        W = np.array([c.Weight(i) for i in range(1, n + 1)]) if c.IsRational() else None
        return c.Degree(), _array(c.KnotSequence()), P, W, periodic
    raise _Unmapped(f"the basis curve ({name.removeprefix('Geom_')}) is not exactly a B-spline "
                    "in its own parameter")


def _extrusion(g, bounds, offset: float = 0.0):
    """``S(u, v) = C(u) + v W``: the curve's B-spline net in rows ``P_i + v0 W``
    and ``P_i + v1 W`` (degree 1 in v), exactly, OCCT's parameters; an
    extruded circle along its axis is a cylinder."""
    u0, u1, v0, v1 = bounds
    w = _pnt(g.Direction())
    curve = _unwrap(g.BasisCurve())
    if type(curve).__name__ == "Geom_Circle":
        from OCP.gp import gp_Ax3, gp_Cylinder

        circ = curve.Circ()
        ax2 = circ.Position()
        n = _pnt(ax2.Direction())
        if np.linalg.norm(np.cross(n, w)) <= 1e-12:
            # C(u) = O + r (cos u X + sin u Y): the cylinder on the same X and
            # Y, its axis along W (a left-handed placement when W = -N)
            ax3 = gp_Ax3(ax2)
            if n @ w < 0:
                ax3.ZReverse()
            return _elementary(gp_Cylinder(ax3, circ.Radius()), offset)
    p, knots, P, W, periodic = _bspline_curve(curve, u0, u1)
    if v1 <= v0:
        raise _Unmapped("the face has an empty extrusion range")
    net = np.stack([P + v0 * w, P + v1 * w], axis=1)             # (n, 2, 3)
    weights = None if W is None else np.column_stack([W, W])
    return _offset(_identity(Nurbs(p, 1, knots, [v0, v0, v1, v1], net, weights,
                                   u_periodic=periodic)), offset)


def _revolved_circle(g, offset: float):
    """A circle revolved about an axis in its plane: a torus (a sphere when
    its centre is on the axis), the circle's angle an affine function of the
    tube's (``alpha + eps v``); elsewhere not mapped."""
    from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt, gp_Sphere, gp_Torus

    circ = _unwrap(g.BasisCurve()).Circ()
    ax = g.Axis()
    o, d = _pnt(ax.Location()), _pnt(ax.Direction())
    c, r = _pnt(circ.Location()), circ.Radius()
    n, x = _pnt(circ.Axis().Direction()), _pnt(circ.XAxis().Direction())
    y = np.cross(n, x)
    scale = 1.0 + np.abs(c).max() + r
    foot = o + ((c - o) @ d) * d
    radial = c - foot
    R = float(np.linalg.norm(radial))
    if abs(n @ d) > 1e-12 or abs(n @ (c - o)) > 1e-12 * scale:
        raise _Unmapped("a revolved circle whose plane does not hold the axis")
    xt = radial / R if R > 1e-12 * scale else np.cross(n, d)
    # the circle's point at angle v is r (cos(alpha + eps v) xt + sin(alpha + eps v) d)
    alpha = float(np.arctan2(x @ d, x @ xt))
    eps = 1.0 if y @ (np.cos(alpha) * d - np.sin(alpha) * xt) > 0 else -1.0
    ax3 = gp_Ax3(gp_Pnt(*foot), gp_Dir(*d), gp_Dir(*xt))
    if R > 1e-12 * scale:
        gp = gp_Torus(ax3, R, r)
    else:
        gp = gp_Sphere(ax3, r)
    # the offset along S_u x S_v: the revolution's normal is eps times the torus'
    surface, frame, to_uv, similar, dev = _elementary(gp, eps * offset)
    return (surface, frame,
            lambda u, v: to_uv(np.asarray(u), alpha + eps * np.asarray(v)), similar, dev)


def _revolution(g, bounds):
    """``S(u, v) = Rot(axis, u) C(v)``: a :class:`CurveRevolution` of the
    basis curve's exact B-spline in a frame whose z is the axis (u the
    angle, v the curve's parameter: OCCT's, the identity map)."""
    ax = g.Axis()
    frame = Transform.from_frame(_pnt(ax.Location()), _pnt(ax.Direction()))
    _, _, v0, v1 = bounds
    p, knots, P, W, periodic = _bspline_curve(g.BasisCurve(), v0, v1)
    surface = CurveRevolution(p, knots, frame.inverse().apply(P), W, curve_periodic=periodic)
    return surface, frame, lambda u, v: np.column_stack([u, v]), True, 0.0


# ---------------------------------------------------------------------------
# trimming
# ---------------------------------------------------------------------------
def _map_face(face, name: str) -> FaceMap:
    from OCP.BRepTools import BRepTools

    surface, frame, to_uv, similar, dev = _surface(face)
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    outer = BRepTools.OuterWire_s(face)
    wires = _wires(face)
    inner = [w for w in wires if not w.IsSame(outer)]
    if _on_rectangle(face, outer, (u0, u1, v0, v1)):
        corners = to_uv(np.array([u0, u1]), np.array([v0, v1]))
        (a0, b0), (a1, b1) = corners
        ur, vr = (min(a0, a1), max(a0, a1)), (min(b0, b1), max(b0, b1))
        pu, pv = surface.periods
        region = Region(u_range=None if pu and ur[1] - ur[0] >= pu * (1 - 1e-12) - 1e-9 else ur,
                        v_range=None if pv and vr[1] - vr[0] >= pv * (1 - 1e-12) - 1e-9 else vr)
        if region.u_range is None and region.v_range is None and not (pu and pv):
            region = Region(v_range=vr)
    else:
        loop, d = _loop(face, outer, to_uv, similar)
        region, dev = Region(loops=[loop]), max(dev, d)
    entity = Entity(surface, region, frame=frame, name=name)
    holes = []
    for j, w in enumerate(inner):
        loop, d = _loop(face, w, to_uv, similar)
        dev = max(dev, d)
        holes.append(Entity(region=Region(loops=[loop]),
                            sign="negative", host=entity, name=f"{name}_hole{j}"))
    return FaceMap(-1, None, surface.kind, entity, holes, dev, to_uv)


def _wires(face) -> list:
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    out = []
    exp = TopExp_Explorer(face, TopAbs_WIRE)
    while exp.More():
        out.append(TopoDS.Wire(exp.Current()))
        exp.Next()
    return out


def _edges(face, wire) -> list:
    """``[(edge, pcurve adaptor, t_start, t_end)]`` in wire order, oriented."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.BRepTools import BRepTools_WireExplorer
    from OCP.TopAbs import TopAbs_REVERSED

    out = []
    exp = BRepTools_WireExplorer(wire, face)
    while exp.More():
        e = exp.Current()
        c = BRepAdaptor_Curve2d(e, face)
        t0, t1 = c.FirstParameter(), c.LastParameter()
        if e.Orientation() == TopAbs_REVERSED:
            t0, t1 = t1, t0
        out.append((e, c, t0, t1))
        exp.Next()
    return out


def _xy(p) -> np.ndarray:
    return np.array([p.X(), p.Y()])


def _on_rectangle(face, wire, bounds) -> bool:
    """Whether every pcurve of the wire runs along a side of the parameter
    rectangle (the face is the whole rectangle): a straight line, or a
    B-spline or Bezier curve whose poles all lie on one side (so does the
    curve, their convex combination)."""
    from OCP.GeomAbs import GeomAbs_CurveType as C

    u0, u1, v0, v1 = bounds
    eps = 1e-9 * (1.0 + max(abs(u0), abs(u1), abs(v0), abs(v1)))
    for _, c, t0, t1 in _edges(face, wire):
        kind = c.GetType()
        if kind == C.GeomAbs_Line:
            P = np.array([_xy(c.Value(t0)), _xy(c.Value(t1))])
        elif kind in (C.GeomAbs_BSplineCurve, C.GeomAbs_BezierCurve):
            g = c.BSpline() if kind == C.GeomAbs_BSplineCurve else c.Bezier()
            P = np.array([_xy(g.Pole(i)) for i in range(1, g.NbPoles() + 1)])
        else:
            return False
        on_u = np.ptp(P[:, 0]) <= eps and min(abs(P[0, 0] - u0), abs(P[0, 0] - u1)) <= eps
        on_v = np.ptp(P[:, 1]) <= eps and min(abs(P[0, 1] - v0), abs(P[0, 1] - v1)) <= eps
        if not (on_u or on_v):
            return False
    return True


def _arc_bulge(a, m, b) -> float | None:
    """Bulge of the circular arc a -> m -> b (None when the three points are
    collinear)."""
    ax, ay = a
    bx, by = b
    mx, my = m
    d = 2.0 * (ax * (my - by) + mx * (by - ay) + bx * (ay - my))
    if abs(d) <= 1e-300:
        return None
    ux = ((ax * ax + ay * ay) * (my - by) + (mx * mx + my * my) * (by - ay)
          + (bx * bx + by * by) * (ay - my)) / d
    uy = ((ax * ax + ay * ay) * (bx - mx) + (mx * mx + my * my) * (ax - bx)
          + (bx * bx + by * by) * (mx - ax)) / d
    c = np.array([ux, uy])
    ang = [float(np.arctan2(*(p - c)[::-1])) for p in (a, m, b)]
    ccw = (ang[2] - ang[0]) % TWO_PI
    mid = (ang[1] - ang[0]) % TWO_PI
    theta = ccw if mid <= ccw else -((ang[0] - ang[2]) % TWO_PI)
    return float(np.tan(theta / 4.0))


def _loop(face, wire, to_uv, similar: bool) -> tuple[Loop, float]:
    """A wire as a loop of the entity's (u, v) plane, exactly: lines and
    (where ``to_uv`` keeps circles circles) circles as straight and arc
    edges, every other pcurve as a ``nurbs`` edge; and the deviation: the
    largest gap (in space) between one pcurve's end and the next one's start,
    which the loop closes."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_CurveType as C

    srf = BRepAdaptor_Surface(face, True)
    pts, bulges, curves = [], [], []

    def uv(p2):
        return to_uv(np.array([p2[0]]), np.array([p2[1]]))[0]

    for e, c, t0, t1 in _edges(face, wire):
        if BRep_Tool.Degenerated_s(e) and c.GetType() != C.GeomAbs_Line:
            continue
        kind = c.GetType()
        if kind == C.GeomAbs_Line:
            pts.append(uv(_xy(c.Value(t0))))
            bulges.append(0.0)
            curves.append(None)
        elif kind == C.GeomAbs_Circle and similar:
            # split at quarter turns: no arc edge closes on itself
            n = max(1, int(np.ceil(abs(t1 - t0) / (np.pi / 2) - 1e-9)))
            for k in range(n):
                a, b = t0 + (t1 - t0) * k / n, t0 + (t1 - t0) * (k + 1) / n
                pa, pm, pb = (uv(_xy(c.Value(float(x)))) for x in (a, 0.5 * (a + b), b))
                pts.append(pa)
                bulges.append(_arc_bulge(pa, pm, pb) or 0.0)
                curves.append(None)
        else:
            # a closed pcurve (a hole's single edge) in halves: each edge
            # runs between two distinct vertices
            closed = np.linalg.norm(_xy(c.Value(t0)) - _xy(c.Value(t1))) <= 1e-12 * (
                1.0 + np.abs(_xy(c.Value(t0))).max())
            cuts = np.linspace(t0, t1, 3 if closed else 2)
            for a, b in itertools.pairwise(cuts):
                curve = _pcurve(c, float(a), float(b), to_uv)
                if curve.degree == 1:        # its control polygon: straight edges
                    for q in curve.control_points[:-1]:
                        pts.append(q)
                        bulges.append(0.0)
                        curves.append(None)
                    continue
                pts.append(curve.points(curve.domain[0])[0])
                bulges.append(0.0)
                curves.append(curve)
    P = np.array(pts)
    # each curve edge must end on the next vertex: close OCCT's gaps (within
    # its edge tolerance) by moving the curve's last pole there
    dev = 0.0
    n = len(P)
    for k, curve in enumerate(curves):
        if curve is None:
            continue
        end = curve.points(curve.domain[1])[0]
        nxt = P[(k + 1) % n]
        if not np.array_equal(end, nxt):
            curves[k] = _ending_at(curve, nxt)
            dev = max(dev, _gap(srf, to_uv, end, nxt))
    keep = np.ones(n, dtype=bool)
    if n > 1:   # drop repeated vertices (zero-length straight edges)
        nxt = np.roll(P, -1, axis=0)
        short = np.linalg.norm(P - nxt, axis=1) <= 1e-12 * (1.0 + np.abs(P).max())
        keep = ~short | np.array([c is not None for c in curves])
    kept = [c for c, k in zip(curves, keep, strict=True) if k]
    loop = Loop(P[keep], np.array(bulges)[keep],
                kept if any(c is not None for c in kept) else None)
    return loop, dev


def _gap(srf, to_uv, a, b) -> float:
    """The distance in space between two entity (u, v) points of a face
    (through the inverse of the affine ``to_uv``)."""
    o = to_uv(np.array([0.0]), np.array([0.0]))[0]
    J = np.column_stack([to_uv(np.array([1.0]), np.array([0.0]))[0] - o,
                         to_uv(np.array([0.0]), np.array([1.0]))[0] - o])
    pa, pb = (np.linalg.solve(J, q - o) for q in (a, b))
    return float(np.linalg.norm(_pnt(srf.Value(*pa)) - _pnt(srf.Value(*pb))))


def _ending_at(curve: NurbsCurve, point) -> NurbsCurve:
    """The same clamped curve with its last control point moved to ``point``."""
    h = curve.homogeneous.copy()
    w = h[-1, -1]
    h[-1, :-1] = np.asarray(point, dtype=float) * w
    return NurbsCurve(curve.degree, curve.knots, h[:, :-1] / h[:, -1:],
                      None if np.all(h[:, -1] == 1.0) else h[:, -1])


# pcurve types OCCT converts to a B-spline exactly (Geom2dConvert: B-splines
# and Bezier curves as they are, conics as rational quadratics)
_EXACT_PCURVES = ("GeomAbs_BSplineCurve", "GeomAbs_BezierCurve", "GeomAbs_Circle",
                  "GeomAbs_Ellipse", "GeomAbs_Hyperbola", "GeomAbs_Parabola")


def _pcurve(c, t0: float, t1: float, to_uv) -> NurbsCurve:
    """The pcurve ``c`` (a ``BRepAdaptor_Curve2d``) from ``t0`` to ``t1`` as
    an exact 2-D :class:`NurbsCurve` of the entity's (u, v): OCCT's B-spline
    of the piece, its poles through the affine ``to_uv`` (weights kept);
    reversed when ``t1 < t0``."""
    from OCP.Geom2d import Geom2d_TrimmedCurve
    from OCP.Geom2dConvert import Geom2dConvert

    kind = str(c.GetType()).rsplit(".", 1)[-1]
    if kind not in _EXACT_PCURVES:
        raise _Unmapped(f"a trimming curve is a {kind.removeprefix('GeomAbs_')} (not exactly "
                        "a B-spline)")
    lo, hi = min(t0, t1), max(t0, t1)
    bs = Geom2dConvert.CurveToBSplineCurve_s(Geom2d_TrimmedCurve(c.Curve(), lo, hi))
    if bs.IsPeriodic():
        bs.SetNotPeriodic()
    if t1 < t0:
        bs.Reverse()
    n = bs.NbPoles()
    P = np.array([_xy(bs.Pole(i)) for i in range(1, n + 1)])
    W = np.array([bs.Weight(i) for i in range(1, n + 1)]) if bs.IsRational() else None
    return NurbsCurve(bs.Degree(), _array(bs.KnotSequence()), to_uv(P[:, 0], P[:, 1]), W)


# ---------------------------------------------------------------------------
# meshes and USD
# ---------------------------------------------------------------------------
def _mesh(shape, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """OCCT's tessellation of a solid (its own frame), welded along edges."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_REVERSED
    from OCP.TopLoc import TopLoc_Location

    BRepMesh_IncrementalMesh(shape, tol, False, 0.5, False)
    verts, faces, base = [], [], 0
    for f in _faces(shape):
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(f, loc)
        if tri is None:
            continue
        trsf = loc.Transformation()
        V = np.array([_pnt(tri.Node(i).Transformed(trsf)) for i in range(1, tri.NbNodes() + 1)])
        T = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)]) - 1
        if f.Orientation() == TopAbs_REVERSED:
            T = T[:, ::-1]
        verts.append(V)
        faces.append(T + base)
        base += len(V)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=int)
    V, F = np.vstack(verts), np.vstack(faces)
    scale = max(float(np.abs(V).max()), 1e-300)
    _, first, inv = np.unique(np.round(V / (1e-9 * scale)), axis=0, return_index=True,
                              return_inverse=True)
    return V[first], inv.reshape(-1)[F]


def step_stage(imp: StepImport):
    """The imported parts as a USD stage in memory (scene contract)."""
    stage = new_stage(None, imp.meters_per_unit)
    root = imp.solids[0].path.split("/")[1]
    UsdGeom.Xform.Define(stage, "/" + root)
    stage.SetDefaultPrim(stage.GetPrimAtPath("/" + root))
    for s in imp.solids:
        parent = s.path.rsplit("/", 1)[0]
        if not stage.GetPrimAtPath(parent):
            UsdGeom.Xform.Define(stage, parent)
        author_solid(stage, s.solid, s.path,
                     [f"{u.what}: {u.why}" for u in imp.unmapped if u.path == s.path])
        V, F = s.mesh
        if len(F):
            mesh = UsdGeom.Mesh.Define(stage, f"{s.path}/mesh")
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(V, np.float32)))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(F)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(np.asarray(F, int).ravel().tolist()))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.GetPrim().CreateAttribute("cadlink:role", Sdf.ValueTypeNames.Token,
                                           custom=False,
                                           variability=Sdf.VariabilityUniform).Set("mesh")
    stage.GetRootLayer().customLayerData = {"cadlink": {
        "source": os.path.basename(imp.file), "tolerance": imp.tolerance,
        "deviation": imp.deviation, "unmapped": Vt.StringArray([str(u) for u in imp.unmapped])}}
    return stage


def write_usd(imp: StepImport, out_path, force: bool = False) -> Path:
    """Write the imported parts as a USD file (whole or not at all)."""
    out = validate_outputs([imp.file], layers=[out_path], force=force)[0]
    return export_layer(step_stage(imp), out)
