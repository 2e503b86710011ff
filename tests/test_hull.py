"""Hulls (k-DOPs of exact extents): they contain their entities, their
vertices are their support points, and a separation they claim is real."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from test_pairs_random import KINDS, make

from cadlink.detector import PosedEntity, check_solids
from cadlink.detector.reference import sample_material
from cadlink.entities import Entity, Plane, Region, Solid, Transform, box_solid, cylinder_solid

SEEDS = st.integers(0, 2**32 - 1)


def rigid(rng, spread: float = 2.0) -> Transform:
    return Transform(Rotation.random(random_state=rng), rng.uniform(-spread, spread, 3))


def samples(entity: Entity, pose: Transform) -> np.ndarray:
    return sample_material(PosedEntity(entity, pose), 40)[0]


@pytest.mark.parametrize("kind", KINDS)
def test_hull_contains_its_entity_and_is_tight(kind):
    rng = np.random.default_rng(len(kind))
    for _ in range(3):
        frame = rigid(rng)
        e = make(kind, rng)
        e = Entity(e.surface, e.region, frame=frame, name=kind)
        h = e.hull
        u0, u1, v0, v1 = e.rect
        uu, vv = np.meshgrid(np.linspace(u0, u1, 60), np.linspace(v0, v1, 60))
        grid = e.points(uu.ravel(), vv.ravel())
        x = np.vstack([samples(e, Transform()), grid])
        # every point of the material and of its rect satisfies every slab ...
        assert np.all(x @ h.directions.T <= h.offsets + 1e-12)
        # ... and the extents are exact over the rect: a grid point comes close
        # to each face (within the grid's step on a unit-size entity); Bezier
        # patches are bounded by their control nets, which are not tight
        if kind != "bicubic":
            assert np.all((grid @ h.directions.T).max(axis=0) >= h.offsets - 0.05)
        # the vertices satisfy the slabs and span the same extents
        assert np.all(h.vertices @ h.directions.T <= h.offsets + 1e-9)
        np.testing.assert_allclose((h.vertices @ h.directions.T).max(axis=0), h.offsets,
                                   atol=1e-9)


def test_flat_solid_gets_a_hull():
    """A single planar face (not closed): the polytope is flat, thickened a
    relative 1e-6 so that its vertices exist."""
    face = Entity(Plane(), Region(u_range=(-1, 1), v_range=(-2, 2)), name="face")
    h = Solid("/flat", [face], closed=False).hull
    ph = h.posed(Transform())
    lo, hi = ph.lo, ph.hi
    np.testing.assert_allclose(lo, [-1, -2, 0], atol=1e-5)
    np.testing.assert_allclose(hi, [1, 2, 0], atol=1e-5)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=SEEDS, ka=st.sampled_from(KINDS), kb=st.sampled_from(KINDS))
def test_claimed_separation_is_real(seed, ka, kb):
    """Whenever two posed entity hulls claim separation, dense samples of the
    entities are indeed apart; posing the whole scene rigidly keeps the claim."""
    rng = np.random.default_rng(seed)
    a, b = make(ka, rng), make(kb, rng)
    pa, pb = rigid(rng, 1.0), rigid(rng, 1.0)
    ha, hb = a.hull.posed(pa), b.hull.posed(pb)
    pad = 1e-9
    sep = ha.separated(hb, pad)
    if sep:
        d, _ = cKDTree(samples(a, pa)).query(samples(b, pb))
        assert d.min() > pad
    T = rigid(rng)
    assert a.hull.posed(T @ pa).separated(b.hull.posed(T @ pb), pad) == sep


def test_tilted_tube_beside_a_block():
    """The case the hulls are for: a tube at 45 degrees 5 cm from a block's
    edge; the world boxes overlap, the hulls separate, the verdict is free
    with no exact work; moved into contact, the hulls no longer separate."""
    block = box_solid("/block", [1.0, 1.0, 1.0])
    turn = Transform.from_rotvec([0, 0, np.pi / 4]) @ Transform.from_rotvec([np.pi / 2, 0, 0])
    r = 0.1
    for gap, want_culled in [(0.05, True), (-0.01, False)]:
        # the tube's axis runs parallel to the block's vertical edge at (0.5, 0.5)
        off = 0.5 + (r + gap) / np.sqrt(2)
        tube = cylinder_solid("/tube", r, 2.0,
                              pose=Transform.from_translation([off, off, 0]) @ turn)
        (la, ha), (lb, hb) = block.bounds(), tube.bounds()
        assert np.all(ha >= lb) and np.all(hb >= la)        # the boxes overlap
        res = check_solids(block, tube)
        assert res.culled is want_culled
        assert res.colliding is (gap < 0)


@pytest.mark.parametrize("kind", KINDS)
def test_paired_extent_is_the_diagonal_of_extent(kind):
    """Surface.paired_extent (elementwise for the analytic surfaces) equals
    the diagonal of Surface.extent, bit for bit."""
    rng = np.random.default_rng(len(kind) + 7)
    e = make(kind, rng)
    u0, u1, v0, v1 = e.rect
    n = 100
    us = np.sort(rng.uniform(u0, u1, (n, 2)), axis=1)
    vs = np.sort(rng.uniform(v0, v1, (n, 2)), axis=1)
    rects, dirs = np.column_stack([us, vs]), rng.normal(size=(n, 3))
    lo, hi = e.surface.paired_extent(dirs, rects)
    elo, ehi = e.surface.extent(dirs, rects)
    k = np.arange(n)
    np.testing.assert_array_equal(lo, elo[k, k])
    np.testing.assert_array_equal(hi, ehi[k, k])


def test_compiled_entity_gaps_are_the_hulls_gaps():
    """The distance queries' batched entity-pair gaps (one compiled kernel
    over the solids' stacked hulls) are :meth:`PosedHull.gap` of each pair,
    for the bundled cell's solids at random poses (to rounding)."""
    from cadlink import load_scene, sample_path
    from cadlink.detector.hull_gaps import entity_gaps

    solids = [s.solid for s in load_scene(sample_path("robot_cell.usda")).solids]
    rng = np.random.default_rng(7)
    for a in solids[::2]:
        for b in solids:
            moved = b.posed(Transform(Rotation.random(random_state=rng).as_matrix(),
                                      rng.normal(size=3) * 0.3))
            got = entity_gaps(a, moved)
            want = np.array([[h.gap(k) for k in moved.entity_hulls()] for h in a.entity_hulls()])
            assert got.shape == want.shape
            np.testing.assert_allclose(got, want.reshape(got.shape), rtol=0, atol=1e-12)
