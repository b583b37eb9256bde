"""The one error of a results folder, and the check of the folder argument.

Every refusal of a study folder's files (missing, truncated, from another
version or another study, not resumable as asked) is a ``ResultsError``, so
callers catch one type; the console turns it into one line.
"""

from __future__ import annotations

import os


class ResultsError(RuntimeError):
    """A results folder that is missing, truncated, from another version or
    another study, or that cannot be resumed as asked."""


def check_folder_arg(out_dir, fn: str, none: bool = False) -> None:
    """Refuses an ``out_dir`` that names no folder (one line naming ``fn``)."""
    ok = isinstance(out_dir, str | os.PathLike) or (none and out_dir is None)
    if not ok or (out_dir is not None and not str(os.fspath(out_dir)).strip()):
        raise TypeError(
            f"{fn}: out_dir must name a folder (str or os.PathLike"
            f"{' or None' if none else ''}), got {out_dir!r:.60}"
        )
