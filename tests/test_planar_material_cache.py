"""The planar closed forms' per-entity caches and hole prefilter (issue 18,
item 3): the same answers as the uncached, unfiltered definitions.

- ``strict_material`` tests each hole only on the points near its box: it
  must agree with the definition over every hole (``Entity.contains``) on
  points crowded about the holes' rims, in and out of the band;
- ``plane_pieces`` is built once per entity and holes and shared by posed
  copies: the same pieces as a fresh plate's, read-only;
- the closed forms using both decide a plate against cylinders and spheres
  as on a fresh plate (no cache), at random poses.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cadlink.detector.closed_forms.forms import plane_cylinder, plane_sphere
from cadlink.detector.closed_forms.planar_material import plane_pieces, strict_material
from cadlink.detector.core import Context, PosedEntity
from cadlink.entities import (
    Cylinder,
    Entity,
    Region,
    Sign,
    Sphere,
    Transform,
    circle_loop,
    plate_with_holes,
)

CTX = Context()
HOLES = ((0.3, 0.0, 0.2), (-0.5, 0.1, 0.15), (0.75, -0.3, 0.1))
FEW = settings(max_examples=12, deadline=None, derandomize=True)


def top(solid, pose: Transform | None = None) -> PosedEntity:
    """The plate's top face with its holes, at ``pose``."""
    s = solid if pose is None else solid.posed(pose)
    e = next(e for e in s.positives if e.name.endswith("zPlus"))
    return PosedEntity(e, s.pose, s.holes(e))


def plate():
    return plate_with_holes("plate", size=(2.0, 1.0), thickness=0.2, holes=HOLES)


def hole_uv(pe: PosedEntity) -> list[tuple[float, float, float]]:
    """The holes ``(x, y, r)`` in the face's (u, v) plane."""
    inv = pe.entity.frame.inverse()
    return [(*inv.apply([x, y, 0.1])[:2], r) for x, y, r in HOLES]


def strict_reference(pe: PosedEntity, uv: np.ndarray, band: float) -> np.ndarray:
    """The definition: inside the region's open band, in no hole's closed one."""
    ok = pe.entity.contains(uv, boundary="open", tol=band)
    for h in pe.holes:
        ok &= ~h.contains(uv, boundary="closed", tol=band)
    return ok


@FEW
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 1e-9, 1e-3, 0.05]))
def test_strict_material_agrees_with_its_definition_near_every_rim(seed, band):
    rng = np.random.default_rng(seed)
    pe = top(plate())
    assert len(pe.holes) == len(HOLES)
    # points at the rims (within a few bands), inside, outside, far away
    pts = []
    for cx, cy, r in hole_uv(pe):
        phi = rng.uniform(0, 2 * np.pi, 60)
        rho = r + rng.choice([-3, -1, -0.5, 0, 0.5, 1, 3], 60) * max(band, 1e-12) \
            + rng.normal(0, 0.02, 60) * (rng.uniform(size=60) < 0.3)
        pts.append(np.column_stack([cx + rho * np.cos(phi), cy + rho * np.sin(phi)]))
    pts.append(rng.uniform(-1.2, 1.2, (100, 2)))
    uv = np.concatenate(pts)
    got = strict_material(pe, uv, band)
    want = strict_reference(pe, uv, band)
    assert got.dtype == bool and np.array_equal(got, want)
    # and point by point (the prefilter must not depend on the batch)
    one = np.array([strict_material(pe, p[None], band)[0] for p in uv[::7]])
    assert np.array_equal(one, want[::7])
    # the combined indicator with the band (boundary points are material)
    closed = pe.entity.material(uv, pe.holes, tol=band).astype(bool)
    assert np.array_equal(strict_material(pe, uv, band) & closed, want)


