"""Files written atomically: a reader sees the old file or the new one, never half.

One writer for the whole package: studies, experiments, reports and scripts.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Self

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed onto ``path`` when the
    block ends without an error, deleted when it raises.

    The rename replaces whatever ``path`` is, a symbolic link included: a write
    never goes through a planted link. For writers that need a file name
    (video encoders, which may also need ``suffix`` to end in their format's);
    ``atomic_write`` for those that take a file.
    """
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        raise IsADirectoryError(errno.EISDIR, f"{path} is a folder; name a file")
    make_folder(path.parent)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes 0600 files; results are meant to be shared like any file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(
    path: str | os.PathLike, write: Callable[[Any], None], mode: str = "wb"
) -> None:
    """Writes ``path`` through ``write(file)`` into a temporary file, then renames it
    (``atomic_path``: a link at ``path`` is replaced, never followed).

    Args:
      path: the file to write; its folder is created if missing.
      write: called with the open temporary file.
      mode: ``"wb"`` or ``"w"``.
    """
    with atomic_path(path) as tmp:
        nofollow = lambda p, flags: os.open(p, flags | os.O_NOFOLLOW)  # noqa: E731
        with open(tmp, mode, opener=nofollow) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())


def finite_or_none(x) -> float | None:
    """A number as a float, or None (JSON's null) where it is NaN or infinite:
    the one place the package turns a non-finite number into a JSON null."""
    x = float(x)
    return x if math.isfinite(x) else None


def finite_json(obj: Any) -> Any:
    """``obj`` with every NaN or infinite float as None (JSON's null), so that
    what is written is JSON that any reader parses (no ``NaN`` tokens)."""
    if isinstance(obj, float | np.floating):
        return finite_or_none(obj)
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj


def dumps(obj: Any, **kw) -> str:
    """Strict JSON of ``obj`` (``finite_json``; non-JSON values via ``str``)."""
    return json.dumps(finite_json(obj), default=str, allow_nan=False, **kw)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Writes ``obj`` as indented, strict JSON (``dumps``), atomically."""
    atomic_write(path, lambda f: f.write(dumps(obj, indent=2)), "w")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Writes ``text``, atomically."""
    atomic_write(path, lambda f: f.write(text), "w")


def write_npz(path: str | os.PathLike, arrays: dict) -> None:
    """Writes ``arrays`` as an ``.npz`` file, atomically."""
    atomic_write(path, lambda f: np.savez(f, **arrays))


# mkstemp's names: the prefix, 8 characters of this alphabet, the suffix.
_TMP_RANDOM = r"[a-z0-9_]{8}"


def stale_tmp_files(folder: str | os.PathLike, names: tuple[str, ...]) -> list[Path]:
    """The temporary files ``atomic_write`` leaves in ``folder`` when killed while
    writing one of ``names``: ``.{name}.{8 random characters}.tmp``, regular
    files (never a link), nothing else."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    pattern = re.compile(
        r"\.(?:" + "|".join(map(re.escape, names)) + r")\." + _TMP_RANDOM + r"\.tmp"
    )
    out = []
    for p in folder.iterdir():
        if not pattern.fullmatch(p.name):
            continue
        try:
            if stat.S_ISREG(p.lstat().st_mode):
                out.append(p)
        except FileNotFoundError:
            pass
    return sorted(out)


def remove_stale_tmp(
    folder: str | os.PathLike, names: tuple[str, ...], older_than: float | None = None
) -> list[Path]:
    """Deletes ``stale_tmp_files(folder, names)``; returns them.

    Only safe while no one else writes into the folder (hold its ``FolderLock``),
    or with ``older_than`` (seconds since the file was last written): a writer
    that has not touched its file for that long was killed.
    """
    import time

    removed = []
    for p in stale_tmp_files(folder, names):
        try:
            if older_than is not None and time.time() - p.lstat().st_mtime < older_than:
                continue
            p.unlink()
            removed.append(p)
        except FileNotFoundError:
            pass
    return removed


def make_folder(folder: str | os.PathLike) -> None:
    """Creates ``folder`` (and its parents) if missing, with errors in words."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise FileExistsError(
            errno.EEXIST,
            f"{folder} (or a folder above it) exists and is not a folder; choose "
            "another path",
        ) from None
    except NotADirectoryError:
        raise NotADirectoryError(
            errno.ENOTDIR,
            f"a part of {folder} is a file, not a folder; choose another path",
        ) from None


def os_error_text(e: OSError) -> str:
    """An OSError as a sentence (``[Errno 17] File exists: 'x'`` is not one)."""
    if e.filename is None and e.strerror:
        return e.strerror  # raised here with a sentence
    what = {
        errno.EEXIST: "exists already",
        errno.ENOTDIR: "has a file where a folder is needed",
        errno.EISDIR: "is a folder, not a file",
        errno.EACCES: "is not writable by you (permission denied)",
        errno.EPERM: "cannot be written here (operation not permitted)",
        errno.EROFS: "is on a read-only file system",
        errno.ENOSPC: "is on a full disk",
        errno.ENOENT: "does not exist",
        errno.ELOOP: "is a symbolic link, which is not followed",
    }.get(e.errno, e.strerror or str(e))
    return f"{e.filename} {what}" if e.filename is not None else what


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

        make_folder(self.folder)
        path = self.folder / self.NAME
        # Never through a link: a planted one would have its target truncated
        # (or, dangling, created). O_NOFOLLOW refuses a link; a hard link or
        # anything but a plain file is refused after opening.
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise OSError(
                    e.errno,
                    f"the lock file {path} is a symbolic link; a study never "
                    "writes through one: remove it (it is not a lock this "
                    "package made)",
                ) from None
            raise
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            os.close(fd)
            raise OSError(
                errno.EEXIST,
                f"the lock file {path} is not a plain file of its own (a hard "
                "link or a special file); remove it",
            )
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


