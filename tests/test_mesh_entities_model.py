"""Triangle meshes as polyhedral solids (entities.mesh): cleaning, closedness,
faces merged into planar entities, the box hierarchy."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from cadlink.entities import Bvh, GeometryError, Solid, Transform, TriangleMesh, mesh_solid


def _box(size=(1.0, 2.0, 3.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(size)


def test_box_is_six_faces_and_closed():
    b = _box()
    s = mesh_solid("box", b.vertices, b.faces)
    assert s.closed and s.mesh_only and s.analytic_positives == ()
    assert len(s.entities) == 6
    assert sorted(round(float(e.region.loops[0].area), 9) for e in s.entities) == [2, 2, 3, 3, 6, 6]
    np.testing.assert_allclose(s.bounds()[0], [-0.5, -1, -1.5])
    assert s.size == pytest.approx(3.0)


def test_stl_corners_are_welded_and_inside_out_is_turned():
    b = _box()
    corners = b.vertices[b.faces[:, ::-1]].reshape(-1, 3)       # unwelded, wound inward
    m = TriangleMesh(corners, np.arange(len(corners)).reshape(-1, 3))
    assert len(m.vertices) == 8 and m.closed and m.reoriented
    assert np.all(np.einsum("ij,ij->i", m.normals, m.corners.mean(axis=1)) > 0)   # outward


def test_open_and_non_manifold_meshes_are_surfaces():
    b = _box()
    open_ = TriangleMesh(b.vertices, b.faces[:-1])
    assert not open_.closed and open_.problem == "3 open edges"
    fin = np.vstack([b.faces, [[0, 1, 8]]])                      # a fin on an edge
    nm = TriangleMesh(np.vstack([b.vertices, [[5.0, 5.0, 5.0]]]), fin)
    assert not nm.closed and "non-manifold edge" in nm.problem
    assert not mesh_solid("open", b.vertices, b.faces[:-1]).closed


def test_inconsistent_winding_is_fixed_when_orientable():
    b = _box()
    faces = b.faces.copy()
    faces[3] = faces[3, ::-1]
    m = TriangleMesh(b.vertices, faces)
    assert m.closed and m.reoriented


def test_degenerate_triangles_are_dropped_and_counted():
    b = _box()
    m = TriangleMesh(b.vertices, np.vstack([b.faces, [[0, 0, 1], [2, 1, 1]]]))
    assert m.dropped == 2 and len(m.triangles) == 12 and m.closed


def test_collinear_triangle_is_degenerate():
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float)
    m = TriangleMesh(V, [[0, 1, 2], [0, 1, 3]])
    assert m.dropped == 1 and len(m.triangles) == 1


@pytest.mark.parametrize(("points", "triangles", "attr"), [
    ([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "points"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], "points"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "faceVertexIndices"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, -1]], "faceVertexIndices"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.0, 2.0]], "faceVertexIndices"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], "faceVertexIndices"),
])
def test_bad_meshes_name_the_attribute(points, triangles, attr):
    with pytest.raises(GeometryError) as err:
        TriangleMesh(points, triangles, "part")
    assert err.value.parameter == attr


def test_tessellated_cylinder_keeps_its_facets():
    c = trimesh.creation.cylinder(0.5, 2.0, sections=64)
    s = mesh_solid("cyl", c.vertices, c.faces)
    assert len(s.entities) == 66 and s.closed


def test_face_with_a_hole_is_one_entity_with_two_loops():
    outer = trimesh.creation.box((4.0, 4.0, 1.0))
    hole = trimesh.creation.box((1.0, 1.0, 2.0))
    plate = outer.difference(hole)
    s = mesh_solid("plate", plate.vertices, plate.faces)
    assert s.closed
    loops = sorted(len(e.region.loops) for e in s.entities)
    assert loops.count(2) == 2 and len(s.entities) == 10      # top and bottom have holes
    top = next(e for e in s.entities if len(e.region.loops) == 2
               and e.frame.apply_vector([0, 0, 1])[2] > 0.5)
    uv = top.frame.inverse().apply(np.array([[0.0, 0.0, 0.5], [1.5, 1.5, 0.5]]))[:, :2]
    assert top.material(uv).tolist() == [0, 1]                 # the hole, the material


def test_curved_chains_are_not_merged():
    sph = trimesh.creation.icosphere(2)
    s = mesh_solid("ball", sph.vertices, sph.faces)
    assert len(s.entities) == len(sph.faces)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 3), st.integers(1, 8), st.integers(0, 2**31 - 1))
def test_hierarchy_holds_its_triangles(subdiv, leaf, seed):
    rng = np.random.default_rng(seed)
    sph = trimesh.creation.icosphere(subdiv)
    V = sph.vertices * rng.uniform(0.1, 10.0, 3) + rng.normal(size=3)
    m = TriangleMesh(V, sph.faces)
    bvh = Bvh.build(m.corners, leaf)
    assert sorted(bvh.order.tolist()) == list(range(len(m.triangles)))
    assert len(bvh.lo[0]) == 1 and all(len(lo) == 2**k for k, lo in enumerate(bvh.lo))
    leaves = bvh.leaf_triangles(np.arange(len(bvh.lo[-1])))
    real = leaves >= 0
    c = m.corners[np.where(real, leaves, 0)]
    lo = np.where(real[..., None], c.min(axis=2), np.inf).min(axis=1)
    hi = np.where(real[..., None], c.max(axis=2), -np.inf).max(axis=1)
    np.testing.assert_array_equal(lo, bvh.lo[-1])               # exact extents
    np.testing.assert_array_equal(hi, bvh.hi[-1])
    for k in range(bvh.depth):
        assert np.all(bvh.lo[k] <= np.minimum(bvh.lo[k + 1][0::2], bvh.lo[k + 1][1::2]))
        assert np.all(bvh.hi[k] >= np.maximum(bvh.hi[k + 1][0::2], bvh.hi[k + 1][1::2]))


def test_union_of_meshes_stays_lazy_and_placed():
    b = _box((1.0, 1.0, 1.0))
    part = mesh_solid("p", b.vertices, b.faces)
    u = Solid.union("u", [(part, Transform()), (part, Transform.from_translation([3, 0, 0]))])
    assert "parts" not in u._cache and u.mesh_only and u.closed
    np.testing.assert_allclose(u.bounds()[1], [3.5, 0.5, 0.5])
    np.testing.assert_allclose(u.shell_bounds(1)[0], [2.5, -0.5, -0.5])
    assert len(u.shells) == 2 and len(u.entities) == 12


def test_a_mesh_is_its_own_tessellation():
    sph = trimesh.creation.icosphere(1)
    s = mesh_solid("ball", sph.vertices, sph.faces).posed(Transform.from_translation([1, 2, 3]))
    for tol in (1e-1, 1e-4):
        t = s.tessellate(tol)
        assert len(t.faces) == len(sph.faces)
        np.testing.assert_allclose(t.vertices.mean(axis=0), [1, 2, 3], atol=1e-12)


def test_convex_meshes_carry_their_vertex_support():
    b = mesh_solid("box", _box().vertices, _box().faces)
    assert b.convex is not None
    np.testing.assert_allclose(b.convex.extents(np.eye(3)), [0.5, 1.0, 1.5])
    dent = _box().vertices.copy()
    faces = _box().faces
    lshape = trimesh.creation.box((2, 2, 2)).difference(
        trimesh.creation.box((2, 2, 2), transform=trimesh.transformations.translation_matrix(
            [1, 1, 0])))
    assert mesh_solid("l", lshape.vertices, lshape.faces).convex is None
    assert mesh_solid("open", dent, faces[:-1]).convex is None
    ico = trimesh.creation.icosphere(2)
    assert mesh_solid("ball", ico.vertices, ico.faces).convex is not None
