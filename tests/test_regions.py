"""Tests of entities.regions: loops, the winding-number indicator, regions.

The reference implementations here are deliberately independent of the
module: arcs are rebuilt from the brief's formulas (midpoint, then center),
sampled densely into polygons and classified by plain even-odd ray parity.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cadlink.entities import regions
from cadlink.entities.errors import GeometryError
from cadlink.entities.regions import (
    Loop,
    Region,
    boundary_distance,
    combined_indicator,
    from_sine,
    in_sector,
    sine_substitution,
    to_sine,
    winding_number,
)
from cadlink.entities.tolerance import TOL

METHODS = ("crossing", "angle")
SEEDS = st.integers(min_value=0, max_value=2**32 - 1)


# ---------------------------------------------------------------------------
# independent reference geometry
# ---------------------------------------------------------------------------
def arc_geometry(a, b, bulge):
    """(center, radius, midpoint, theta) of the arc a -> b from the brief."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    c = math.hypot(*d)
    theta = 4.0 * math.atan(bulge)
    radius = c * (1.0 + bulge**2) / (4.0 * abs(bulge))
    right = np.array([d[1], -d[0]]) / c
    mid = (a + b) / 2 + (bulge * c / 2) * right
    # the midpoint is the arc's farthest point from the chord, on its side
    center = mid - math.copysign(radius, bulge) * right
    return center, radius, mid, theta


def sample_arc(a, b, bulge, n):
    """n points of the arc from a (included) towards b (excluded)."""
    center, radius, _, theta = arc_geometry(a, b, bulge)
    phi0 = math.atan2(a[1] - center[1], a[0] - center[0])
    t = np.arange(n) / n
    phi = phi0 + t * theta
    return center + radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)


def fine_polygon(points, bulges, n_arc=2000):
    """Dense polygon of a bulge loop and its worst sampling sagitta."""
    points = np.asarray(points, float)
    out, sag = [], 0.0
    k = len(points)
    for i in range(k):
        a, b = points[i], points[(i + 1) % k]
        if bulges[i] == 0:
            out.append(a[None])
        else:
            out.append(sample_arc(a, b, bulges[i], n_arc))
            _, radius, _, theta = arc_geometry(a, b, bulges[i])
            sag = max(sag, radius * (1 - math.cos(abs(theta) / n_arc / 2)))
    return np.concatenate(out), sag


