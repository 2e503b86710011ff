"""The planning loop's batched culling (hull tests of every step and link
pair at once, verdict reuse) lists exactly what deciding each step's pairs
one by one through the pair pipeline lists."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cadlink.bundled import sample_path
from cadlink.detector import CollisionRequest, context_for
from cadlink.detector.queries import decide_pairs, unfiltered_pairs
from cadlink.detector.trajectories import iter_plan_frames, step_pose
from cadlink.entities import Transform
from cadlink.entities.hull import hull_of_points, hulls_separated
from cadlink.program import joint_specs
from cadlink.scene import load_scene
from cadlink.trajectory import load_trajectory


@pytest.fixture(scope="module")
def cell():
    scene = load_scene(str(sample_path("robot_cell.usda")))
    kin = scene.kinematics()
    traj = load_trajectory(sample_path("robot_cell.csv"), joint_specs(kin))
    idx = [list(traj.joints).index(j) for j in kin.joint_names]
    solids = {s.path: s.solid for s in scene.solids}
    skip = {frozenset(p) for p in scene.filtered} | set(kin.adjacent_pairs())
    ctx = context_for(solids.values(), CollisionRequest(curves=False))
    return kin, traj.values[:, idx], solids, skip, ctx


def one_by_one(solids, kin, Q, skip, ctx, request):
    """The reference: every step's solids posed and all its pairs decided."""
    names = sorted(solids)
    pairs = unfiltered_pairs(names, skip)
    world = {b: W for b, W in kin.fk(Q).items() if b in solids}
    out = []
    for k in range(len(Q)):
        posed = [solids[n].posed(step_pose(world[n][k])) if n in world else solids[n]
                 for n in names]
        out.append(decide_pairs(posed, ctx, request, pairs))
    return out


def summary(listed):
    return [(r.a, r.b, r.colliding, r.kind, r.touching, r.inside, tuple(r.entities),
             r.points.round(12).tobytes()) for r in listed]


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), first_only=st.booleans())
def test_batched_culling_lists_what_deciding_each_step_lists(cell, seed, first_only):
    kin, W, solids, skip, ctx = cell
    rng = np.random.default_rng(seed)
    # steps between taught points (near the cell's obstacles), jittered, one repeated
    k = rng.integers(0, len(W) - 1, 5)
    s = rng.uniform(0.0, 1.0, (5, 1))
    Q = (1 - s) * W[k] + s * W[k + 1] + rng.normal(0.0, 1.5, (5, W.shape[1]))
    Q = np.vstack([Q, Q[rng.integers(0, 5)]])
    request = CollisionRequest(first_only=first_only)
    got = [listed for listed, _ in iter_plan_frames(solids, kin, range(len(Q)), Q, skip, ctx,
                                                     request, chunk=4)]
    want = one_by_one(solids, kin, Q, skip, ctx, request)
    assert [summary(g) for g in got] == [summary(w) for w in want]


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_batched_hull_separation_is_the_per_pose_one(seed):
    rng = np.random.default_rng(seed)
    a = hull_of_points(rng.normal(size=(12, 3)))
    b = hull_of_points(rng.normal(size=(9, 3)) * [2.0, 0.5, 1.0])
    Ra, Rb = Rotation.random(64, rng).as_matrix(), Rotation.random(64, rng).as_matrix()
    ta, tb = rng.uniform(-4, 4, (64, 3)), rng.uniform(-4, 4, (64, 3))
    got = hulls_separated(a, b, Ra, ta, Rb, tb, 0.01)
    want = [a.posed(Transform(Ra[f], ta[f])).separated(b.posed(Transform(Rb[f], tb[f])), 0.01)
            for f in range(64)]
    assert got.tolist() == want
