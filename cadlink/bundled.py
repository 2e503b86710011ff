"""The bundled sample files (package data of ``cadlink.samples``), located
without importing any sample code: the scenes the commands fall back on
and the README's examples use.

>>> from cadlink.bundled import sample_path
>>> sample_path("die_set.usda").name
'die_set.usda'
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from cadlink.entities import SceneError

__all__ = ["bundled_sample", "sample_names", "sample_path"]

_PACKAGE = "cadlink.samples"


def sample_names() -> list[str]:
    """Names of the bundled scene files."""
    root = resources.files(_PACKAGE)
    return sorted(p.name for p in root.iterdir() if p.name.endswith((".usda", ".usd", ".step")))


def sample_path(name: str) -> Path:
    """Filesystem path of a bundled sample file; SceneError naming the choices
    when there is none of that name."""
    path = Path(str(resources.files(_PACKAGE).joinpath(name)))
    if not path.is_file():
        raise SceneError(f"no bundled sample {name!r} is installed; have {sample_names()}",
                         file=name)
    return path


def bundled_sample(path: str | os.PathLike) -> Path | None:
    """``path`` resolved when it is one of the bundled sample files (in the
    installed samples folder), else None."""
    p = Path(path).resolve()
    root = Path(str(resources.files(_PACKAGE))).resolve()
    return p if p.parent == root and p.name in sample_names() else None
