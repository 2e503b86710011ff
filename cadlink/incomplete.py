"""Input that could not be read completely, listed instead of hidden.

A loader that cannot turn part of its input into exact geometry (a STEP
face with no cadlink surface, a collision prim that cannot become a solid,
a sublayer, reference or payload that cannot be composed) records an :class:`Incomplete`. By
default that is bad input (exit status 2, :func:`refuse`); with
``--allow-incomplete`` the run goes on and every report lists the
omissions (``incomplete: [{path, what, why}]``), counts them
(``summary.incomplete``) and marks each pair verdict involving an
incomplete solid ``"complete": false``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

from cadlink.entities import SceneError

__all__ = ["Incomplete", "refuse"]


@dataclass(frozen=True)
class Incomplete:
    """One omission: the prim (solid) it concerns, what was left out, why."""

    path: str
    what: str
    why: str

    def __str__(self) -> str:
        return f"{self.path}: {self.what}: {self.why}"

    def concerns(self, solid: str) -> bool:
        """Whether the omission may change the solid at path ``solid``: it
        is that prim, above it (a missing sublayer, ``/``, concerns every
        solid) or below it (a shape of a rigid body)."""
        return any(x == y or y.startswith(x.rstrip("/") + "/")
                   for x, y in ((self.path, solid), (solid, self.path)))

    def as_dict(self) -> dict:
        """The report's record ``{"path", "what", "why"}``."""
        return asdict(self)


def refuse(file: str, omissions: Sequence[Incomplete]) -> None:
    """Raise the bad-input error for ``omissions`` of ``file`` (none: no-op),
    naming the first and how many there are."""
    if omissions:
        more = f" (and {len(omissions) - 1} more)" if len(omissions) > 1 else ""
        raise SceneError(f"cannot be read completely: {omissions[0]}{more}; "
                         "use --allow-incomplete to go on without it", file)