def parity(pts, poly):
    """Even-odd ray parity (PNPOLY) of a closed polygon, vectorized."""
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    out = np.zeros(len(pts), dtype=bool)
    step = max(1, 2_000_000 // len(poly))
    for i in range(0, len(pts), step):
        px, py = pts[i:i + step, 0:1], pts[i:i + step, 1:2]
        crosses = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = (x1 - x0) * (py - y0) / (y1 - y0) + x0
        out[i:i + step] = (np.count_nonzero(crosses & (px < xi), axis=1) % 2) == 1
    return out


def poly_distance(pts, poly):
    """Distance to a closed polygon's edges, vectorized."""
    ax, ay = poly[:, 0], poly[:, 1]
    dx, dy = np.roll(ax, -1) - ax, np.roll(ay, -1) - ay
    inv = 1.0 / (dx * dx + dy * dy)
    out = np.full(len(pts), np.inf)
    step = max(1, 2_000_000 // len(poly))
    for i in range(0, len(pts), step):
        rx, ry = pts[i:i + step, 0:1] - ax, pts[i:i + step, 1:2] - ay
        t = np.clip((rx * dx + ry * dy) * inv, 0, 1)
        out[i:i + step] = np.sqrt(np.min((rx - t * dx) ** 2 + (ry - t * dy) ** 2, axis=1))
    return out


def random_star(rng, center, r_lo, r_hi, k=None, bulge_p=0.5, bulge_max=0.5):
    """A random star-shaped (generally non-convex) loop with some arc edges."""
    k = int(rng.integers(3, 12)) if k is None else k
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    ang += np.arange(k) * 1e-3                  # keep vertices apart
    r = rng.uniform(r_lo, r_hi, k)
    pts = np.asarray(center) + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    bulges = np.where(rng.random(k) < bulge_p, rng.uniform(-bulge_max, bulge_max, k), 0.0)
    return pts, bulges


def circle(center, radius, ccw=True, phase=0.0, n=2):
    """A circle as n arcs of equal angle."""
    ang = phase + 2 * np.pi * np.arange(n) / n
    pts = np.asarray(center) + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    b = math.tan(2 * np.pi / n / 4)
    loop = Loop(pts, np.full(n, b))
    return loop if ccw else loop.reversed()


# ---------------------------------------------------------------------------
# arc geometry, area, bbox
# ---------------------------------------------------------------------------
def test_semicircle_example():
    # A=(1,0), B=(-1,0), b=1: the upper unit semicircle through (0, 1)
    loop = Loop([(1, 0), (-1, 0), (0, -3)], [1, 0, 0])
    e = loop.edge_arrays()
    np.testing.assert_allclose(e.center[0], [0, 0], atol=1e-15)
    assert e.radius[0] == pytest.approx(1.0)
    np.testing.assert_allclose(e.midpoint[0], [0, 1], atol=1e-15)
    assert e.is_arc.tolist() == [True, False, False]
    assert np.all(np.isnan(e.center[1:])) and np.all(e.radius[1:] == 0)
    np.testing.assert_allclose(e.midpoint[1], [-0.5, -1.5])
    center, radius, mid, theta = arc_geometry((1, 0), (-1, 0), 1.0)
    np.testing.assert_allclose([*center, radius, *mid, theta], [0, 0, 1, 0, 1, np.pi], atol=1e-15)
    # the upper half disc is inside, the lower semicircle's area is not
    w = winding_number([(0, 0.5), (0, -0.5), (0, 1.5)], loop)
    assert w.tolist() == [1, 1, 0]
    assert loop.area == pytest.approx(np.pi / 2 + 3)
    assert loop.bbox == pytest.approx((-1, 1, -3, 1))


@given(SEEDS)
@settings(max_examples=40, deadline=None)
def test_arc_arrays_match_reference(seed):
    rng = np.random.default_rng(seed)
    pts, _ = random_star(rng, rng.uniform(-5, 5, 2), 0.5, 2.0)
    bulges = rng.uniform(-3, 3, len(pts))
    bulges[np.abs(bulges) < 0.05] = 0.5
    e = Loop(pts, bulges).edge_arrays()
    for i in range(len(pts)):
        center, radius, mid, theta = arc_geometry(e.a[i], e.b[i], e.bulge[i])
        np.testing.assert_allclose(e.center[i], center, rtol=1e-9, atol=1e-9)
        assert e.radius[i] == pytest.approx(radius, rel=1e-12)
        np.testing.assert_allclose(e.midpoint[i], mid, rtol=1e-12, atol=1e-12)
        for p in (e.a[i], e.b[i], mid):
            assert math.hypot(*(p - e.center[i])) == pytest.approx(radius, rel=1e-9)
        # the arc sweeps theta counter-clockwise (if > 0) from a to b
        va, vb = e.a[i] - e.center[i], e.b[i] - e.center[i]
        sweep = math.atan2(va[0] * vb[1] - va[1] * vb[0], va @ vb)
        assert (sweep - theta) % (2 * np.pi) == pytest.approx(0, abs=1e-7) or \
            (sweep - theta) % (2 * np.pi) == pytest.approx(2 * np.pi, abs=1e-7)


def test_disc_area_and_bbox():
    disc = Loop([(1, 0), (-1, 0)], [1, 1])
    assert disc.area == pytest.approx(np.pi, rel=1e-15)
    assert disc.bbox == pytest.approx((-1, 1, -1, 1))
    for n in (2, 3, 4, 7):
        for phase in (0.0, 0.3, 1.1):
            c = circle((2.0, -3.0), 0.5, phase=phase, n=n)
            assert c.area == pytest.approx(np.pi * 0.25, rel=1e-13)
            np.testing.assert_allclose(c.bbox, (1.5, 2.5, -3.5, -2.5), rtol=0, atol=1e-14)
            r = c.reversed()
            assert r.area == pytest.approx(-np.pi * 0.25, rel=1e-13)
            np.testing.assert_allclose(r.bbox, c.bbox, atol=1e-14)


def test_square_with_bulged_edge():
    for b in (0.1, 0.5, 1.0, 2.0):
        # edge (1,0) -> (1,1) bulged to its right, i.e. outward (+u)
        sq = Loop([(0, 0), (1, 0), (1, 1), (0, 1)], [0, b, 0, 0])
        _, radius, mid, theta = arc_geometry((1, 0), (1, 1), b)
        segment = radius**2 / 2 * (theta - math.sin(theta))
        assert sq.area == pytest.approx(1 + segment, rel=1e-14)
        assert sq.reversed().area == pytest.approx(-(1 + segment), rel=1e-14)
        assert mid[0] == pytest.approx(1 + b / 2)
        # the chord is vertical, so the arc's midpoint is its +u extreme; past a
        # half turn the arc also reaches the circle's v extremes
        center, radius, _, _ = arc_geometry((1, 0), (1, 1), b)
        v_lo, v_hi = (0.0, 1.0) if b <= 1 else (center[1] - radius, center[1] + radius)
        np.testing.assert_allclose(sq.bbox, (0, 1 + b / 2, v_lo, v_hi), atol=1e-14)
        # bulged inward: the segment is cut away
        inward = Loop([(0, 0), (1, 0), (1, 1), (0, 1)], [0, -0.3, 0, 0])
        _, radius, _, theta = arc_geometry((1, 0), (1, 1), 0.3)
        assert inward.area == pytest.approx(1 - radius**2 / 2 * (theta - math.sin(theta)))
        assert inward.bbox == pytest.approx((0, 1, 0, 1))


def test_flat_arc_area_and_bbox_stable():
    # tiny bulge: the center is far away; area and box must not lose digits
    b = 1e-7
    sq = Loop([(0, 0), (1, 0), (1, 1), (0, 1)], [0, b, 0, 0])
    # segment area ~ (2/3) chord * sagitta
    assert sq.area - 1 == pytest.approx(2 / 3 * b / 2, rel=1e-6)
    assert sq.bbox[1] == pytest.approx(1 + b / 2, rel=0, abs=1e-15)


@given(SEEDS)
@settings(max_examples=30, deadline=None)
def test_area_and_bbox_against_dense_polygon(seed):
    rng = np.random.default_rng(seed)
    pts, bulges = random_star(rng, rng.uniform(-3, 3, 2), 0.3, 1.5, bulge_max=1.5)
    loop = Loop(pts, bulges)
    poly, sag = fine_polygon(pts, bulges, 4000)
    x, y = poly[:, 0], poly[:, 1]
    shoelace = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert loop.area == pytest.approx(shoelace, abs=1e-5)
    box = np.array(loop.bbox)
    dense = np.array([x.min(), x.max(), y.min(), y.max()])
    # the dense polygon lies in the exact box and reaches it within the sagitta
    assert np.all(dense[[0, 2]] >= box[[0, 2]] - 1e-12)
    assert np.all(dense[[1, 3]] <= box[[1, 3]] + 1e-12)
    np.testing.assert_allclose(dense, box, atol=sag + 1e-6)
    assert loop.reversed().area == pytest.approx(-loop.area, rel=1e-12)
    np.testing.assert_allclose(loop.reversed().bbox, box, atol=1e-12)


def test_reversed_and_rolled_geometry():
    pts = [(0, 0), (2, 0), (2, 1), (0, 1)]
    loop = Loop(pts, [0.2, -0.4, 0.0, 0.7])
    r = loop.reversed()
    np.testing.assert_array_equal(r.points, np.asarray(pts, float)[::-1])
    # reversed edge j is the old edge k-2-j traversed backwards
    np.testing.assert_array_equal(r.bulges, [-0.0, 0.4, -0.2, -0.7])
    assert r.reversed() == loop
    # the same curve: every sample of one lies on the other
    a = loop.polyline(0.01)
    b = r.polyline(0.01)
    assert len(a) == len(b)
    assert poly_distance(a, b).max() < 1e-4
    rolled = loop.rolled(1)
    np.testing.assert_array_equal(rolled.points[0], pts[1])
    np.testing.assert_array_equal(rolled.bulges, [-0.4, 0.0, 0.7, 0.2])
    assert rolled.area == pytest.approx(loop.area)
    assert loop.rolled(5) == rolled and loop.rolled(-3) == rolled
    with pytest.raises(AttributeError):
        loop.points = pts
    with pytest.raises(ValueError):
        loop.points[0, 0] = 1.0
    with pytest.raises(ValueError):
        loop.bulges[0] = 1.0


def test_polyline_limits():
    loop = Loop([(0, 0), (4, 0), (4, 1), (0, 1)], [0.0, 1.0, 0.0, -0.3])
    e = loop.edge_arrays()
    for max_angle, max_length in ((0.1, None), (0.5, 0.3), (2.0, 0.05)):
        pl = loop.polyline(max_angle, max_length)
        # every vertex appears, exactly and in order
        idx = [int(np.flatnonzero(np.all(pl == v, axis=1))[0]) for v in loop.points]
        assert idx == sorted(idx) and idx[0] == 0
        seg = np.roll(pl, -1, axis=0) - pl
        length = np.hypot(seg[:, 0], seg[:, 1])
        if max_length is not None:
            assert length.max() <= max_length * (1 + 1e-12)
        for j in (1, 3):   # the arcs
            start = idx[j]
            stop = idx[(j + 1) % 4] if j < 3 else len(pl)
            piece = np.concatenate([pl[start:stop], [loop.points[(j + 1) % 4]]])
            r = np.hypot(*(piece - e.center[j]).T)
            np.testing.assert_allclose(r, e.radius[j], rtol=1e-12)
            v = piece - e.center[j]
            ang = np.arctan2(v[:-1, 0] * v[1:, 1] - v[:-1, 1] * v[1:, 0],
                             np.sum(v[:-1] * v[1:], axis=1))
            assert np.abs(ang).max() <= max_angle * (1 + 1e-9)
            assert np.sum(ang) == pytest.approx(4 * math.atan(loop.bulges[j]))
    with pytest.raises(GeometryError):
        loop.polyline(0)
    with pytest.raises(GeometryError):
        loop.polyline(0.1, -1)


# ---------------------------------------------------------------------------
# the indicator against brute force
# ---------------------------------------------------------------------------
def _query_points(rng, loops_data, n=800):
    allp = np.concatenate([p for p, _ in loops_data])
    lo, hi = allp.min(axis=0) - 0.3, allp.max(axis=0) + 0.3
    pts = [rng.uniform(lo, hi, (n, 2))]
    for p, b in loops_data:
        k = len(p)
        for i in range(k):
            a, c = p[i], p[(i + 1) % k]
            # points on the chord line (not on the boundary unless near it)
            t = rng.uniform(0, 1, 4)
            pts.append(a + t[:, None] * (c - a))
            pts.append(((a + c) / 2)[None])
            # on the horizontal through a vertex: the half-open rule's case
            pts.append(np.stack([rng.uniform(lo[0], hi[0], 4), np.full(4, a[1])], axis=1))
            if b[i] != 0:
                pts.append(arc_geometry(a, c, b[i])[0][None])
        poly, _ = fine_polygon(p, b, 12)
        # close to the boundary, on both sides
        off = rng.normal(0, 1e-3, poly.shape)
        pts.append(poly + off)
    return np.concatenate(pts)


@given(SEEDS)
@settings(max_examples=12, deadline=None)
def test_indicator_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    center = rng.uniform(-2, 2, 2)
    outer = random_star(rng, center, 0.6, 1.0)
    hole = random_star(rng, center + rng.uniform(-0.05, 0.05, 2), 0.1, 0.35)
    data = [outer, hole]
    loops = [Loop(p, b) for p, b in data]
    if rng.random() < 0.5:
        loops[1] = loops[1].reversed()
    pts = _query_points(rng, data)
    brute = np.zeros(len(pts), dtype=bool)
    dist = np.full(len(pts), np.inf)
    sag = 0.0
    for p, b in data:
        poly, s = fine_polygon(p, b)
        sag = max(sag, s)
        brute ^= parity(pts, poly)
        dist = np.minimum(dist, poly_distance(pts, poly))
    band = max(1e-6, 10 * sag)          # well beyond the sampling sagitta
    keep = dist > band
    assert keep.sum() > 700
    region = Region(loops=loops)
    w = {m: winding_number(pts, loops, m) for m in METHODS}
    np.testing.assert_array_equal(w["crossing"][keep], w["angle"][keep])
    np.testing.assert_array_equal((w["crossing"][keep] % 2 == 1), brute[keep])
    np.testing.assert_array_equal(region.winding(pts)[keep], w["crossing"][keep])
    for boundary in ("closed", "open"):
        np.testing.assert_array_equal(region.contains(pts, boundary)[keep], brute[keep])
    # the exact distance is within the sampling sagitta of the polygon's
    d = boundary_distance(pts, loops)
    np.testing.assert_allclose(d, dist, rtol=0, atol=sag + 1e-12)
    np.testing.assert_allclose(region.boundary_distance(pts), d)


@given(SEEDS)
@settings(max_examples=8, deadline=None)
def test_large_bulges_against_brute_force(seed):
    # arcs beyond a half turn (|b| > 1) and self-intersecting loops: parity
    rng = np.random.default_rng(seed)
    p, b = random_star(rng, (0, 0), 0.5, 1.0, k=int(rng.integers(2, 6)), bulge_p=1.0,
                       bulge_max=3.0)
    loop = Loop(p, b)
    pts = _query_points(rng, [(p, b)], 800)
    poly, sag = fine_polygon(p, b, 2000)
    keep = poly_distance(pts, poly) > max(1e-6, 10 * sag)
    w = {m: winding_number(pts, loop, m) for m in METHODS}
    np.testing.assert_array_equal(w["crossing"][keep], w["angle"][keep])
    np.testing.assert_array_equal(w["crossing"][keep] % 2 == 1, parity(pts, poly)[keep])


def test_center_on_both_chords():
    # the center of a disc of two semicircles lies on both chords: the
    # crossing count and the segment test must break the tie the same way
    rng = np.random.default_rng(7)
    for _ in range(200):
        c = rng.uniform(-10, 10, 2)
        r = rng.uniform(0.1, 5)
        phase = rng.uniform(0, 2 * np.pi)
        for n in (2, 4):
            for ccw in (True, False):
                loop = circle(c, r, ccw, phase, n)
                expect = 1 if ccw else -1
                for m in METHODS:
                    assert winding_number(c, loop, m) == expect
                    mids = loop.edge_arrays().a + loop.edge_arrays().b
                    assert np.all(winding_number(mids / 2, loop, m) == expect)
    # horizontal and vertical chords, exactly
    for pts in ([(1, 0), (-1, 0)], [(0, 1), (0, -1)], [(-1, 0), (1, 0)], [(0, -1), (0, 1)]):
        for b in (1.0, -1.0):
            loop = Loop(pts, [b, b])
            for m in METHODS:
                assert winding_number([(0, 0)], loop, m).tolist() == [int(b)]


@pytest.mark.parametrize("quarter", [0, 1, 2, 3])
@pytest.mark.parametrize("bulge", [1.0, 0.4, 2.5])
@pytest.mark.parametrize("flip", [False, True])
def test_point_on_interior_chord(quarter, bulge, flip):
    # a "tombstone": a square with a semicircle-like cap whose chord (the
    # square's top edge, not drawn) is interior; points exactly on the chord,
    # whose horizontal ray runs through a vertex, are inside
    pts = np.array([(1, 0), (-1, 0), (-1, -1), (1, -1)], float)
    chord = np.stack([np.linspace(-0.9, 0.9, 7), np.zeros(7)], axis=1)
    if flip:                                  # mirror: the cap goes the other way
        pts, chord = pts * [1, -1], chord * [1, -1]
    rot = np.array([[0, -1], [1, 0]], float)  # exact quarter turns
    for _ in range(quarter):
        pts, chord = pts @ rot.T, chord @ rot.T
    loop = Loop(pts, [-bulge if flip else bulge, 0, 0, 0])
    for lp in (loop, loop.reversed(), loop.rolled(2)):
        expect = 1 if lp.area > 0 else -1
        for m in METHODS:
            assert winding_number(chord, lp, m).tolist() == [expect] * 7
        assert Region(loops=[lp]).contains(chord, "open").all()


def test_chunking_does_not_change_results(monkeypatch):
    rng = np.random.default_rng(3)
    data = [random_star(rng, (0, 0), 0.6, 1.0, k=40), random_star(rng, (0, 0), 0.1, 0.3)]
    loops = [Loop(p, b) for p, b in data]
    pts = rng.uniform(-1.1, 1.1, (3000, 2))
    region = Region(loops=loops)
    ref = {m: winding_number(pts, loops, m) for m in METHODS}
    ref_d = boundary_distance(pts, loops)
    ref_c = region.contains(pts)
    monkeypatch.setattr(regions, "CHUNK_ELEMENTS", 50)
    monkeypatch.setattr(regions, "_MIN_CHUNK_POINTS", 7)
    for m in METHODS:
        np.testing.assert_array_equal(winding_number(pts, loops, m), ref[m])
    np.testing.assert_array_equal(boundary_distance(pts, loops), ref_d)
    np.testing.assert_array_equal(Region(loops=loops).contains(pts), ref_c)


def test_shapes_and_trivial_cases():
    disc = circle((0, 0), 1)
    assert winding_number(np.zeros((3, 4, 2)), disc).shape == (3, 4)
    assert winding_number(np.zeros((0, 2)), disc).shape == (0,)
    assert winding_number([0.0, 0.0], disc).shape == ()
    assert winding_number([(5, 5)], []).tolist() == [0]
    assert boundary_distance([(5, 5)], []).tolist() == [np.inf]
    assert winding_number([(0, 0)], [disc, disc, disc.reversed(), disc]).tolist() == [2]
    everything = Region()
    assert everything.contains([(1e9, -1e9), (0, 0)]).all()
    assert everything.bbox() == (-np.inf, np.inf, -np.inf, np.inf)
    with pytest.raises(GeometryError) as exc:
        winding_number([(0, 0)], disc, method="ray")
    assert exc.value.parameter == "method"
    with pytest.raises(GeometryError) as exc:
        winding_number([(np.nan, 0)], disc)
    assert exc.value.parameter == "points"
    with pytest.raises(GeometryError) as exc:
        winding_number([(0, 0, 0)], disc)
    assert exc.value.parameter == "points"
    with pytest.raises(GeometryError) as exc:
        winding_number([(0, 0)], [disc, "square"])
    assert exc.value.parameter == "loops"


def test_million_points_match_the_exact_area():
    """10^6 points against a 100-edge loop (the benchmark's size): the inside
    fraction is the loop's exact area over the square's, to Monte Carlo
    accuracy. Timings belong in benchmarks/bench_entities.py."""
    rng = np.random.default_rng(0)
    p, b = random_star(rng, (0, 0), 0.5, 1.0, k=100, bulge_p=0.3, bulge_max=0.3)
    loop = Loop(p, b)
    n = 10**6
    pts = rng.uniform(-1.5, 1.5, (n, 2))
    frac = np.mean(winding_number(pts, loop) % 2 == 1)
    expect = abs(loop.area) / 9.0
    assert abs(frac - expect) < 5 * np.sqrt(expect * (1 - expect) / n)


# ---------------------------------------------------------------------------
# invariances and multiply connected regions
# ---------------------------------------------------------------------------
@given(SEEDS)
@settings(max_examples=25, deadline=None)
def test_orientation_and_start_invariance(seed):
    rng = np.random.default_rng(seed)
    p, b = random_star(rng, (0, 0), 0.5, 1.0)
    loop = Loop(p, b)
    pts = rng.uniform(-1.2, 1.2, (800, 2))
    far = boundary_distance(pts, loop) > 1e-6
    pts = pts[far]
    for m in METHODS:
        w = winding_number(pts, loop, m)
        np.testing.assert_array_equal(winding_number(pts, loop.reversed(), m), -w)
        for k in range(len(p)):
            np.testing.assert_array_equal(winding_number(pts, loop.rolled(k), m), w)
            np.testing.assert_array_equal(
                winding_number(pts, loop.rolled(k).reversed(), m), -w)
    inside = Region(loops=[loop]).contains(pts)
    np.testing.assert_array_equal(Region(loops=[loop.reversed()]).contains(pts), inside)
    np.testing.assert_array_equal(Region(loops=[loop.rolled(2)]).contains(pts), inside)
    np.testing.assert_allclose(boundary_distance(pts, loop.reversed().rolled(1)),
                               boundary_distance(pts, loop), rtol=1e-12, atol=1e-15)


def test_annulus_and_nested_loops():
    rng = np.random.default_rng(11)
    pts = rng.uniform(-3, 3, (4000, 2))
    r = np.hypot(pts[:, 0], pts[:, 1])
    pts, r = pts[(np.abs(r - 1) > 1e-6) & (np.abs(r - 2) > 1e-6)], r[
        (np.abs(r - 1) > 1e-6) & (np.abs(r - 2) > 1e-6)]
    for inner_ccw in (True, False):
        outer, inner = circle((0, 0), 2), circle((0, 0), 1, inner_ccw, phase=0.4, n=3)
        annulus = Region(loops=[outer, inner])
        expect = (r > 1) & (r < 2)
        np.testing.assert_array_equal(annulus.contains(pts), expect)
        w = annulus.winding(pts)
        np.testing.assert_array_equal(w[r > 2], 0)
        np.testing.assert_array_equal(w[(r > 1) & (r < 2)], 1)
        np.testing.assert_array_equal(w[r < 1], 2 if inner_ccw else 0)
    # three nested squares: even-odd makes the innermost an island
    sq = [Loop(s * np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], float)) for s in (3, 2, 1)]
    sq[1] = sq[1].reversed()
    region = Region(loops=sq)
    q = np.array([(0, 0), (1.5, 0), (2.5, 0), (0, 2.9), (3.5, 0)])
    assert region.contains(q).tolist() == [True, False, True, True, False]
    assert region.winding(q).tolist() == [1, 0, 1, 1, 0]