def test_plane_pieces_are_built_once_and_shared_by_posed_copies():
    solid = plate()
    a = top(solid)
    b = top(solid, Transform.from_rotvec([0.1, 0.2, -0.3], [1.0, 2.0, 3.0]))
    P = plane_pieces(a)
    assert plane_pieces(b) is P                 # pose-free: one build
    fresh = plane_pieces(top(plate()))          # a new plate: its own build
    assert fresh is not P
    for name in ("sa", "sb", "ca", "cb", "cc", "cr", "cn"):
        x, y = getattr(P, name), getattr(fresh, name)
        assert np.array_equal(x, y)
        assert not x.flags.writeable
    assert len(P.ca) >= len(HOLES)              # every hole's rim is there
    # without its holes the same entity has other pieces (no arcs)
    bare = plane_pieces(PosedEntity(a.entity, a.pose, ()))
    assert bare is not P and len(bare.ca) == 0


def cylinder(r: float, v: tuple[float, float], pose: Transform) -> PosedEntity:
    return PosedEntity(Entity(Cylinder(r), Region(v_range=v), name="cyl"), pose)


def sphere(R: float, pose: Transform) -> PosedEntity:
    return PosedEntity(Entity(Sphere(R), name="ball"), pose)


def summary(res):
    if res is None:
        return None
    return res.colliding, res.touching, np.asarray(res.points).round(12).tolist()


@FEW
@given(st.integers(0, 2**32 - 1))
def test_closed_forms_with_cached_pieces_match_a_fresh_plate(seed):
    rng = np.random.default_rng(seed)
    solid = plate()
    pose = Transform.from_rotvec(rng.normal(0, 0.5, 3), rng.normal(0, 1, 3))
    cx, cy, r = HOLES[rng.integers(len(HOLES))]
    # a peg near a hole's rim, perpendicular to the plate (the flange case),
    # and a ball about the rim
    c = np.array([cx, cy, 0.1]) + np.append(rng.normal(0, 0.6 * r, 2), 0.0)
    peg = cylinder(float(rng.uniform(0.3, 1.2)) * r, (-0.2, 0.2),
                   pose @ Transform.from_translation(c))
    lift = np.array([0.0, 0.0, rng.uniform(-0.1, 0.1)])
    ball = sphere(float(rng.uniform(0.3, 1.2)) * r, pose @ Transform.from_translation(c + lift))
    for other, fn in ((peg, plane_cylinder), (ball, plane_sphere)):
        warm = top(solid, pose)
        first = summary(fn(warm, other, CTX))
        again = summary(fn(top(solid, pose), other, CTX))      # cached pieces
        fresh = summary(fn(top(plate(), pose), other, CTX))     # a new build
        assert first == again == fresh
        assert first is not None


@pytest.mark.parametrize("band", [1e-9, 1e-4])
def test_hole_prefilter_far_from_every_box(band):
    """Points far from every hole are classified without asking the holes:
    still material inside the outline, not outside it."""
    pe = top(plate())
    xy = np.array([[-0.9, -0.45, 0.1], [0.0, 0.4, 0.1], [1.5, 0.0, 0.1], [-0.9, 0.45, 0.1]])
    uv = pe.entity.frame.inverse().apply(xy)[:, :2]
    assert strict_material(pe, uv, band).tolist() == strict_reference(pe, uv, band).tolist()
    assert strict_material(pe, uv, band).tolist()[:3] == [True, True, False]


def test_strict_material_on_a_periodic_entity_asks_every_hole():
    """A hole in a cylinder wraps its parameters: no box filters it (the
    contact test calls ``strict_material`` on any entity kind)."""
    host = Entity(Cylinder(0.5), Region(v_range=(-1.0, 1.0)), name="tube")
    hole = Entity(region=Region(loops=[circle_loop(0.3, (0.1, 0.0))]), sign=Sign.NEGATIVE,
                  host=host, name="tubeHole")
    pe = PosedEntity(host, Transform(), (hole,))
    rng = np.random.default_rng(3)
    uv = np.column_stack([rng.uniform(-1.0, 7.5, 400), rng.uniform(-1.2, 1.2, 400)])
    uv[:50, 0] = 0.1 + 2 * np.pi + rng.uniform(-0.35, 0.35, 50)       # the hole, a turn on
    uv[:50, 1] = rng.uniform(-0.1, 0.1, 50)
    got = strict_material(pe, uv, 1e-6)
    assert np.array_equal(got, strict_reference(pe, uv, 1e-6))
    assert not got[:50][np.abs(uv[:50, 0] - 0.1 - 2 * np.pi) < 0.25].any()
