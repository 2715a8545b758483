"""Output files: checked before the work starts, written whole or not at all.

Two halves, used by every writer of the package (metrics JSON, reward CSV, PNG plots, model
files, env state files) and meant for every new command that writes files:

- :func:`check_output_path` (and :func:`check_output_dir` for a folder of outputs) run *before*
  a mission or a training starts, so that a bad path costs the user nothing: the path is not
  empty, not a directory, not under a file, its folder exists or can be created and is
  writable, an existing target is a regular file, and the name ends with a suffix the writer
  supports (``--out s.jpg`` is refused: only PNG is written). Problems raise
  :class:`OutputPathError`, one line naming the flag, the path and the cause.
- :func:`atomic_write` (and :func:`write_bytes`, :func:`write_text`, :func:`write_json`,
  :func:`write_csv`, :func:`save_figure` on top of it) writes to a temporary file in the
  target's folder, flushes and fsyncs it, gives it the usual permissions (an existing file's
  mode, else ``0o666`` minus the umask) and renames it over the target with
  :func:`os.replace`, then fsyncs the folder. On any failure, including ``KeyboardInterrupt``
  (SIGINT) and SIGTERM (turned into :class:`Terminated` while a write is in progress in the
  main thread, and for a whole command by :func:`terminate_as_exception`), the temporary file
  is removed and the old target is left as it was: a reader only ever sees the old or the new
  file, never a partial one, and nothing is left behind.

Example::

    from usarteam.files import check_output_path, write_json

    out = check_output_path(args.json, suffixes=(".json",), flag="--json")  # before the work
    ...
    write_json(out, metrics)                                                  # after it
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

__all__ = [
    "CSV",
    "JSON",
    "NPZ",
    "PNG",
    "OutputPathError",
    "Terminated",
    "atomic_write",
    "check_output_dir",
    "check_output_path",
    "save_figure",
    "terminate_as_exception",
    "write_bytes",
    "write_csv",
    "write_json",
    "write_text",
]

PNG: tuple[str, ...] = (".png",)
"""Suffixes of PNG outputs (matplotlib figures, camera frames)."""
JSON: tuple[str, ...] = (".json",)
"""Suffixes of JSON outputs (metrics, model files ``*.maxq.json``)."""
CSV: tuple[str, ...] = (".csv",)
"""Suffixes of CSV outputs."""
NPZ: tuple[str, ...] = (".npz",)
"""Suffixes of env state files."""

_FORMATS = {".png": "PNG", ".json": "JSON", ".csv": "CSV", ".npz": "NumPy .npz"}
_UMASK_LOCK = threading.Lock()


class OutputPathError(ValueError):
    """An output path that cannot be written; the message is one line naming flag and path."""


class Terminated(KeyboardInterrupt):
    """SIGTERM received while a file was written or a command ran (see
    :func:`terminate_as_exception`); a ``KeyboardInterrupt`` so that every cleanup for Ctrl-C
    also runs for it."""


def _show(path: str | os.PathLike[str]) -> str:
    """A path as printable text (control characters escaped)."""
    text = os.fspath(path)
    return text if text.isprintable() else repr(text)[1:-1]


def _label(flag: str | None, path: str | os.PathLike[str]) -> str:
    return f"{flag} {_show(path)}" if flag else _show(path)


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not os.path.lexists(probe):
        if probe.parent == probe:
            break
        probe = probe.parent
    return probe


def _check_folder(folder: Path, label: str) -> None:
    """``folder`` exists as a writable directory, or can be created under one."""
    base = _nearest_existing(folder)
    if not base.is_dir():
        kind = "a file" if base.exists() else "not a folder"
        raise OutputPathError(f"{label}: {_show(base)} is {kind}, so no file can be made under it")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputPathError(
            f"{label}: cannot write in {_show(base)} (permission denied); choose another folder"
        )


def check_output_path(
    path: str | os.PathLike[str] | None,
    *,
    suffixes: Sequence[str] | None = None,
    flag: str | None = None,
) -> Path:
    """Check that a file can be written at ``path``, before any work is done.

    Args:
        path: The output file the user asked for.
        suffixes: Accepted endings, lower case with the dot (e.g. :data:`PNG`); ``None``: any.
        flag: The option that named the path (``"--json"``), for the message.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputPathError: Empty path, a directory, a path under a file, an unwritable folder,
            an existing target that is not a regular file, or an unsupported suffix.
    """
    if path is None or os.fspath(path) == "":
        raise OutputPathError(f"{flag or 'output path'}: empty path; give a file name")
    p = Path(path)
    label = _label(flag, path)
    if os.fspath(path).endswith(os.sep) or p.is_dir():
        raise OutputPathError(f"{label}: is a directory; give a file name inside it")
    if suffixes is not None:
        name = p.name.lower()
        if not any(name.endswith(s) and len(name) > len(s) for s in suffixes):
            kind = _FORMATS.get(suffixes[0], suffixes[0])
            raise OutputPathError(
                f"{label}: unsupported file type; this output is written as {kind}: name it "
                f"*{suffixes[0]}"
            )
    if os.path.lexists(p):
        mode = os.lstat(p).st_mode
        if stat.S_ISLNK(mode):
            target = p.resolve()
            if target.exists() and not target.is_file():
                raise OutputPathError(f"{label}: links to {_show(target)}, not a regular file")
        elif not stat.S_ISREG(mode):
            raise OutputPathError(f"{label}: exists and is not a regular file")
    _check_folder(p.parent if str(p.parent) else Path("."), label)
    return p


def check_output_dir(path: str | os.PathLike[str] | None, *, flag: str | None = None) -> Path:
    """Check that a folder of outputs can be made (or is there) and written in.

    Raises:
        OutputPathError: Empty path, an existing non-directory, or no permission.
    """
    if path is None or os.fspath(path) == "":
        raise OutputPathError(f"{flag or 'output folder'}: empty path; give a folder")
    p = Path(path)
    label = _label(flag, path)
    if os.path.lexists(p) and not p.is_dir():
        raise OutputPathError(f"{label}: exists and is not a folder")
    _check_folder(p, label)
    return p


def _new_file_mode(path: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return 0o666 & ~mask


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(f"signal {signum}")


@contextlib.contextmanager
def terminate_as_exception() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` instead of killing the process.

    Only in the main thread and only where SIGTERM has its default action (an application's
    own handler is kept); elsewhere the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        previous = signal.getsignal(signal.SIGTERM)
    except (ValueError, OSError):  # pragma: no cover - no signals here
        yield
        return
    if previous is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Delay SIGINT and SIGTERM (in the main thread) until the block ends."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "pthread_sigmask"
    ):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str],
    mode: str = "wb",
    *,
    encoding: str | None = None,
    newline: str | None = None,
) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the block ends without error.

    Args:
        path: The target file; missing folders are created.
        mode: ``"wb"`` or ``"w"`` (text; then ``encoding`` defaults to UTF-8).
        encoding: Text encoding (text mode).
        newline: Passed to :func:`open` (text mode; ``""`` for :mod:`csv`).

    Yields:
        The open temporary file.

    Raises:
        OSError: The folder cannot be created or written; nothing is left behind.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    with terminate_as_exception():
        folder.mkdir(parents=True, exist_ok=True)
        file_mode = _new_file_mode(target)
        with _signals_held():  # no handler may run between creating and owning the temp file
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
        try:
            if mode == "w":
                fh: IO[Any] = os.fdopen(fd, "w", encoding=encoding or "utf-8", newline=newline)
            else:
                fh = os.fdopen(fd, "wb")
            with fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, file_mode)
            os.replace(tmp, target)
        except BaseException:
            with _signals_held(), contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        _fsync_dir(folder)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    with atomic_write(path, "w") as fh:
        fh.write(text)
    return Path(path)


def write_json(path: str | os.PathLike[str], data: Any, *, indent: int | None = 2) -> Path:
    """Write ``data`` as strict JSON (no NaN or Infinity) with a final newline, atomically.

    Raises:
        ValueError: ``data`` is not JSON data (checked before anything is written).
    """
    text = json.dumps(data, indent=indent, allow_nan=False) + "\n"
    return write_text(path, text)


def write_csv(path: str | os.PathLike[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write rows with :func:`csv.writer` atomically."""
    with atomic_write(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        for row in rows:
            writer.writerow(row)
    return Path(path)


def save_figure(fig: Any, path: str | os.PathLike[str], **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure as PNG atomically.

    Raises:
        OutputPathError: ``path`` does not end in ``.png`` (only PNG is written, so that a
            file's name never lies about its bytes).
    """
    p = Path(path)
    if not p.name.lower().endswith(".png"):
        raise OutputPathError(f"{_show(p)}: figures are written as PNG; name the file *.png")
    with atomic_write(p, "wb") as fh:
        fig.savefig(fh, format="png", **savefig_kwargs)
    return p