# ---------------------------------------------------------------------------
# boundary classification
# ---------------------------------------------------------------------------
def _check_band(region, on, inside, outside, tol=TOL.param):
    assert region.contains(on, "closed", tol).all()
    assert not region.contains(on, "open", tol).any()
    assert region.contains(inside, "closed", tol).all()
    assert region.contains(inside, "open", tol).all()
    assert not region.contains(outside, "closed", tol).any()
    assert not region.contains(outside, "open", tol).any()


def test_boundary_band_on_edges_arcs_vertices():
    tol = TOL.param
    b = 0.5
    loop = Loop([(0, 0), (2, 0), (2, 2), (0, 2)], [0, b, 0, 0])   # right edge bulges out
    region = Region(loops=[loop])
    center, radius, _, theta = arc_geometry((2, 0), (2, 2), b)
    phi0 = math.atan2(0 - center[1], 2 - center[0])
    phi = phi0 + theta * np.array([0.1, 0.25, 0.5, 0.77, 0.9])
    dirs = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    on = np.concatenate([
        [(1, 0), (0.3, 2), (0, 1.7), (1e-3, 0)],                 # straight edges
        [(0, 0), (2, 0), (2, 2), (0, 2)],                        # vertices
        center + radius * dirs,                                  # on the arc
        [(1, 0.5 * tol), (1, -0.5 * tol)],                       # within the band
    ])
    inside = np.concatenate([
        [(1, 10 * tol), (0.3, 2 - 10 * tol), (10 * tol, 1.7)],
        [(10 * tol, 10 * tol), (2 - 10 * tol, 10 * tol)],
        center + (radius - 10 * tol) * dirs,
        [(2.0, 1.0)],                                            # on the arc's chord
    ])
    outside = np.concatenate([
        [(1, -10 * tol), (0.3, 2 + 10 * tol), (-10 * tol, 1.7)],
        [(-10 * tol, -10 * tol), (2 + 10 * tol, -10 * tol)],
        center + (radius + 10 * tol) * dirs,
    ])
    _check_band(region, on, inside, outside)
    assert boundary_distance(on, loop).max() <= tol
    np.testing.assert_allclose(boundary_distance(inside[:-1], loop), 10 * tol, rtol=1e-5)
    # a wider band moves the "just inside" points onto the boundary
    assert not region.contains(inside[:-1], "open", tol=100 * tol).any()
    assert region.contains(outside, "closed", tol=100 * tol).all()


