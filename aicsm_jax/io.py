"""Files written atomically: a reader sees the old file or the new one, never half.

One writer for the whole package: studies, experiments, reports and scripts.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, Self

import numpy as np


def atomic_write(
    path: str | os.PathLike, write: Callable[[Any], None], mode: str = "wb"
) -> None:
    """Writes ``path`` through ``write(file)`` into a temporary file, then renames it.

    Args:
      path: the file to write; its folder is created if missing.
      write: called with the open temporary file.
      mode: ``"wb"`` or ``"w"``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes 0600 files; results are meant to be shared like any file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Writes ``obj`` as indented JSON, atomically (non-JSON values via ``str``)."""
    atomic_write(path, lambda f: f.write(json.dumps(obj, indent=2, default=str)), "w")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Writes ``text``, atomically."""
    atomic_write(path, lambda f: f.write(text), "w")


def write_npz(path: str | os.PathLike, arrays: dict) -> None:
    """Writes ``arrays`` as an ``.npz`` file, atomically."""
    atomic_write(path, lambda f: np.savez(f, **arrays))


def stale_tmp_files(folder: str | os.PathLike) -> list[Path]:
    """The temporary files ``atomic_write`` leaves in ``folder`` when killed."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(
        p
        for p in folder.glob(".*.tmp")
        if p.is_file() and p.name.count(".") >= 3  # .{name}.{random}.tmp
    )


def remove_stale_tmp(folder: str | os.PathLike) -> list[Path]:
    """Deletes ``stale_tmp_files(folder)``; returns them.

    Only safe while no one else writes into the folder (hold its ``FolderLock``).
    """
    removed = []
    for p in stale_tmp_files(folder):
        try:
            p.unlink()
            removed.append(p)
        except FileNotFoundError:
            pass
    return removed


class FolderBusyError(RuntimeError):
    """Another process holds the folder's lock."""


class FolderLock:
    """An exclusive lock on a folder (``fcntl.flock`` on ``.aicsm_jax.lock`` in it),
    held from ``__enter__`` to ``__exit__``; the folder is created if missing.

    The lock goes with the process: a killed holder releases it, so the lock
    file left behind is harmless.

    Raises:
      FolderBusyError: another process (or open lock) holds it.
      OSError: the folder cannot be created or written.
    """

    NAME = ".aicsm_jax.lock"

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        self._fd: int | None = None

    def __enter__(self) -> Self:
        import fcntl

        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / self.NAME
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.read(fd, 64).decode(errors="replace").strip()
            finally:
                os.close(fd)
            who = f" (pid {holder})" if holder else ""
            raise FolderBusyError(
                f"{self.folder} is in use by another study{who}; wait for it to "
                "finish or choose another folder"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None
