"""The entity model of cadlink: exact surfaces, trimmed regions, entities, solids.

Everything here is pure numpy geometry: arrays of parameters in, arrays of
points out. See the README for the model and its conventions.
"""

from .analytic import Catenoid, Cone, Cylinder, Plane, Sphere, Torus
from .bicubic import Bicubic
from .derived import CurveRevolution, Offset
from .edges import Edges
from .entity import Entity, Sign
from .errors import CadlinkError, GeometryError, SceneError, UnsupportedError, entity_context
from .mesh import Bvh, TriangleMesh
from .nurbs import Nurbs, NurbsCurve
from .primitives import (
    box_solid,
    capsule_solid,
    circle_loop,
    cone_solid,
    cylinder_solid,
    mesh_solid,
    plate_with_holes,
    rectangle_loop,
    sphere_solid,
    torus_solid,
)
from .regions import (
    Loop,
    Region,
    boundary_distance,
    combined_indicator,
    from_sine,
    in_sector,
    sine_substitution,
    to_sine,
    trimmed_curve,
    winding_number,
)
from .registry import SURFACES, make_entity, make_surface, mapped_attributes, surface_attributes
from .solid import Solid
from .splines import Revolution, Ruled
from .surface import Surface, SurfaceEval
from .tessellate import EntityMesh, tessellate_entity, tessellate_solid
from .tolerance import TOL, Tolerance
from .transform import Transform

__all__ = [
    "SURFACES",
    "TOL",
    "Bicubic",
    "Bvh",
    "CadlinkError",
    "Catenoid",
    "Cone",
    "CurveRevolution",
    "Cylinder",
    "Edges",
    "Entity",
    "EntityMesh",
    "GeometryError",
    "Loop",
    "Nurbs",
    "NurbsCurve",
    "Offset",
    "Plane",
    "Region",
    "Revolution",
    "Ruled",
    "SceneError",
    "Sign",
    "Solid",
    "Sphere",
    "Surface",
    "SurfaceEval",
    "Tolerance",
    "Torus",
    "Transform",
    "TriangleMesh",
    "UnsupportedError",
    "boundary_distance",
    "box_solid",
    "capsule_solid",
    "circle_loop",
    "combined_indicator",
    "cone_solid",
    "cylinder_solid",
    "entity_context",
    "from_sine",
    "in_sector",
    "make_entity",
    "make_surface",
    "mapped_attributes",
    "mesh_solid",
    "plate_with_holes",
    "rectangle_loop",
    "scaled_attributes",
    "sine_substitution",
    "sphere_solid",
    "surface_attributes",
    "tessellate_entity",
    "tessellate_solid",
    "to_sine",
    "torus_solid",
    "trimmed_curve",
    "winding_number",
]
