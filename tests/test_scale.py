"""Many solids (issue 15): the hulls built without an LP stay conservative,
the primitives' hulls from their support mappings are those of their
entities, and a random scene of a few hundred gprims checked through the
vectorized broad phase finds exactly the colliding pairs a pairwise check
finds."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cadlink.bundled import sample_names, sample_path
from cadlink.checking import check
from cadlink.detector import CollisionRequest, PosedEntity, check_solids
from cadlink.detector.queries import broad_phase
from cadlink.detector.reference import sample_material
from cadlink.entities import (
    Solid,
    Transform,
    box_solid,
    capsule_solid,
    cone_solid,
    cylinder_solid,
    sphere_solid,
    torus_solid,
)
from cadlink.entities.hull import hull_of, world_boxes
from cadlink.scene import load_scene


def random_solid(kind: str, rng, name: str = "/s") -> Solid:
    a, b, c = rng.uniform(0.2, 2.0, 3)
    axis = str(rng.choice(["X", "Y", "Z"]))
    return {"box": lambda: box_solid(name, (a, b, c)),
            "sphere": lambda: sphere_solid(name, a),
            "cylinder": lambda: cylinder_solid(name, a, b, axis),
            "cone": lambda: cone_solid(name, a, b, axis),
            "capsule": lambda: capsule_solid(name, a, b, axis),
            "torus": lambda: torus_solid(name, a + b, min(a, b) / 2)}[kind]()


KINDS = ("box", "sphere", "cylinder", "cone", "capsule", "torus")


def rigid(rng, spread: float) -> Transform:
    return Transform(Rotation.random(random_state=rng), rng.uniform(-spread, spread, 3))


def material(solid: Solid, pose: Transform) -> np.ndarray:
    return np.vstack([sample_material(PosedEntity(e, pose, solid.holes(e)), 25)[0]
                      for e in solid.positives])


def assert_holds(solid: Solid, pose: Transform, rng) -> None:
    """Material points lie in the posed hull (its slabs and its box) and in
    the world box :func:`world_boxes` gives it; the vertices span the slabs."""
    h = solid.hull
    x = material(solid, pose)
    size = float(np.max(h.offsets))
    ph = h.posed(pose)
    assert np.all(x @ ph.directions.T <= ph.offsets + 1e-12 * size)
    assert np.all(h.vertices @ h.directions.T <= h.offsets + 1e-9 * size)
    np.testing.assert_allclose((h.vertices @ h.directions.T).max(axis=0), h.offsets,
                               atol=1e-9 * size)
    lo, hi = world_boxes([h], [pose])
    assert np.all(lo[0] <= ph.lo + 1e-12 * size) and np.all(ph.hi <= hi[0] + 1e-12 * size)
    assert np.all(x >= lo[0] - 1e-12 * size) and np.all(x <= hi[0] + 1e-12 * size)


@pytest.mark.parametrize("kind", KINDS)
def test_hull_holds_the_material_of_random_solids(kind):
    rng = np.random.default_rng(len(kind))
    for _ in range(4):
        s = random_solid(kind, rng)
        assert_holds(s, rigid(rng, 5.0), rng)
        if s.convex is not None:
            # the hull given without entities is the hull of the entities
            h = hull_of(s.positives)
            np.testing.assert_allclose(h.directions, s.hull.directions, rtol=0, atol=1e-15)
            np.testing.assert_allclose(h.offsets, s.hull.offsets, rtol=0,
                                       atol=1e-11 * float(np.max(h.offsets)))


@pytest.mark.parametrize("name", [n for n in sample_names() if n.endswith(".usda")])
def test_hull_holds_the_material_of_the_sample_solids(name):
    rng = np.random.default_rng(7)
    for ss in load_scene(sample_path(name)).solids[:6]:
        assert_holds(ss.solid, ss.solid.pose, rng)
        assert_holds(ss.solid, rigid(rng, 1.0) @ ss.solid.pose, rng)


def test_flat_entities_get_a_thickened_hull():
    """A single face: its hull is a thin slab around it, not an empty polytope."""
    face = box_solid("/b", (1.0, 2.0, 3.0)).entities[0]
    h = hull_of([face])
    width = h.offsets[:3] + h.offsets[13:16]
    assert np.all(width > 0) and np.min(width) < 1e-5 * np.max(width)
    assert len(h.vertices) >= 8


def test_hull_separation_never_culls_a_collision():
    """Random close pairs of every kind: when the exact detector says they
    collide, neither the hull test nor the vectorized world boxes separate
    them."""
    rng = np.random.default_rng(3)
    colliding = 0
    for k in range(len(KINDS) ** 2):
        a = random_solid(KINDS[k % len(KINDS)], rng, "/a").posed(rigid(rng, 1.0))
        b = random_solid(KINDS[k // len(KINDS)], rng, "/b").posed(rigid(rng, 1.0))
        if not check_solids(a, b, CollisionRequest(first_only=True)).colliding:
            continue
        colliding += 1
        assert not a.world_hull().separated(b.world_hull(), 0.0)
        lo, hi = world_boxes([a.hull, b.hull], [a.pose, b.pose])
        assert len(broad_phase(lo, hi, 0.0)) == 1
    assert colliding > 20


def test_sweep_in_blocks_finds_every_overlapping_box():
    rng = np.random.default_rng(5)
    lo = rng.uniform(0, 10, (400, 3))
    hi = lo + rng.uniform(0, 1.5, (400, 3))
    i, j = np.triu_indices(400, 1)
    near = np.all((lo[i] <= hi[j] + 0.1) & (lo[j] <= hi[i] + 0.1), axis=1)
    expect = {(a, b) for a, b in zip(i[near], j[near], strict=True)}
    for block in (1, 17, 1 << 20):
        got = broad_phase(lo, hi, 0.1, block=block)
        assert {tuple(sorted(p)) for p in got.tolist()} == expect and len(got) == len(expect)


GPRIM = """    def {kind} "S{k:04d}"
    {{
        {attrs}
        double3 xformOp:translate = ({t[0]!r}, {t[1]!r}, {t[2]!r})
        quatd xformOp:orient = ({q[3]!r}, {q[0]!r}, {q[1]!r}, {q[2]!r})
        uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:orient"]
    }}
