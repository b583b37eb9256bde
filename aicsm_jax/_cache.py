"""A persistent XLA compilation cache, so a second run of the same shapes does
not compile again.

A study's programs compile for minutes on a CPU and tens of seconds on a GPU.
JAX can keep compiled programs on disk (``jax_compilation_cache_dir``); this
module points it at one folder:

- ``$AICSM_JAX_CACHE_DIR`` if set, else
- ``$XDG_CACHE_HOME/aicsm_jax/xla``, else ``~/.cache/aicsm_jax/xla``.

``aicsm-jax run`` turns it on (``--no-compile-cache`` turns it off); scripts and
notebooks call :func:`enable_compilation_cache` before their first jitted call.
Programs that call back into Python (the ``--backend c`` physics) are not
cached by JAX. The folder may be deleted at any time.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import aicsm_jax.logs  # noqa: F401 - the package's default handler

log = logging.getLogger(__name__)

ENV_VAR = "AICSM_JAX_CACHE_DIR"

# Programs that compile faster than this are not written (JAX's default, 1 s,
# would skip the small ones of a tiny study; 0 would write every eager op).
MIN_COMPILE_TIME_S = 0.2


def default_cache_dir() -> Path:
    """The cache folder used when none is given (see the module docstring)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "aicsm_jax" / "xla"


def enable_compilation_cache(
    path: str | os.PathLike | None = None,
    min_compile_time_s: float = MIN_COMPILE_TIME_S,
) -> Path:
    """Turns on JAX's persistent compilation cache in ``path``; returns the folder.

    Call it before the first jitted call of the process: JAX reads the setting
    when it first compiles.

    Args:
      path: the cache folder (created if missing); ``None``: ``default_cache_dir()``.
      min_compile_time_s: programs that compile faster are not cached.
    """
    import jax

    folder = Path(path).expanduser() if path is not None else default_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_time_s)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def compile_cache(path: str | os.PathLike | None = None) -> None:
    """``enable_compilation_cache``, or a warning on stderr where it cannot
    (the console scripts' switch: a missing cache never stops a run)."""
    try:
        enable_compilation_cache(*([] if path is None else [path]))
    except OSError as e:
        log.warning(f"warning: no compilation cache ({e})")