def test_boundary_band_on_ranges_and_intersection():
    tol = TOL.param
    box = Region(u_range=(0, 1), v_range=(0, 1))
    on = [(0, 0.5), (1, 0.2), (0.5, 0), (0.5, 1), (0, 0), (1, 1), (1 + 0.5 * tol, 0.5),
          (0.5 * tol, 0.5), (0.5, 1 - 0.5 * tol)]
    inside = [(10 * tol, 0.5), (0.5, 1 - 10 * tol), (0.5, 0.5)]
    outside = [(-10 * tol, 0.5), (0.5, 1 + 10 * tol), (1 + 10 * tol, 1 + 10 * tol), (3, 3)]
    _check_band(box, on, inside, outside)
    np.testing.assert_allclose(box.boundary_distance([(0.5, 0.5), (2, 0.5), (2, 2)]),
                               [0.5, 1, math.sqrt(2)])
    # one range only: a vertical strip
    strip = Region(u_range=(0, 1))
    assert strip.contains([(0.5, 1e9), (1.5, 0)]).tolist() == [True, False]
    assert strip.bbox() == (0, 1, -np.inf, np.inf)
    assert strip.boundary_distance([(0.25, 7)]).tolist() == [0.25]
    # ranges and loops: the disc of radius 0.5 about (1, 0) cut by u <= 1
    region = Region(u_range=(0, 1), loops=[circle((1, 0), 0.5)])
    assert region.bbox() == pytest.approx((0.5, 1, -0.5, 0.5))
    on = [(1, 0), (1, 0.3), (0.5, 0), (1 - 0.3, 0.4)]
    inside = [(1 - 10 * tol, 0), (0.8, 0.1)]
    outside = [(1 + 10 * tol, 0), (1.2, 0), (1, 3), (1, -0.5 - 10 * tol), (0.3, 0)]
    _check_band(region, on, inside, outside)
    # near a range line but far from every loop: not in the region at all
    assert not region.contains([(1, 2)], "closed").any()
    disjoint = Region(u_range=(5, 6), loops=[circle((0, 0), 1)])
    u0, u1, _, _ = disjoint.bbox()
    assert u0 > u1


