"""Ray parity: crossings of a segment with an entity's material, point in solid.

:func:`ray_crossings` keeps the intersections of a straight segment with a
posed entity's surface (:func:`detector.curve_surface.curve_surface_hits`)
that lie in its material: the crossings that :func:`point_in_solid` counts.
"""

from __future__ import annotations

import numpy as np

from cadlink.entities import Solid, Transform

from .core import Context, PosedEntity
from .curve_surface import Segment, curve_surface_hits
from .meshes import points_in_mesh

__all__ = ["point_in_solid", "ray_crossings"]

# Ray directions for the parity test: irrational-looking, far from any axis
# or diagonal a CAD model is likely to align with.
_RAYS = np.array([[0.5773502, 0.6123724, 0.5400617], [-0.3125, 0.8237, -0.4731],
                  [0.7071, -0.2113, -0.6748]])
_RAYS /= np.linalg.norm(_RAYS, axis=1, keepdims=True)


def ray_crossings(origin, direction, length: float, target: PosedEntity, ctx: Context,
                  skip_tangential: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Crossings of a segment with a posed entity's material (Π = 1).

    For ray-parity point-in-solid tests: the segment runs from ``origin``
    along ``direction`` for ``length``.

    Parameters
    ----------
    origin, direction : (3,) array_like
        ``direction`` need not be unit.
    length : float
    target : PosedEntity
    ctx : Context
    skip_tangential : bool
        Leave out grazing contacts (the segment tangent to the surface),
        which do not change the parity.

    Returns
    -------
    tau : (k,) ndarray
        Fractions of ``length`` in ``[0, 1]``, sorted.
    points : (k, 3) ndarray
        World points.
    """
    o = np.asarray(origin, dtype=float).reshape(3)
    d = np.asarray(direction, dtype=float).reshape(3)
    d = d / np.linalg.norm(d)
    hits = curve_surface_hits(Segment(o, o + float(length) * d), target, ctx)
    if not len(hits):
        return hits.tau, hits.points
    keep = target.material(hits.st).astype(bool)
    if skip_tangential:
        keep &= ~hits.tangential
    return hits.tau[keep], hits.points[keep]


def point_in_solid(point, solid: Solid, ctx: Context, pose: Transform | None = None) -> bool:
    """Whether a world point lies inside a closed solid, by ray parity.

    Rays leave the point along fixed skew directions; each crossing of the
    solid's material is found exactly (:func:`ray_crossings`).
    The parity of the first ray whose crossings are all clean (not grazing an
    edge) decides; the majority of three rays otherwise. A union of shells
    (a rigid body of several shapes) holds the point when any shell does.
    A shell made of a triangle mesh is decided by its winding number
    (:func:`detector.meshes.points_in_mesh`) instead.
    """
    pose = solid.pose if pose is None else pose
    p = np.asarray(point, dtype=float)
    return any(_in_shell(p, solid, k, pose, ctx) for k in range(len(solid.shells)))


def _in_shell(p: np.ndarray, solid: Solid, shell: int, pose: Transform, ctx: Context) -> bool:
    """Ray parity of one shell of ``solid`` at the world point ``p``."""
    lo, hi = solid.shell_bounds(shell, pose)
    if np.any(p < lo - ctx.tol.geometric) or np.any(p > hi + ctx.tol.geometric):
        return False
    mesh = solid.meshes[shell]
    if mesh is not None:
        # a mesh shell: its winding number (no ray can graze an edge)
        return bool(points_in_mesh(pose.inverse().apply(p[None]), mesh)[0])
    length = 2.0 * float(np.linalg.norm(hi - lo)) + float(np.linalg.norm(p - 0.5 * (lo + hi)))
    votes = []
    for d in _RAYS:
        taus = []
        for e in solid.shells[shell]:
            t, _ = ray_crossings(p, d, length, PosedEntity(e, pose, solid.holes(e)), ctx)
            taus.append(np.asarray(t) * length)
        t = np.sort(np.concatenate(taus)) if taus else np.zeros(0)
        # crossings closer than the tolerance are one crossing seen by two
        # entities (a ray through a shared edge)
        distinct = t[np.concatenate([[True], np.diff(t) > 10 * ctx.tol.geometric])] \
            if len(t) else t
        votes.append(len(distinct) % 2 == 1)
        if len(distinct) == len(t):
            return votes[-1]
    return sum(votes) >= 2
