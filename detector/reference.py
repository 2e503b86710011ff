"""A brute-force reference for the tests: dense samples of two materials.

Never used by the detector. :func:`brute_force_pair` samples both materials
(a grid over each entity's rect filtered by Π, plus samples of every
boundary curve) and decides only what the sampling cannot get wrong:

* ``"free"`` when the sample sets are farther apart than the sum of their
  covering radii (every material point lies within its covering radius of a
  sample), times a safety factor;
* ``"colliding"`` when one material has samples on both sides of the other,
  by more than that band, joined by a chain of neighbouring samples that all
  lie over the other's material well away from its boundary — the chain's
  surface must then cross the other surface inside its material;
* ``"unsure"`` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .core import PosedEntity

__all__ = ["brute_force_pair", "sample_material"]

#: Safety factor on the covering radii (the speed bounds are sampled).
_SAFETY = 1.25
#: Largest grid a reference call builds per entity.
_MAX_GRID = 600_000


@dataclass(frozen=True)
class _Samples:
    points: np.ndarray       # (m, 3) world
    normals: np.ndarray      # (m, 3) world unit normals
    boundary: np.ndarray     # (k, 3) world samples of the material's boundary
    cover: float             # every material point is within this of a sample
    step: float              # largest distance between grid neighbours


def _speeds(posed: PosedEntity) -> tuple[float, float]:
    """Upper estimates of ``|x_u|`` and ``|x_v|`` over the entity's rect."""
    u0, u1, v0, v1 = posed.entity.rect
    u, v = np.meshgrid(np.linspace(u0, u1, 33), np.linspace(v0, v1, 33), indexing="ij")
    ev = posed.entity.surface.evaluate(u, v, 1)
    mu = float(np.linalg.norm(ev.du, axis=-1).max())
    mv = float(np.linalg.norm(ev.dv, axis=-1).max())
    return 1.05 * mu + 1e-300, 1.05 * mv + 1e-300


def _sizes(posed: PosedEntity, spacing: float) -> tuple[int, int]:
    u0, u1, v0, v1 = posed.entity.rect
    mu, mv = _speeds(posed)
    nu = max(2, int(np.ceil(mu * (u1 - u0) / spacing)) + 1)
    nv = max(2, int(np.ceil(mv * (v1 - v0) / spacing)) + 1)
    if nu * nv > _MAX_GRID:
        f = np.sqrt(nu * nv / _MAX_GRID)
        nu, nv = max(2, int(nu / f)), max(2, int(nv / f))
    return nu, nv


