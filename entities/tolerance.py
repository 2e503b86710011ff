"""The one tolerance object of cadlink.

All comparisons against zero, all boundary bands and all solver stopping
criteria read their thresholds from a :class:`Tolerance`. The module-level
:data:`TOL` is the default every function uses when it is not given one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["TOL", "Tolerance"]


@dataclass(frozen=True)
class Tolerance:
    """Thresholds used throughout cadlink.

    Attributes
    ----------
    zero : float
        Below this magnitude a length, area or cross product is treated as zero
        (degenerate edges, parallel directions).
    param : float
        Width of the boundary band in the (u, v) parameter plane: a point this
        close to a region boundary is *on* the boundary (see
        :mod:`entities.regions` for how boundary points are classified).
    geometric : float
        Distance in stage units below which two points in space coincide.
    newton : float
        Residual norm at which Newton iterations stop.
    angle : float
        Angle in radians below which two directions are parallel.
    """

    zero: float = 1e-12
    param: float = 1e-9
    geometric: float = 1e-9
    newton: float = 1e-12
    angle: float = 1e-10

    def replace(self, **changes: float) -> Tolerance:
        """Return a copy with some thresholds changed."""
        return replace(self, **changes)


TOL = Tolerance()