# ---------------------------------------------------------------------------
# sector, combination, substitution
# ---------------------------------------------------------------------------
def test_sector_examples():
    c, p1, p5 = (0, 0), (1, 0), (0, 1)
    s = [(0.5, 0.5), (-0.5, 0.5), (0.5, -0.1), (2, 2), (0.1, 0.0), (0, 0)]
    assert in_sector(s, c, p1, p5).tolist() == [True, False, False, False, False, False]
    # only the direction of p5 matters; the radius is |p1 - c|
    assert in_sector(s, c, p1, (0, 7)).tolist() == in_sector(s, c, p1, p5).tolist()
    # beyond a half turn
    assert in_sector([(-0.5, -0.1), (0.5, -0.1)], c, p1, (0, -1)).tolist() == [True, False]
    with pytest.raises(GeometryError) as exc:
        in_sector(s, c, c, p5)
    assert exc.value.parameter == "p1"


@given(SEEDS)
@settings(max_examples=30, deadline=None)
def test_sector_against_winding(seed):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-3, 3, 2)
    radius = rng.uniform(0.2, 2)
    alpha = rng.uniform(-np.pi, np.pi)
    beta2 = rng.uniform(0.2, 2 * np.pi - 0.2)
    p1 = c + radius * np.array([np.cos(alpha), np.sin(alpha)])
    p5 = c + radius * np.array([np.cos(alpha + beta2), np.sin(alpha + beta2)])
    boundary = Loop([c, p1, p5], [0, math.tan(beta2 / 4), 0])
    assert boundary.area == pytest.approx(0.5 * beta2 * radius**2, rel=1e-12)
    pts = c + rng.uniform(-1.2 * radius, 1.2 * radius, (1500, 2))
    v = pts - c

    def off_ray(p):
        d = (p - c) / radius
        along = v @ d
        return (np.abs(v[:, 0] * d[1] - v[:, 1] * d[0]) > 1e-7) | (along < 0)

    keep = (np.abs(np.hypot(v[:, 0], v[:, 1]) - radius) > 1e-7) & off_ray(p1) & off_ray(p5)
    pts = pts[keep]
    inside = in_sector(pts, c, p1, p5)
    for m in METHODS:
        w = winding_number(pts, boundary, m)
        assert set(np.unique(w)) <= {0, 1}
        np.testing.assert_array_equal(inside, w == 1)
    assert inside.any() and not inside.all()


