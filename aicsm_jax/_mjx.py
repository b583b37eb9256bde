"""``mujoco.mjx``, imported without the lines it prints on stdout.

mujoco-mjx tries its optional Warp backend when it is imported and, where Warp
is not installed, prints "Failed to import warp: ..." with ``print``, on
stdout. Commands whose stdout is their machine-readable result (``aicsm-jax
rollout`` prints JSON) must not carry it, so the package imports MJX here.
"""

from __future__ import annotations

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

__all__ = ["mjx"]
