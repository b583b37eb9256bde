"""The console's one-line refusals: ``error: ...`` on stderr, exit status 1.

Errors a user can fix are one line, never a traceback: ``fail`` raises a
SystemExit carrying the message (callers of ``main`` can read it), and the
checks here refuse output paths no command may write.
"""

from __future__ import annotations

import typing
from pathlib import Path


def fail(msg: str) -> typing.NoReturn:
    """Exits with status 1 and ``error: msg`` on stderr (a SystemExit carrying
    the message, so callers of ``main`` can read it)."""
    raise SystemExit(f"error: {msg}")


def check_out(out: str | None, flag: str = "--out") -> None:
    """Refuses an empty ``--out`` (it would write into the current folder)."""
    if out is not None and not str(out).strip():
        fail(f"{flag} must name a folder or file, got {out!r}")


def check_not_study_file(out: str | None, flag: str = "--out") -> None:
    """Refuses an output file that is a study folder's own (its config,
    checkpoint, results, lock or log): no command overwrites those."""
    if out is None:
        return
    from aicsm_jax.io import FolderLock
    from aicsm_jax.study import STUDY_FILES

    path = Path(out)
    own = (*STUDY_FILES, FolderLock.NAME, "log.csv")
    if path.name in own and (path.parent / "config.json").exists():
        fail(
            f"{flag} {out} is a file of the study in {path.parent}; name a file "
            "outside its own (config.json, checkpoint.npz, results.npz, log.csv)"
        )


def os_error(e: OSError) -> str:
    """An OSError in the words of ``io.os_error_text`` (no errno soup)."""
    from aicsm_jax.io import os_error_text

    return os_error_text(e)


def number_flags(args, flags: dict) -> None:
    """Refuses a numeric flag outside its range or not finite (one line).

    Args:
      flags: attribute -> (flag, low, low open?); None values are skipped.
    """
    import numpy as np

    for name, (flag, lo, open_lo) in flags.items():
        v = getattr(args, name, None)
        if v is None:
            continue
        if not np.isfinite(v):
            fail(f"{flag} must be a finite number, got {v}")
        if lo is not None and (v <= lo if open_lo else v < lo):
            fail(f"{flag} must be {'>' if open_lo else '>='} {lo}, got {v}")