def test_combined_indicator_truth_table():
    z1 = np.array([0, 0, 1, 1])
    z2 = np.array([0, 1, 0, 1])
    assert combined_indicator([z1], [z2]).tolist() == [0, 0, 1, 0]
    assert combined_indicator([z1.astype(bool)], [z2.astype(bool)]).tolist() == [0, 0, 1, 0]
    assert combined_indicator([z1, z2]).tolist() == [0, 0, 0, 1]
    assert combined_indicator([], [z1]).tolist() == [1, 1, 0, 0]
    assert combined_indicator(np.stack([z1, z2])).tolist() == [0, 0, 0, 1]
    assert combined_indicator(z1).tolist() == [0, 0, 1, 1]
    # all 8 combinations of two positive and one negative entities
    grid = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1)
    pi = combined_indicator([grid[0], grid[1]], [grid[2]])
    assert pi.dtype.kind == "i"
    np.testing.assert_array_equal(pi, grid[0] * grid[1] * (1 - grid[2]))
    with pytest.raises(GeometryError):
        combined_indicator([np.array([0, 2])])
    with pytest.raises(GeometryError):
        combined_indicator([], [])
    with pytest.raises(GeometryError):
        combined_indicator([z1], [np.array([1, 0, 1])])


def test_sine_substitution_round_trip():
    assert sine_substitution(1.0, 5.0) == (3.0, 2.0)
    lam = np.linspace(-np.pi / 2, np.pi / 2, 101)
    np.testing.assert_allclose(to_sine(from_sine(lam, -2, 7), -2, 7), lam, atol=1e-7)
    u = np.linspace(-2, 7, 101)
    np.testing.assert_allclose(from_sine(to_sine(u, -2, 7), -2, 7), u, atol=1e-12)
    assert from_sine(np.pi / 2, 1, 5) == pytest.approx(5)
    assert from_sine(-np.pi / 2, 1, 5) == pytest.approx(1)
    assert to_sine([10, -10], 1, 5).tolist() == [np.pi / 2, -np.pi / 2]
    lo, hi = np.array([0.0, 1.0]), np.array([1.0, 3.0])
    a, b = sine_substitution(lo, hi)
    np.testing.assert_allclose(a, [0.5, 2.0])
    np.testing.assert_allclose(b, [0.5, 1.0])
    np.testing.assert_allclose(from_sine(to_sine([0.25, 2.5], lo, hi), lo, hi), [0.25, 2.5])
    for bad in ((1, 1), (2, 1), (0, np.inf), (np.nan, 1)):
        with pytest.raises(GeometryError):
            sine_substitution(*bad)


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("points", "bulges", "parameter"),
    [
        ([(0, 0), (1, 0)], None, "loops:points"),                  # 2 vertices, straight
        ([(0, 0)], [1.0], "loops:points"),                          # 1 vertex, even an arc
        ([], None, "loops:points"),
        ([(0, 0), (1, 0), (2, 0)], None, "loops:points"),           # collinear: zero area
        ([(0, 0), (1, 0)], [0.5, -0.5], "loops:points"),           # there and back
        ([(0, 0), (1, 0), (1, 0), (0, 1)], None, "loops:points"),  # duplicate vertex
        ([(0, 0), (1, 0), (0, 1), (0, 0)], None, "loops:points"),  # closing duplicate
        ([(0, 0), (1, np.nan), (0, 1)], None, "loops:points"),
        ([(0, 0), (1, np.inf), (0, 1)], None, "loops:points"),
        ([(0, 0, 0), (1, 0, 0), (0, 1, 0)], None, "loops:points"),
        ([(0, 0), (1, 0), (0, 1)], [0, 0], "loops:bulges"),       # wrong count
        ([(0, 0), (1, 0), (0, 1)], [0, 0, 0, 0], "loops:bulges"),
        ([(0, 0), (1, 0), (0, 1)], [0, np.nan, 0], "loops:bulges"),
        ([(0, 0), (1, 0), (0, 1)], [[0, 0, 0]], "loops:bulges"),
        ("abc", None, "loops:points"),
    ],
)
def test_loop_validation(points, bulges, parameter):
    with pytest.raises(GeometryError) as exc:
        Loop(points, bulges)
    assert exc.value.parameter == parameter


