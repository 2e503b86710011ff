"""The one exception tree of cadlink.

Every error cadlink raises on purpose derives from :class:`CadlinkError`, so a
caller (the CLI above all) can catch one class and turn it into a clean
message. Validation errors also derive from :class:`ValueError`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

__all__ = [
    "CadlinkError",
    "GeometryError",
    "SceneError",
    "UnsupportedError",
    "entity_context",
]


class CadlinkError(Exception):
    """Base class of every error cadlink raises deliberately."""


class GeometryError(CadlinkError, ValueError):
    """A geometric parameter is invalid.

    Parameters
    ----------
    message : str
        What is wrong, in words (``"must be > 0 (got -1.0)"``).
    parameter : str, optional
        The parameter at fault, named as in the scene contract
        (``"radius"``, ``"minorRadius"``, ``"uRange"``, ``"loops:points"``).
    entity : str, optional
        The entity (prim path or name) the parameter belongs to.
    """

    def __init__(self, message: str, parameter: str | None = None, entity: str | None = None):
        self.message = message
        self.parameter = parameter
        self.entity = entity
        super().__init__(self._text())

    def _text(self) -> str:
        where = []
        if self.entity is not None:
            where.append(f"entity {self.entity!r}")
        if self.parameter is not None:
            where.append(f"parameter {self.parameter!r}")
        return (", ".join(where) + ": " if where else "") + self.message

    def with_entity(self, entity: str) -> GeometryError:
        """Return the same error naming ``entity`` (kept if already named)."""
        if self.entity is not None:
            return self
        return type(self)(self.message, self.parameter, entity)


class SceneError(CadlinkError):
    """A scene file is invalid: names the file, the prim and the attribute."""

    def __init__(
        self,
        message: str,
        file: str | None = None,
        prim: str | None = None,
        attribute: str | None = None,
    ):
        self.message = message
        self.file = file
        self.prim = prim
        self.attribute = attribute
        where = [str(x) for x in (file, prim, attribute) if x is not None]
        super().__init__((": ".join(where) + ": " if where else "") + message)


class UnsupportedError(CadlinkError, NotImplementedError):
    """A query has no algorithm for the given inputs (never a silent answer)."""


@contextmanager
def entity_context(entity: str | None) -> Iterator[None]:
    """Re-raise any :class:`GeometryError` from the block naming ``entity``."""
    try:
        yield
    except GeometryError as exc:
        if entity is None or exc.entity is not None:
            raise
        raise exc.with_entity(entity) from None
