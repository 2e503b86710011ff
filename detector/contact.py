"""Whether two solids whose surfaces only touch share volume.

Every entity pair of two solids can be a touching contact — the surfaces
meet only tangentially, at boundaries, or coincide — while the solids still
share volume: two boxes overlapping with flush faces (their coplanar faces
overlap, both solids on the same side of them), a ball resting against a
face from inside. ``touching`` must mean that no volume is shared, so a
touching verdict is checked here: each witness point that lies inside a
planar face (beyond a band of its boundary) is probed a few tolerances
along the face normal on both sides; a probe inside both solids (by ray
parity, :func:`detector.rays.point_in_solid`) is shared volume. Probes are
farther from the faces than the tolerance, so the parity is not decided
inside a tolerance band.
"""

from __future__ import annotations

import numpy as np

from cadlink.entities import Solid

from .closed_forms.planar_material import strict_material
from .core import Context, PosedEntity
from .meshes import mesh_probes, mesh_shells
from .rays import point_in_solid

__all__ = ["shares_volume"]

#: Probe depth along a face normal, in geometric tolerances.
PROBE_DEPTH = 3.0
#: A witness must lie inside its face by this many tolerances (twice the
#: depth: the probe stays clear of the neighbouring faces).
INTERIOR_BAND = 2.0 * PROBE_DEPTH
#: Most probe points tested.
MAX_PROBES = 32


def shares_volume(a: Solid, b: Solid, points: np.ndarray, ctx: Context) -> bool:
    """Whether closed solids ``a`` and ``b`` in contact at the world witness
    ``points (k, 3)`` share volume next to one of them.

    Only witnesses inside a planar face of either solid are probed (the flush
    and face contacts; contacts between two curved surfaces are not); for a
    mesh shell, witnesses inside one of its triangles (its merged faces are
    not built);
    False for open solids, whose inside is undefined.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if not (a.closed and b.closed) or not len(pts):
        return False
    tol = float(ctx.tol.geometric)
    depth = PROBE_DEPTH * tol
    probes = []
    for solid in (a, b):
        for _, mesh, _ in mesh_shells(solid):
            probes.append(mesh_probes(mesh, solid.pose, pts, tol, INTERIOR_BAND * tol, depth))
        for e in solid.analytic_positives:
            if e.surface.kind != "plane":
                continue
            pe = PosedEntity(e, solid.pose, solid.holes(e))
            local = pe.world.inverse().apply(pts)
            on = np.abs(local[:, 2]) <= 2.0 * tol
            if not on.any():
                continue
            inside = np.zeros(len(pts), dtype=bool)
            inside[on] = strict_material(pe, local[on, :2], INTERIOR_BAND * tol)
            n = pe.world.matrix3[:, 2]
            probes += [pts[inside] + depth * n, pts[inside] - depth * n]
    if not probes:
        return False
    q = np.concatenate(probes)
    _, first = np.unique(np.round(q / depth), axis=0, return_index=True)
    q = q[np.sort(first)][:MAX_PROBES]
    return any(point_in_solid(p, a, ctx) and point_in_solid(p, b, ctx) for p in q)