def test_valid_degenerate_looking_loops():
    # a circle as two bulge-1 semicircles (DXF style), and a D shape
    assert Loop([(1, 0), (-1, 0)], [1, 1]).area == pytest.approx(np.pi)
    assert Loop([(1, 0), (-1, 0)], [1, 0]).area == pytest.approx(np.pi / 2)
    # a bulge below TOL.zero is a straight edge
    assert Loop([(0, 0), (1, 0), (0, 1)], [1e-15, 0, 0]).bulges[0] == 0


@pytest.mark.parametrize(
    ("kwargs", "parameter"),
    [
        ({"u_range": (1, 0)}, "uRange"),                  # inverted
        ({"v_range": (2, 1)}, "vRange"),
        ({"u_range": (1, 1)}, "uRange"),                  # empty
        ({"v_range": (0.5, 0.5)}, "vRange"),
        ({"u_range": (0, np.inf)}, "uRange"),             # non-finite
        ({"v_range": (np.nan, 1)}, "vRange"),
        ({"u_range": (0, 1, 2)}, "uRange"),
        ({"v_range": "ab"}, "vRange"),
        ({"loops": ["not a loop"]}, "loops"),
        ({"loops": 3}, "loops"),
    ],
)
def test_region_validation(kwargs, parameter):
    with pytest.raises(GeometryError) as exc:
        Region(**kwargs)
    assert exc.value.parameter == parameter


