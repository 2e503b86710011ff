"""Dispatch of entity pairs to their algorithms.

The table is keyed by the two surface kinds. A lookup tries the pair as
given, then swapped; closed forms may decline (return None) when their
assumptions do not hold; whatever is left goes to the general algorithm
(:func:`detector.patch_patch.patch_patch`), which handles every kind — so a
pair is never silently reported free for want of an algorithm.
"""

from __future__ import annotations

from collections.abc import Callable

from cadlink.entities import SURFACES

from .closed_forms import CLOSED_FORMS
from .core import Context, EntityPairResult, PosedEntity
from .patch_patch import patch_patch
from .plane_patch import plane_patch
from .plane_plane import plane_plane

__all__ = ["PAIR_ALGORITHMS", "entity_pair"]

PairFn = Callable[[PosedEntity, PosedEntity, Context], EntityPairResult | None]

#: (kind a, kind b) -> algorithms tried in order (closed forms first).
PAIR_ALGORITHMS: dict[tuple[str, str], list[PairFn]] = {}
for _key, _fn in CLOSED_FORMS.items():
    PAIR_ALGORITHMS.setdefault(_key, []).append(_fn)
PAIR_ALGORITHMS.setdefault(("plane", "plane"), []).append(plane_plane)
for _kind in SURFACES:
    if _kind != "plane":
        PAIR_ALGORITHMS.setdefault(("plane", _kind), []).append(plane_patch)


def entity_pair(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult:
    """Interference of two posed entities, by the best algorithm for their kinds."""
    ka, kb = a.entity.surface.kind, b.entity.surface.kind
    for fn in PAIR_ALGORITHMS.get((ka, kb), ()):
        res = fn(a, b, ctx)
        if res is not None:
            return res
    if ka != kb:
        for fn in PAIR_ALGORITHMS.get((kb, ka), ()):
            res = fn(b, a, ctx)
            if res is not None:
                return res
    return patch_patch(a, b, ctx)
