"""Write the STL collision meshes of ``mesh_arm.urdf`` under ``meshes/`` (issue 16).

Run from the repository root with the project's environment (trimesh and
manifold3d): ``python tests/assets/robots/mesh_arm.py``; the output is
deterministic. ``make_assets.py`` then converts the URDF with NVIDIA's
``urdf-usd-converter`` like the other test robots.

``mesh_arm.urdf`` (written by hand, as ``arm.urdf``) is a four-joint arm
whose every link collides as a closed, outward-oriented triangle mesh, as
most published robot descriptions give them:

- ``base_link``: a 64-sided prism (r 0.1, z 0 .. 0.2), ``meshes/base.stl``;
- ``turret_link`` (``pan``, about z at z 0.2): a 48-sided prism (r 0.07,
  z 0 .. 0.15), ``meshes/turret.stl``;
- ``upper_link`` (``lift``, about y at z 0.15 of the turret): a capsule
  (r 0.05, axis x 0 .. 0.5), ``meshes/upper.stl``;
- ``fore_link`` (``elbow``, about y at x 0.5): a capsule (r 0.04, x 0 .. 0.4)
  fused with a motor housing box on its top side (x 0.15 .. 0.27, |y| < 0.045,
  z 0 .. 0.07) — not convex, ``meshes/fore.stl``;
- ``tool_link`` (``wrist``, about y at x 0.4): a 48-sided cone (base r 0.03,
  0.12 long) written in **millimetres** and scaled by the URDF
  (``scale="0.001 0.001 0.001"``) with its axis turned from z to x by the
  collision origin's rpy, as CAD exports of tools often are,
  ``meshes/tool_mm.stl``.

Visual geometry differs from the collision geometry (a primitive, or the
same STL for the turret), so a checker that picks up visuals is caught.
"""

from __future__ import annotations

from pathlib import Path

import manifold3d
import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
MESHES = HERE / "meshes"


def _checked(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Refuse a mesh that does not enclose a volume with outward normals."""
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise ValueError(f"{name}: not a closed, outward-oriented mesh")
    return mesh


def _fore() -> trimesh.Trimesh:
    """The fore link: a capsule along x with a box fused on top (manifold3d
    union, so the result is one closed manifold)."""
    cap = trimesh.creation.capsule(height=0.4, radius=0.04, count=[40, 20])
    cap.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    cap.apply_translation([0.2, 0.0, 0.0])
    box = trimesh.creation.box(extents=[0.12, 0.09, 0.07])
    box.apply_translation([0.21, 0.0, 0.035])
    parts = [manifold3d.Manifold(manifold3d.Mesh(np.asarray(m.vertices, np.float32),
                                                 np.asarray(m.faces, np.uint32)))
             for m in (cap, box)]
    out = (parts[0] + parts[1]).to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties[:, :3], float),
                           np.asarray(out.tri_verts), process=True)


def meshes() -> dict[str, trimesh.Trimesh]:
    """The collision meshes in their STL frames (the tool in millimetres)."""
    base = trimesh.creation.cylinder(radius=0.1, height=0.2, sections=64)
    turret = trimesh.creation.cylinder(radius=0.07, height=0.15, sections=48)
    upper = trimesh.creation.capsule(height=0.5, radius=0.05, count=[48, 24])
    tool = trimesh.creation.cone(radius=30.0, height=120.0, sections=48)
    out = {"base": base, "turret": turret, "upper": upper, "fore": _fore(), "tool_mm": tool}
    return {k: _checked(m, k) for k, m in out.items()}




def main() -> None:
    """Write the STL files (binary)."""
    MESHES.mkdir(exist_ok=True)
    for name, mesh in meshes().items():
        mesh.export(MESHES / f"{name}.stl", file_type="stl")


if __name__ == "__main__":
    main()