def test_from_arrays():
    sq = [(0, 0), (4, 0), (4, 4), (0, 4)]
    hole = [(1, 1), (3, 1), (3, 3)]
    region = Region.from_arrays(sq + hole, [4, 3], [0, 0.2, 0, 0, 0, 0, 0],
                                u_range=(-1, 3.5))
    assert len(region.loops) == 2 and region.has_loops
    assert region.loops[0].bulges[1] == 0.2
    assert region.u_range == (-1, 3.5) and region.v_range is None
    assert region.contains([(0.5, 0.5), (2.5, 1.5), (3.8, 2), (2, 2.5)]).tolist() == [
        True, False, False, True]
    assert Region.from_arrays(np.zeros((0, 2)), []).has_loops is False
    assert Region.from_arrays(sq, np.array([4.0])).loops[0] == Loop(sq)
    assert not Region(u_range=(0, 1)).has_loops


@pytest.mark.parametrize(
    ("points", "counts", "bulges", "parameter"),
    [
        (7, [4, 3], None, "loops:counts"),
        (7, [4, 2], None, "loops:counts"),          # sums to 6
        (7, [4, 4], None, "loops:counts"),          # sums to 8
        (7, [4, 0, 3], None, "loops:counts"),
        (7, [5, -1, 3], None, "loops:counts"),
        (7, [3.5, 3.5], None, "loops:counts"),
        (7, [[4, 3]], None, "loops:counts"),
        (7, ["4", "3"], None, "loops:counts"),
        (7, [True, True], None, "loops:counts"),
        (7, [4, 3], [0] * 6, "loops:bulges"),
        (7, [4, 3], [[0] * 7], "loops:bulges"),
        (7, [4, 3], [0, 0, 0, 0, np.nan, 0, 0], "loops:bulges"),
        (7, [4, 1, 2], None, "loops:points"),       # a 1-vertex loop
        (7, [5, 2], None, "loops:points"),          # a 2-vertex straight loop
        ("nan", [4, 3], None, "loops:points"),
        ("shape", [4, 3], None, "loops:points"),
    ],
)
def test_from_arrays_validation(points, counts, bulges, parameter):
    pts = np.array([(0, 0), (4, 0), (4, 4), (0, 4), (1, 1), (3, 1), (3, 3)], float)
    if points == "nan":
        pts[2, 0] = np.nan
    elif points == "shape":
        pts = np.zeros((7, 3))
    if counts == [4, 3] and points == 7 and bulges is None:
        counts = np.array([4, 3])
        Region.from_arrays(pts, counts)                     # the valid baseline
        pts = np.delete(pts, 0, axis=0)                     # 6 points
        counts = [4, 3]
    with pytest.raises(GeometryError) as exc:
        Region.from_arrays(pts, counts, bulges)
    assert exc.value.parameter == parameter


def test_from_arrays_names_the_loop():
    with pytest.raises(GeometryError, match="loop 1") as exc:
        Region.from_arrays([(0, 0), (1, 0), (0, 1), (0, 0), (1, 1), (2, 2)], [3, 3])
    assert exc.value.parameter == "loops:points"


def test_contains_validation():
    region = Region(u_range=(0, 1))
    with pytest.raises(GeometryError) as exc:
        region.contains([(0, 0)], boundary="half")
    assert exc.value.parameter == "boundary"
    with pytest.raises(GeometryError) as exc:
        region.contains([(0, 0)], tol=-1)
    assert exc.value.parameter == "tol"
    with pytest.raises(GeometryError) as exc:
        region.contains([(0, np.nan)])
    assert exc.value.parameter == "uv"


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 9), st.floats(0.0, 6.3), st.floats(0.1, 3.0), st.integers(0, 2**31 - 1),
       st.sampled_from(["closed", "open"]), st.booleans())
def test_circle_and_convex_loops_classify_as_the_general_test(n, phase, r, seed, boundary,
                                                              clockwise):
    """A region of one whole circle or one convex polygon classifies the
    points off its band in closed form: every point, near the boundary or
    not, gets what the winding number and the boundary distance say."""
    from cadlink.entities.primitives import circle_loop

    a = phase + 2 * np.pi * np.arange(n) / n
    centre = np.array([0.3, -0.2])
    poly = Loop(np.column_stack([r * np.cos(a), r * np.sin(a)]) + centre)
    loops = [poly, circle_loop(r, tuple(centre))]
    if clockwise:
        loops = [lp.reversed() for lp in loops]
    rng = np.random.default_rng(seed)
    tol = 1e-3 * r
    for lp in loops:
        edges = lp.edge_arrays()
        # points at and about the boundary (within a few bands) and anywhere
        k = rng.integers(0, len(edges.a), 200)
        t = rng.uniform(0, 1, 200)[:, None]
        on = edges.a[k] + t * (edges.b[k] - edges.a[k]) if not lp.has_arcs else \
            centre + r * np.column_stack([np.cos(7 * t[:, 0]), np.sin(7 * t[:, 0])])
        p = np.vstack([on + rng.normal(0, 3 * tol, on.shape), rng.uniform(-4, 4, (200, 2))])
        region = Region(loops=[lp])
        assert region._edge_set().definite(p, 0.0) is not None
        want = np.where(boundary_distance(p, [lp]) <= tol, boundary == "closed",
                        winding_number(p, [lp]) % 2 == 1)
        assert np.array_equal(region.contains(p, boundary, tol), want)
