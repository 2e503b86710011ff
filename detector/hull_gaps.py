"""The hull gaps of every entity pair of two posed solids, compiled.

A distance query orders its entity pairs by the gap of their hulls (a
certified lower bound on their distance, :meth:`entities.hull.PosedHull.gap`:
the widest separation along one of either hull's directions). Two solids of
20 and 10 entities make 200 pairs, each a few small numpy calls; here they
are one numba kernel over the solids' stacked hulls
(:meth:`entities.Solid.entity_hull_arrays`), with the same arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from cadlink.entities import Solid

try:
    import numba
except ImportError:                          # pragma: no cover - plain Python kernels
    numba = None

__all__ = ["entity_gaps"]


def _side(D, h, ds, i, V, vs, j):
    """The widest gap along hull ``i``'s directions to hull ``j``'s vertices."""
    best = -math.inf
    for r in range(ds[i], ds[i + 1]):
        low = math.inf
        for q in range(vs[j], vs[j + 1]):
            low = min(low, V[q, 0] * D[r, 0] + V[q, 1] * D[r, 1] + V[q, 2] * D[r, 2])
        best = max(best, low - h[r])
    return best


def _gaps_kernel(Da, ha, dsa, Va, vsa, Db, hb, dsb, Vb, vsb, out):
    for i in range(len(dsa) - 1):
        for j in range(len(dsb) - 1):
            out[i, j] = max(_side(Da, ha, dsa, i, Vb, vsb, j), _side(Db, hb, dsb, j, Va, vsa, i),
                            0.0)


if numba is not None:
    _side = numba.njit(cache=True, nogil=True)(_side)
    _gaps_kernel = numba.njit(cache=True, nogil=True)(_gaps_kernel)


def entity_gaps(a: Solid, b: Solid) -> np.ndarray:
    """``(len(a.positives), len(b.positives))`` hull gaps of the posed
    solids' positive entities (:meth:`PosedHull.gap` of each pair)."""
    A, B = a.entity_hull_arrays(), b.entity_hull_arrays()
    out = np.empty((len(A[2]) - 1, len(B[2]) - 1))
    _gaps_kernel(*A, *B, out)
    return out