# -- reading what a folder holds: regular files only, sizes bounded before reading
class UnsafeFileError(ValueError):
    """A file that is not a plain file, or holds more than it may."""


def open_regular(path: str | os.PathLike, mode: str = "rb"):
    """``path`` opened for reading if it is a regular file (a link to one too).

    A FIFO, socket or device is refused without blocking (``O_NONBLOCK``: an
    open of a FIFO with no writer would wait forever).

    Raises:
      UnsafeFileError: not a regular file. OSError: it cannot be opened.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise UnsafeFileError(
                f"{path} is not a regular file (a FIFO, socket, device or folder); "
                "a study's files are plain files: remove it"
            )
        os.set_blocking(fd, True)
        return os.fdopen(fd, mode, encoding="utf-8" if "b" not in mode else None)
    except BaseException:
        os.close(fd)
        raise


MAX_JSON_DEPTH = 32


def _depth(obj: Any, limit: int) -> int:
    """The nesting depth of parsed JSON, up to ``limit + 1`` (then it stops)."""
    stack, deepest = [(obj, 1)], 0
    while stack:
        o, d = stack.pop()
        if isinstance(o, dict | list):
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            stack.extend((v, d + 1) for v in (o.values() if isinstance(o, dict) else o))
    return deepest


def read_json(
    path: str | os.PathLike, max_bytes: int, max_depth: int = MAX_JSON_DEPTH
) -> Any:
    """The JSON of a regular file of at most ``max_bytes`` bytes, nested at most
    ``max_depth`` deep.

    Raises:
      UnsafeFileError: not a regular file, too large or too deep.
      ValueError: not JSON (``json.JSONDecodeError``) or not UTF-8.
      OSError: unreadable.
    """
    with open_regular(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size > max_bytes:
            raise UnsafeFileError(
                f"{path} is {size / 2**20:.1f} MB; at most {max_bytes / 2**20:.0f} MB "
                "is read: not a file this package wrote"
            )
        raw = f.read(max_bytes + 1)
    try:
        obj = json.loads(raw.decode("utf-8"))
    except RecursionError:
        obj = None
        deep = True
    else:
        deep = _depth(obj, max_depth) > max_depth
    if deep:
        raise UnsafeFileError(
            f"{path} nests deeper than {max_depth} levels: not a file this "
            "package wrote"
        )
    return obj


def read_npz(
    path: str | os.PathLike, allowed: Callable[[str], bool] | None = None
) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file as this package writes them (``write_npz``:
    stored, not compressed), each checked before it is read.

    A member is refused when ``allowed(name)`` is False, when it is not a
    ``.npy`` of plain numbers, text or booleans (no objects, never unpickled),
    when it is compressed, or when its header declares more bytes than the
    file holds (so nothing larger than the file is ever allocated).

    Raises:
      UnsafeFileError: one of those; ValueError / zipfile.BadZipFile /
      EOFError: a damaged file; OSError: unreadable.
    """
    import zipfile

    fmt = np.lib.format
    out = {}
    with open_regular(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        with zipfile.ZipFile(f) as z:
            infos = z.infolist()
            if len(infos) > 4096:
                raise UnsafeFileError(f"{path} has {len(infos)} members: not ours")
            for info in infos:
                name = info.filename[:-4] if info.filename.endswith(".npy") else None
                if name is None or (allowed is not None and not allowed(name)):
                    raise UnsafeFileError(
                        f"{path} holds an unknown member {info.filename!r}: not a "
                        "file this package wrote (or one edited by hand)"
                    )
                if info.compress_type != zipfile.ZIP_STORED or info.file_size > size:
                    raise UnsafeFileError(
                        f"{path}: member {info.filename!r} is compressed or larger "
                        f"({info.file_size:,d} bytes) than the file: not a file "
                        "this package wrote"
                    )
                with z.open(info) as m:
                    version = fmt.read_magic(m)
                    read_header = (
                        fmt.read_array_header_1_0
                        if version == (1, 0)
                        else fmt.read_array_header_2_0
                    )
                    shape, fortran, dtype = read_header(m)
                    n = math.prod(shape) * dtype.itemsize
                    if dtype.hasobject or dtype.kind not in "biufU":
                        raise UnsafeFileError(
                            f"{path}: member {name!r} holds {dtype} values; "
                            "expected numbers, booleans or text"
                        )
                    if n > info.file_size:
                        raise UnsafeFileError(
                            f"{path}: member {name!r} declares shape {shape} "
                            f"({n:,d} bytes) but holds {info.file_size:,d}: "
                            "damaged or edited"
                        )
                    data = m.read(n)
                    if len(data) != n:
                        raise EOFError(f"{path}: member {name!r} is truncated")
                    a = np.frombuffer(data, dtype).copy()
                    out[name] = a.reshape(shape, order="F" if fortran else "C")
    return out


def path_component(name: str) -> str:
    """``name`` (from data: a task's name) as one safe path component: every
    character but letters, digits, ``.``, ``_`` and ``-`` becomes ``_``, and a
    leading dot too (never ``..``, a hidden name or a separator)."""
    s = re.sub(r"[^A-Za-z0-9._-]", "_", str(name))
    s = re.sub(r"^\.", "_", s)
    return s or "_"
