"""Where a run's outputs go: their validation before any work, and one
writer, a transaction over all of them.

:func:`validate_outputs` checks every destination of a command at once —
its folder exists, it is not a folder, not a source, no two outputs are the
same file, a layer has a USD suffix and replaces an existing file only with
``force``. :class:`Outputs` then writes them: each output to a temporary
file beside its destination (a USD layer by ``Sdf.Layer.Export`` to that
path, text by ``write`` or as it goes by :meth:`Outputs.stream`, anything
else by a callable given the path), and
all are renamed into place only when every one of them was written. On any
failure no destination is changed (an existing one keeps its old content)
and no temporary is left::

    with Outputs() as out:
        out.layer("run.usda", layer)
        out.text("run.json", text)
    # both exist now, or neither changed

Temporaries get a unique name, not ``mkstemp``'s private mode: the files
are created with the user's umask. The name holds the writer's pid, so the
temporaries of a writer that was killed mid-write can be told from a live
writer's: :func:`remove_stale_temporaries`.
"""

from __future__ import annotations

import contextlib
import os
import re
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TextIO

from pxr import Sdf, Usd

from cadlink.entities import SceneError

__all__ = ["USD_SUFFIXES", "Outputs", "export_layer", "remove_stale_temporaries",
           "validate_outputs"]

USD_SUFFIXES = (".usda", ".usd", ".usdc")

PathLike = str | os.PathLike


def validate_outputs(sources: Iterable[PathLike | None] = (), layers: Sequence[PathLike] = (),
                     files: Sequence[PathLike] = (), force: bool = False) -> list[Path]:
    """Check that the outputs of a run may be written, before any work.

    ``layers`` are USD destinations (USD suffix; an existing one is replaced
    only with ``force``); ``files`` are reports and plots (replaced when they
    exist). Returns the destinations as paths, layers first.

    Raises
    ------
    SceneError
        Naming the destination: its folder does not exist or cannot be
        written in, its name is too long for the file system, it is a folder,
        it is one of ``sources`` (never written to), two outputs are the same
        file, a layer has no USD suffix or exists without ``force``.
    """
    inputs = {Path(s).resolve() for s in sources if s}
    seen: dict[Path, str] = {}
    out = []
    for dest, is_layer in [*((p, True) for p in layers), *((p, False) for p in files)]:
        try:
            out.append(_destination(Path(dest), is_layer, inputs, seen, force))
        except OSError as exc:     # e.g. a folder name past NAME_MAX
            raise SceneError(f"cannot be an output: {exc.strerror}", file=str(dest)) from None
    return out


def _destination(p: Path, is_layer: bool, inputs: set[Path], seen: dict[Path, str],
                 force: bool) -> Path:
    """One destination of :func:`validate_outputs`, checked."""
    if is_layer and p.suffix.lower() not in USD_SUFFIXES:
        raise SceneError(f"the layer must be a USD file ({', '.join(USD_SUFFIXES)})",
                         file=str(p))
    if p.is_dir():
        raise SceneError("is a folder, not an output file", file=str(p))
    if not p.parent.resolve().is_dir():
        raise SceneError(f"no such folder: {p.parent}", file=str(p))
    _check_name(p)
    if not os.access(p.parent.resolve(), os.W_OK | os.X_OK):
        raise SceneError(f"cannot write in the folder {p.parent}", file=str(p))
    key = p.resolve()
    if key in inputs:
        raise SceneError("is a source of the run; a source is never written to",
                         file=str(p))
    if key in seen:
        raise SceneError(f"is given twice as an output (also as {seen[key]})", file=str(p))
    seen[key] = str(p)
    if is_layer and p.exists() and not force:
        raise SceneError("exists (use --force to replace it)", file=str(p))
    return p


#: What a temporary adds to its destination's name (:func:`_beside`).
_TEMP_EXTRA = len(".") + len(".tmp.") + 10 + len(".") + 8


def _check_name(p: Path) -> None:
    """The destination's name, and its temporary's, within the file
    system's limits (``NAME_MAX`` bytes per name, ``PATH_MAX`` in all)."""
    folder = p.parent.resolve()
    try:
        name_max = os.pathconf(folder, "PC_NAME_MAX")
        path_max = os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):       # not POSIX: the common limits
        name_max, path_max = 255, 4096
    extra = len(os.fsencode(p.suffix)) + _TEMP_EXTRA
    if len(os.fsencode(p.name)) + extra > name_max:
        raise SceneError(f"the file name is too long for its folder's file system (at most "
                         f"{name_max - extra} bytes, keeping room for the temporary written "
                         "first)", file=str(p))
    if len(os.fsencode(str(folder / p.name))) + extra >= path_max:
        raise SceneError(f"the path is too long (at most {path_max - extra} bytes)",
                         file=str(p))


def _beside(dest: Path, tag: str) -> Path:
    """A unique hidden name in the destination's folder, keeping its suffix
    (USD picks the file format from it, matplotlib the image type)."""
    return dest.parent.resolve() / (f".{dest.name}.{tag}.{os.getpid()}."
                                    f"{uuid.uuid4().hex[:8]}{dest.suffix}")


