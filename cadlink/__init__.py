"""cadlink: exact collision detection between solids of analytic surface entities.

The front door: the common work in a few names, loaded on first use (so
that ``import cadlink.entities`` does not pull in USD)::

    import cadlink

    scene = cadlink.load_scene("cell.usda")                  # a USD (or STEP) scene
    run = cadlink.check(scene, request=cadlink.CollisionRequest(margin=0.005))
    program = cadlink.load_program(scene, "program.csv", dt=0.05)
    run = cadlink.plan(program)                              # every step of a robot program
    d = cadlink.distance(a, b)                               # a certified [lower, upper]

- :func:`load_scene` — a USD or STEP file as a :class:`~cadlink.scene.Scene`;
- :func:`load_mesh` — a mesh file (STL, OBJ, PLY, OFF, GLB/GLTF) as a mesh
  solid, checked exactly as its triangles;
- :func:`check` — every unfiltered pair at each time code (``cadlink check``);
- :func:`load_program`, :func:`plan` — a robot program step by step
  (``cadlink plan``);
- :func:`distance` — the distance of two solids as a certified interval;
- :class:`Kinematics` — forward kinematics (``scene.kinematics()``, DH tables);
- :func:`crossval` — mesh verdicts against the exact ones (``cadlink crossval``);
- :class:`CollisionRequest`, :class:`CollisionResult`, :class:`DistanceRequest`,
  :class:`DistanceResult` — what a query is asked and what it answers;
- :func:`sample_path` — a bundled sample file (the die set, the robot cell);
- :class:`CadlinkError` — the one error type (bad input: ``SceneError``,
  ``GeometryError``).

The geometry lives in :mod:`cadlink.entities`, the detector in
:mod:`cadlink.detector`.
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path

__version__ = "0.1.0"

# Run from a source checkout (the repository root first on sys.path, as
# ``python -m cadlink.cli`` there puts it), this folder shadows the installed
# package, whose entities/, detector/ and samples/ live beside it: search the
# checkout's root for them too. An installed cadlink holds them inside.
_HERE = Path(__file__).resolve().parent
if not (_HERE / "entities").is_dir() and (_HERE.parent / "entities" / "__init__.py").is_file():
    __path__.append(str(_HERE.parent))

#: front-door name -> the module that defines it
_FRONT = {
    "load_scene": "cadlink.scene",
    "load_mesh": "cadlink.meshfiles",
    "Scene": "cadlink.scene",
    "check": "cadlink.checking",
    "CheckRun": "cadlink.checking",
    "plan": "cadlink.planning",
    "PlanRun": "cadlink.planning",
    "load_program": "cadlink.program",
    "Program": "cadlink.program",
    "crossval": "cadlink.crossvalidation",
    "sample_path": "cadlink.bundled",
    "distance": "cadlink.detector",
    "distances": "cadlink.detector",
    "check_solids": "cadlink.detector",
    "CollisionRequest": "cadlink.detector",
    "CollisionResult": "cadlink.detector",
    "DistanceRequest": "cadlink.detector",
    "DistanceResult": "cadlink.detector",
    "Kinematics": "cadlink.detector.kinematics",
    "CadlinkError": "cadlink.entities",
    "SceneError": "cadlink.entities",
    "GeometryError": "cadlink.entities",
}

__all__ = ["__version__", *sorted(_FRONT)]


def __getattr__(name: str):
    """Load a front-door name from its module on first use."""
    module = _FRONT.get(name)
    if module is None:
        raise AttributeError(f"module 'cadlink' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_FRONT))