"""


def test_random_scene_agrees_with_pairwise_checks(tmp_path):
    """150 random Cube, Sphere and Cylinder gprims in one USD file: ``check``
    (vectorized loading, world boxes, sweep) lists as colliding exactly the
    pairs a pairwise ``check_solids`` of the same shapes built here finds
    colliding (pairs whose exact world boxes are apart cannot collide)."""
    rng = np.random.default_rng(11)
    n, side = 150, 12.0
    kinds = rng.integers(0, 3, n)
    at = rng.uniform(0, side, (n, 3))
    rot = Rotation.random(n, random_state=rng)
    size = rng.uniform(0.4, 1.6, (n, 2))
    text, solids = ['#usda 1.0\n(\n    defaultPrim = "World"\n)\ndef Xform "World"\n{\n'], []
    for k in range(n):
        pose, path = Transform(rot[k].as_matrix(), at[k]), f"/World/S{k:04d}"
        if kinds[k] == 0:
            kind, attrs = "Cube", f"double size = {float(size[k, 0])!r}"
            solid = box_solid(path, [size[k, 0]] * 3)
        elif kinds[k] == 1:
            kind, attrs = "Sphere", f"double radius = {float(size[k, 0] / 2)!r}"
            solid = sphere_solid(path, size[k, 0] / 2)
        else:
            kind = "Cylinder"
            attrs = f'double radius = {float(size[k, 0] / 2)!r}\n        double height = ' \
                    f'{float(size[k, 1])!r}\n        uniform token axis = "Z"'
            solid = cylinder_solid(path, size[k, 0] / 2, size[k, 1])
        text.append(GPRIM.format(kind=kind, k=k, attrs=attrs, t=at[k].tolist(),
                                 q=rot[k].as_quat().tolist()))
        solids.append(solid.posed(pose))
    file = tmp_path / "scene.usda"
    file.write_text("".join(text) + "}\n")

    request = CollisionRequest(first_only=True)
    run = check(file, request=request, progress=False)
    listed = run.frames[0].pairs
    got = {(p.a, p.b) for p in listed if p.colliding}
    boxes = [s.bounds() for s in solids]
    expect = set()
    for i in range(n):
        for j in range(i + 1, n):
            (la, ha), (lb, hb) = boxes[i], boxes[j]
            if np.all(la <= hb) and np.all(lb <= ha) and \
                    check_solids(solids[i], solids[j], request).colliding:
                expect.add((solids[i].name, solids[j].name))
    assert len(expect) > 10
    assert got == expect
    # listed are the pairs the solids' hulls do not separate (all pairs of
    # hull boxes tested, then the hulls), no more
    hulls = [s.world_hull() for s in run.scene.posed()]
    lo, hi = np.array([h.lo for h in hulls]), np.array([h.hi for h in hulls])
    i, j = np.triu_indices(n, 1)
    near = np.all((lo[i] <= hi[j] + run.geometric) & (lo[j] <= hi[i] + run.geometric), axis=1)
    names = [s.path for s in run.scene.solids]
    unculled = {tuple(sorted((names[a], names[b]))) for a, b in zip(i[near], j[near], strict=True)
                if not hulls[a].separated(hulls[b], run.geometric)}
    assert {(p.a, p.b) for p in listed} == unculled
    assert run.frames[0].pairs_culled == n * (n - 1) // 2 - len(listed)
