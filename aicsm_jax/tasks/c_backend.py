"""Run a MuJoCo task's rollouts with MuJoCo C from inside JAX programs.

On a CPU, multithreaded MuJoCo C (``mujoco.rollout``) is 10-100x faster than
MJX on the same scene (docs/scenes.md), while MJX wins on a GPU. ``CTask``
wraps a task so that its pure ``evaluate`` calls the task's MuJoCo C path
through ``jax.pure_callback``: the learners, studies and scripts run unchanged,
jit and vmap included (a vmapped call reaches MuJoCo C as one batch of worlds).
The physics is the same scene and control sequence; tests/test_mjx_parity.py
checks MJX against MuJoCo C. Not differentiable, and for CPU hosts only.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks.base import RolloutResult

_DTYPES = (np.float32, np.float32, np.float32, np.bool_, np.bool_)


class CTask:
    """A task whose ``evaluate`` runs MuJoCo C (the wrapped task's ``rollout_c``)."""

    def __init__(self, task):
        if not hasattr(task, "rollout_c"):
            raise ValueError(f"task {task.name!r} has no MuJoCo C path (rollout_c)")
        self._task = task
        self.backend = "c"

    def __getattr__(self, name):
        return getattr(self._task, name)

    def _host(self, thetas, taus) -> tuple:
        thetas = np.asarray(thetas, np.float32)
        taus = np.asarray(taus, np.float32)
        lead = taus.shape
        res = self._task.rollout_c(
            thetas.reshape(-1, thetas.shape[-1]), taus.reshape(-1)
        )
        return tuple(
            np.asarray(x).reshape(lead).astype(dt) for x, dt in zip(res, _DTYPES)
        )

    def evaluate(self, thetas: Array, taus: Array) -> RolloutResult:
        """Pure (to JAX): (B, P), (B,) -> RolloutResult of (B,), by MuJoCo C."""
        shapes = tuple(jax.ShapeDtypeStruct(taus.shape, dt) for dt in _DTYPES)
        out = jax.pure_callback(
            self._host, shapes, thetas, taus, vmap_method="broadcast_all"
        )
        return RolloutResult(*(jnp.asarray(x) for x in out))

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager, checked: the wrapped task's MuJoCo C rollout."""
        return self._task.rollout_c(thetas, taus)
