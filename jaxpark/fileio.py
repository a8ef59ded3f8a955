"""Atomic writes: an output file is whole or absent, never half-written.

Every file a jaxpark command writes goes through :func:`atomic_write`: the content goes to a
temporary file beside the target, is flushed to disk, and is renamed over the target only when
it is complete (``os.replace`` is atomic on POSIX and Windows). A failure (a full or read-only
disk, Ctrl-C) leaves the old file, or none, and raises :class:`WriteError`, whose message is one
line naming the path and the reason.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from typing import IO, Any, Iterator


class WriteError(OSError):
    """An output could not be written; ``str(e)`` is one line: ``cannot write PATH: reason``."""


def _reason(error: BaseException) -> str:
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    return str(error) or type(error).__name__


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:
    """``with atomic_write(path) as f: f.write(...)``: ``path`` appears only once the block
    finished without an exception. ``mode`` is ``"w"`` (text) or ``"wb"`` (bytes)."""
    path = os.fspath(path)
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    directory = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=directory)
    except OSError as e:
        raise WriteError(f"cannot write {path}: {_reason(e)}") from None
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else encoding,
                       newline="" if "b" not in mode else None) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError) and not isinstance(e, WriteError):
            raise WriteError(f"cannot write {path}: {_reason(e)}") from None
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` atomically."""
    with atomic_write(path) as f:
        f.write(text)


def write_json(path: str | os.PathLike, data: Any, indent: int | None = 1) -> None:
    """Writes ``data`` as JSON (a trailing newline) to ``path`` atomically."""
    write_text(path, json.dumps(data, indent=indent) + "\n")


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Writes ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as f:
        f.write(data)


__all__ = ["WriteError", "atomic_write", "write_text", "write_json", "write_bytes"]
