"""One switch for how a batch of independent items is mapped.

On a GPU ``jax.vmap`` turns a batch into wide kernels. On the CPU, ``vmap`` over
MJX worlds of a 7-joint arm was measured about 300x slower per world-step than
``jax.lax.map`` (``../shared/NOTES.md``), so the CPU maps sequentially.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import jax

BatchMode = Literal["auto", "vmap", "map"]


def resolve(mode: BatchMode) -> Literal["vmap", "map"]:
    """Returns the concrete mode: ``auto`` is ``vmap`` on accelerators, else ``map``."""
    if mode not in ("auto", "vmap", "map"):
        raise ValueError(f"batch mode must be 'auto', 'vmap' or 'map', got {mode!r}")
    if mode == "auto":
        return "map" if jax.default_backend() == "cpu" else "vmap"
    return mode


def batch_map(
    fn: Callable[..., Any],
    xs: Any,
    mode: BatchMode = "auto",
    batch_size: int | None = None,
) -> Any:
    """Applies ``fn`` to every leading-axis slice of the pytree ``xs``.

    Args:
      fn: function of one item (a pytree slice without the leading axis).
      xs: pytree whose leaves share a leading batch axis.
      mode: ``vmap``, ``map`` (``lax.map``) or ``auto`` (by backend).
      batch_size: with ``map``, items vmapped together per sequential step.
    """
    if resolve(mode) == "vmap":
        return jax.vmap(fn)(xs)
    return jax.lax.map(fn, xs, batch_size=batch_size)
