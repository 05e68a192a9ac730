"""Safe file access: bounded reads of regular files only, atomic writes, owned output directories.

Every file the library or the CLI reads or writes goes through this module, so that the
guarantees of ``docs/reliability.md`` hold in one place:

* :func:`read_text` reads only regular files (a FIFO, a device or a socket is refused without
  blocking: it is opened with ``O_NONBLOCK`` and examined with ``fstat`` before any read) and
  at most :data:`MAX_INPUT_BYTES`;
* :func:`atomic_write` writes a temporary file in the directory of the final target and
  renames it onto the target in one step (``os.replace``), so a reader sees the old file or
  the new one, never a part; when the path is a symbolic link, the file it points to is
  replaced and the link stays;
* :func:`check_outputs` refuses an output path that is empty or names an input file;
* :func:`gc_paused` holds Python's cyclic garbage collector while a file becomes objects;
* :func:`prepare_run_directory` and :func:`commit_run_directory` give ``simulate --out`` a
  directory that it owns: a manifest (:data:`MANIFEST`) lists the files a run wrote; a later
  run removes exactly those, and refuses a non-empty directory without a manifest.

Errors are :class:`~stldecomp.errors.ScenarioError` (exit code 2) naming the file.
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from .errors import ScenarioError

__all__ = [
    "MANIFEST",
    "MAX_INPUT_BYTES",
    "atomic_write",
    "atomic_write_text",
    "check_outputs",
    "commit_run_directory",
    "gc_paused",
    "prepare_run_directory",
    "read_text",
]

#: Largest input file read, in bytes (256 MiB; a 100,000-agent scenario is about 60 MiB).
MAX_INPUT_BYTES: int = 256 * 2**20
#: The file in an output directory that lists the files a run of ``simulate`` wrote there.
MANIFEST: str = ".stldecomp-run.json"


def _strerror(exc: OSError) -> str:
    return exc.strerror or str(exc)


def read_text(path: str | os.PathLike[str], limit: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of the regular file at ``path`` (at most ``limit`` bytes).

    Raises
    ------
    ScenarioError
        For a missing file, a directory, anything that is not a regular file (FIFO, device,
        socket: refused without blocking), a file larger than ``limit``, text that is not
        UTF-8, or any other OS error.
    """
    file = os.fspath(path)
    if not file:
        raise ScenarioError("empty file name")
    try:
        fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ScenarioError("no such file", file=file) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, expected a scenario file", file=file) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read: {_strerror(exc)}", file=file) from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError("is a directory, expected a scenario file", file=file)
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError("not a regular file (a pipe, device or socket is not read)",
                                file=file)
        if info.st_size > limit:
            raise ScenarioError(f"file of {info.st_size} bytes is larger than the limit of "
                                f"{limit} bytes", file=file)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=True) as handle:
            fd = -1
            data = handle.read(limit + 1)
    except OSError as exc:
        raise ScenarioError(f"cannot read: {_strerror(exc)}", file=file) from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:
        raise ScenarioError(f"file is larger than the limit of {limit} bytes", file=file)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError("not a UTF-8 text file", file=file) from None


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Hold Python's cyclic garbage collector for the duration (restored as it was, also on an
    error).

    Reading a large file creates millions of objects that all stay alive (YAML nodes, then the
    data, then the scenario), and the collector's passes over the growing heap find nothing to
    free: reading the 10,000-agent files of ``stldecomp verify`` (28 MB) took 35.8 s of CPU
    with it and 17.8 s without (docs/performance.md). Garbage made meanwhile is collected
    after it.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _final_target(path: Path) -> Path:
    """``path`` with symbolic links resolved (the file a write should replace)."""
    try:
        return path.resolve(strict=False) if path.is_symlink() else path
    except (OSError, RuntimeError):  # a link loop
        return path


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``'s target, then rename it onto it.

    The temporary name keeps the suffix of ``path`` (Pillow and matplotlib pick the format
    from it) and is created with mode 0o666 minus the umask. On any error the temporary file
    is removed and ``path`` is untouched; OS errors become a ScenarioError naming ``path``.
    Returns the path that was written (the link's target for a symbolic link).
    """
    given = Path(path)
    if not os.fspath(path):
        raise ScenarioError("empty output file name")
    target = _final_target(given)
    if target.is_dir():
        raise ScenarioError("is a directory, expected a file to write", file=os.fspath(path))
    directory = target.parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{target.suffix}",
                                   dir=directory)
    except OSError as exc:
        raise ScenarioError(f"cannot write: {_strerror(exc)}", file=os.fspath(path)) from None
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        write(tmp)
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise ScenarioError(f"cannot write: {_strerror(exc)}", file=os.fspath(path)) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` as UTF-8 to ``path`` atomically (:func:`atomic_write`).

    Text that cannot be encoded (a lone surrogate) is refused before anything is written.
    """
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ScenarioError(f"cannot write: the text holds a character that is not valid "
                            f"Unicode ({exc.reason})", file=os.fspath(path)) from None

    def write(tmp: str) -> None:
        with open(tmp, "wb") as handle:
            handle.write(data)

    return atomic_write(path, write)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs(outputs: Iterable[str | os.PathLike[str]],
                  inputs: Iterable[str | os.PathLike[str]], force: bool = False) -> None:
    """Refuse empty output names, outputs in a folder that does not exist, and outputs that
    are an input file (unless ``force``), before any work.

    Two names are the same file when they resolve to the same path or the same inode (hard
    links, symbolic links).
    """
    inputs = [Path(p) for p in inputs]
    for out in outputs:
        name = os.fspath(out)
        if not name.strip():
            raise ScenarioError("empty output path: name a file to write")
        target = Path(name)
        if not target.parent.is_dir():  # said only after the work: "cannot write: No such file"
            raise ScenarioError(f"cannot write: the folder {os.fspath(target.parent)} does not exist",
                                file=name)
        if force:
            continue
        for source in inputs:
            if _same_file(target, Path(source)) or target.resolve() == Path(source).resolve():
                raise ScenarioError(f"the output would overwrite the input {os.fspath(source)}; "
                                    f"choose another output or pass --force", file=name)


def _manifest(directory: Path) -> list[str] | None:
    """The file names a previous run listed in ``directory``'s manifest, or None."""
    path = directory / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(read_text(path, limit=2**20))
    except (ScenarioError, ValueError):
        return None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    # Only plain names inside the directory: a manifest never makes a run delete elsewhere.
    return [f for f in files if f and "/" not in f and "\\" not in f and f not in (".", "..")]


def prepare_run_directory(directory: str | os.PathLike[str], names: Iterable[str]) -> Path:
    """Check that a run may write ``names`` into ``directory``; return the directory.

    ``directory`` may be missing, empty, or a directory an earlier run wrote (it holds
    :data:`MANIFEST`). Anything else is refused: an existing file, a non-empty directory
    without a manifest, or a directory where one of ``names`` is a directory. Nothing is
    changed here; :func:`commit_run_directory` does the writing.
    """
    out = Path(directory)
    name = os.fspath(directory)
    if not name.strip():
        raise ScenarioError("empty output directory name")
    if out.exists() and not out.is_dir():
        raise ScenarioError("exists and is not a directory; name a directory for the run",
                            file=name)
    if out.is_dir():
        owned = _manifest(out)
        present = [p.name for p in out.iterdir()]
        if owned is None and present:
            raise ScenarioError(f"directory is not empty and was not written by stldecomp "
                                f"simulate (no {MANIFEST}); name a new or empty directory",
                                file=name)
        for item in names:
            if (out / item).is_dir() and not (out / item).is_symlink():
                raise ScenarioError(f"{item} in the output directory is a directory", file=name)
    return out


def commit_run_directory(directory: Path, staged: Path) -> list[Path]:
    """Move the files of ``staged`` into ``directory``; remove what the previous run owned.

    The files of the previous run (its manifest) that the new run does not write are removed,
    then each new file replaces its old one by a rename, and the manifest is written last.
    """
    directory.mkdir(parents=True, exist_ok=True)
    previous = _manifest(directory) or []
    new = sorted(p.name for p in staged.iterdir())
    # First list old and new files: if the moves below are interrupted, the next run still
    # knows every file in the directory as its own.
    atomic_write_text(directory / MANIFEST, json.dumps(
        {"written_by": "stldecomp simulate", "files": sorted({*previous, *new})}, indent=2) + "\n")
    for old in previous:
        if old not in new and old != MANIFEST:
            with contextlib.suppress(FileNotFoundError):
                (directory / old).unlink()
    written = []
    for item in new:
        target = directory / item
        os.replace(staged / item, target)
        written.append(target)
    atomic_write_text(directory / MANIFEST,
                      json.dumps({"written_by": "stldecomp simulate", "files": new}, indent=2) + "\n")
    return written