class Outputs:
    """A transaction over the outputs of a run (see the module docs).

    Used as a context manager it commits when the block ends normally and
    discards every staged temporary when it raises. Each staging method
    writes at once (to the temporary), so a failing output stops the run
    before later work.
    """

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []       # (temporary, destination)
        self._committed = False

    @property
    def destinations(self) -> list[Path]:
        """The destinations staged (after :meth:`commit`: written), in order."""
        return [d for _, d in self._staged]

    def _open(self) -> None:
        if self._committed:
            raise RuntimeError("the outputs were already committed")

    def _stage(self, dest: Path) -> Path:
        """A new temporary for ``dest``, staged."""
        self._open()
        if dest in self.destinations:
            raise SceneError("is given twice as an output of one run", file=str(dest))
        tmp = _beside(dest, "tmp")
        self._staged.append((tmp, dest))
        return tmp

    def staged(self, dest: PathLike) -> Path:
        """The temporary a staged destination was written to (its bytes are
        the destination's once committed), e.g. to record its digest in
        another output of the run."""
        for tmp, d in self._staged:
            if d == Path(dest):
                return tmp
        raise KeyError(f"{dest} is not staged")

    def file(self, dest: PathLike, write: Callable[[Path], object], what: str = "output"
             ) -> None:
        """Stage an output written by ``write(temporary_path)``."""
        dest = Path(dest)
        tmp = self._stage(dest)
        try:
            if write(tmp) is False:
                raise OSError("the writer reported a failure")
        except (OSError, RuntimeError, ValueError) as exc:
            self.abort()
            raise SceneError(f"could not write the {what}: {exc}", file=str(dest)) from None

    def text(self, dest: PathLike, text: str, what: str = "report") -> None:
        """Stage a text output (a JSON report)."""
        self.file(dest, lambda tmp: tmp.write_text(text), what)

    @contextlib.contextmanager
    def stream(self, dest: PathLike, what: str = "report") -> Iterator[TextIO]:
        """Stage a text output written as it goes: the block writes to the
        temporary, open for writing, so a long output is never held in
        memory. When the block raises, every staged temporary is discarded
        (an ``OSError`` becomes a :class:`SceneError` naming ``dest``) and
        the exception goes on; nothing is written."""
        dest = Path(dest)
        tmp = self._stage(dest)
        try:
            with tmp.open("w") as fh:
                yield fh
        except OSError as exc:
            self.abort()
            raise SceneError(f"could not write the {what}: {exc}", file=str(dest)) from None
        except BaseException:
            self.abort()
            raise

    def layer(self, dest: PathLike, layer: Sdf.Layer | Usd.Stage) -> None:
        """Stage a USD layer (or a stage's root layer), exported by USD."""
        owner = layer                        # keeps a stage (and so its layer) alive
        root = owner.GetRootLayer() if isinstance(owner, Usd.Stage) else owner
        self.file(dest, lambda tmp: root.Export(str(tmp)), "layer")

    def abort(self) -> None:
        """Discard every staged temporary; no destination is touched (after
        :meth:`commit`, nothing is left to discard)."""
        if self._committed:
            return
        for tmp, _ in self._staged:
            with contextlib.suppress(OSError):       # e.g. its folder is not one
                tmp.unlink(missing_ok=True)
        self._staged.clear()

    def commit(self) -> list[Path]:
        """Rename every staged output into place, all or none: an existing
        destination is moved aside first and put back if a later rename
        fails. Returns the destinations."""
        self._open()
        done: list[tuple[Path, Path | None]] = []
        current = None
        try:
            for tmp, current in self._staged:
                dest, backup = current, None
                if dest.exists():
                    backup = _beside(dest, "old")
                    os.replace(dest, backup)
                done.append((dest, backup))
                os.replace(tmp, dest)
        except OSError as exc:
            for dest, backup in reversed(done):
                if backup is not None:
                    os.replace(backup, dest)
                else:
                    dest.unlink(missing_ok=True)
            self.abort()
            raise SceneError(f"could not write the outputs: {exc}", file=str(current)) from None
        for _, backup in done:
            if backup is not None:
                backup.unlink(missing_ok=True)
        self._committed = True
        return self.destinations

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.abort()


def export_layer(layer: Sdf.Layer | Usd.Stage, dest: PathLike) -> Path:
    """Write one USD layer (or a stage's root layer) whole or not at all:
    a transaction of one output (the sample generators' writer)."""
    with Outputs() as out:
        out.layer(dest, layer)
    return Path(dest)


# the names _beside gives: .<destination>.<tag>.<pid>.<8 hex digits><destination's suffix>
_TEMPORARY = re.compile(r"\.(?P<dest>.+)\.(?:tmp|old)\.(?P<pid>[0-9]+)\.[0-9a-f]{8}"
                        r"(?P<suffix>(?:\.[^.]*)?)")


def _temporary_suffix(dest: str, suffix: str) -> bool:
    """Whether a temporary of a destination with suffix ``dest`` may end in
    ``suffix``: the destination's own, or — for a USD layer — the six
    characters USD's own safe writer puts in place of it (``Export`` writes
    a temporary of our temporary, ``.<name>.tmp.<pid>.<hex>.Ab12Cd``)."""
    return suffix == dest or (dest.lower() in USD_SUFFIXES
                              and re.fullmatch(r"\.[A-Za-z0-9]{6}", suffix) is not None)


def _running(pid: int) -> bool:
    """Whether a process of that pid may be running (when unsure: yes)."""
    if pid == os.getpid() or os.name == "nt":    # os.kill(pid, 0) terminates it on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:                              # e.g. another user's process
        return True
    return True


def remove_stale_temporaries(folder: PathLike) -> list[Path]:
    """Remove from ``folder`` the temporaries that :class:`Outputs` left
    there when its process was killed mid-write (SIGKILL, a power cut): the
    hidden files named as it names them whose writer's pid is no longer a
    running process. Any other file, and a live writer's temporaries, are
    left alone. Returns the files removed."""
    removed = []
    for path in sorted(Path(folder).iterdir()):
        m = _TEMPORARY.fullmatch(path.name)
        if m is None or not _temporary_suffix(Path(m["dest"]).suffix, m["suffix"]) \
                or path.is_symlink() or not path.is_file() or _running(int(m["pid"])):
            continue
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed.append(path)
    return removed