def _world(posed: PosedEntity, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    srf = posed.entity.surface
    w = posed.world
    p = w.apply(srf.points(uv[:, 0], uv[:, 1]))
    n = w.apply_vector(srf.normals(uv[:, 0], uv[:, 1]))
    return p, n


def _boundary_uv(posed: PosedEntity, step: float) -> list[np.ndarray]:
    """Parameter samples of every boundary curve, one ``(k, 2)`` array per curve:
    loops of the entity and of its holes, and the sides of its ranges, at most
    ``step`` apart in the parameter plane."""
    out = []
    for ent in (posed.entity, *posed.holes):
        reg = ent.effective_region
        for lp in reg.loops:
            out.append(lp.polyline(np.pi / 64, step))
        u0, u1, v0, v1 = ent.rect
        if reg.u_range is not None:
            v = np.linspace(v0, v1, max(2, int(np.ceil((v1 - v0) / step)) + 1))
            for x in reg.u_range:
                out.append(np.column_stack([np.full_like(v, x), v]))
        if reg.v_range is not None:
            u = np.linspace(u0, u1, max(2, int(np.ceil((u1 - u0) / step)) + 1))
            for y in reg.v_range:
                out.append(np.column_stack([u, np.full_like(u, y)]))
    return out


def _sample(posed: PosedEntity, n) -> _Samples:
    e = posed.entity
    u0, u1, v0, v1 = e.rect
    nu, nv = (int(n), int(n)) if np.isscalar(n) else (int(n[0]), int(n[1]))
    u, v = np.meshgrid(np.linspace(u0, u1, nu), np.linspace(v0, v1, nv), indexing="ij")
    uv = np.column_stack([u.ravel(), v.ravel()])
    keep = posed.material(uv).astype(bool)
    mu, mv = _speeds(posed)
    du, dv = (u1 - u0) / (nu - 1), (v1 - v0) / (nv - 1)
    half = 0.5 * (mu * du + mv * dv)
    bstep = max(mu, mv) * min(du, dv)
    size = float(np.linalg.norm(np.subtract(*e.bounds(posed.pose))))
    curves = []
    for c in _boundary_uv(posed, min(du, dv)):
        c = c[posed.material(c).astype(bool)]
        w = _world(posed, c)[0]
        # a range side the parametrization collapses (a sphere's pole) is no boundary
        if len(w) and float(np.ptp(w, axis=0).max()) > 1e-9 * size:
            curves.append((c, w))
    buv = np.concatenate([c for c, _ in curves]) if curves else np.zeros((0, 2))
    bp = np.concatenate([w for _, w in curves]) if curves else np.zeros((0, 3))
    p, nrm = _world(posed, np.concatenate([uv[keep], buv]))
    ok = np.all(np.isfinite(nrm), axis=1)
    trimmed = e.effective_region.has_loops or bool(posed.holes)
    # untrimmed: a grid corner is within ``half``; trimmed: a material point in
    # a cell without material corners is within the cell's diameter of the
    # boundary, and that within bstep / 2 of a boundary sample
    cover = (2 * half + 0.5 * bstep) if trimmed else half
    return _Samples(p[ok], nrm[ok], bp, _SAFETY * cover, mu * du + mv * dv)


def sample_material(posed: PosedEntity, n) -> tuple[np.ndarray, np.ndarray]:
    """Dense samples of an entity's material.

    Parameters
    ----------
    posed : PosedEntity
    n : int or (int, int)
        Grid size over the entity's rect (per direction, or ``(nu, nv)``).

    Returns
    -------
    points, normals : (m, 3) ndarray
        World points of the grid where Π = 1 and samples of the material's
        boundary curves, with the surface's unit normals there (points where
        the normal is undefined, a cone apex, are dropped).
    """
    s = _sample(posed, n)
    return s.points, s.normals


def _crosses(sa: _Samples, sb: _Samples, band: float) -> bool:
    """Whether ``sa`` has samples on both sides of ``sb`` by more than ``band``,
    chained through neighbouring samples over ``sb``'s material interior."""
    if len(sa.points) == 0 or len(sb.points) == 0:
        return False
    reach = 3.0 * band
    tree = cKDTree(sb.points)
    dq, j = tree.query(sa.points, distance_upper_bound=reach + sb.cover)
    found = np.isfinite(dq)
    j = np.where(found, j, 0)
    q, nq = sb.points[j], sb.normals[j]
    off = sa.points - q
    s = np.einsum("ij,ij->i", off, nq)
    lateral = np.linalg.norm(off - s[:, None] * nq, axis=1)
    near = found & (np.abs(s) <= reach) & (lateral <= sb.cover)
    if len(sb.boundary):
        # the nearest sample of sb must be far inside sb's material
        db, _ = cKDTree(sb.boundary).query(q)
        near &= db > 2.0 * sb.cover
    idx = np.flatnonzero(near)
    if len(idx) == 0 or not (np.any(s[idx] > band) and np.any(s[idx] < -band)):
        return False
    pts = sa.points[idx]
    pairs = cKDTree(pts).query_pairs(1.01 * sa.step, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                   shape=(len(idx), len(idx)))
    _, label = connected_components(g, directed=False)
    up = set(label[s[idx] > band].tolist())
    down = set(label[s[idx] < -band].tolist())
    return bool(up & down)


def _min_distance(pa: np.ndarray, pb: np.ndarray) -> float:
    """Smallest distance between two point sets: an upper bound from a subset,
    then one query pruned by it (far points cost nothing)."""
    tree = cKDTree(pb)
    sub = pa[:: max(1, len(pa) // 256)]
    bound = float(tree.query(sub)[0].min())
    d = tree.query(pa, distance_upper_bound=bound * (1 + 1e-9) + 1e-300)[0]
    return float(min(d.min(), bound))


def brute_force_pair(a: PosedEntity, b: PosedEntity, spacing: float) -> tuple[str, float]:
    """Decide a pair by dense sampling, or say it cannot.

    Parameters
    ----------
    a, b : PosedEntity
    spacing : float
        Target world distance between neighbouring grid samples.

    Returns
    -------
    verdict : {"free", "colliding", "unsure"}
        ``"free"`` when the sample sets are farther apart than the band (the
        sum of the two covering radii, with a safety factor); ``"colliding"``
        when the surfaces clearly cross (see the module docstring);
        ``"unsure"`` otherwise.
    min_distance : float
        The smallest distance between the two sample sets.
    """
    sa = _sample(a, _sizes(a, spacing))
    sb = _sample(b, _sizes(b, spacing))
    if len(sa.points) == 0 or len(sb.points) == 0:
        return "free", float("inf")
    dist = _min_distance(sa.points, sb.points)
    band = sa.cover + sb.cover
    if dist > band:
        return "free", dist
    if _crosses(sa, sb, band) or _crosses(sb, sa, band):
        return "colliding", dist
    return "unsure", dist
