"""Files written atomically: a reader sees the old file or the new one, never half.

One writer for the whole package: studies, experiments, reports and scripts.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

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
