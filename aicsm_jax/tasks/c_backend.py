"""Run a MuJoCo task's rollouts with MuJoCo C from inside JAX programs.

On a CPU, multithreaded MuJoCo C (``mujoco.rollout``) is 10-100x faster than
MJX on the same scene (docs/scenes.md), while MJX wins on a GPU. ``CTask``
wraps a task so that its pure ``evaluate`` runs the physics in MuJoCo C through
``jax.pure_callback``: the learners, studies and scripts run unchanged, jit and
vmap included (a vmapped call reaches MuJoCo C as one batch of worlds).

Only the physics crosses into the callback (``physics.CPhysics.run``). The plan
(DMP rollout, IK, servo targets) and the scoring of the recorded states are the
task's own JAX functions, traced into the calling program; the callback gets the
control sequences and task parameters, returns the recorded states, and does
numpy and MuJoCo C only.
JAX called from inside a ``pure_callback`` can deadlock on the CPU (jax issue
#24255; it hung two of our studies after hours), so nothing in it may call JAX.
The physics is the same scene and control sequence as MJX's;
tests/test_mjx_parity.py checks MJX against MuJoCo C. Not differentiable, and
for CPU hosts only.
"""

from __future__ import annotations

from aicsm_jax._types import Array
from aicsm_jax.tasks.base import RolloutResult


class CTask:
    """A task whose ``evaluate`` simulates in MuJoCo C (``evaluate_info_c``)."""

    def __init__(self, task):
        if not hasattr(task, "evaluate_info_c"):
            raise ValueError(f"task {task.name!r} has no MuJoCo C path")
        self._task = task
        self.backend = "c"

    def __getattr__(self, name):
        return getattr(self._task, name)

    def evaluate(self, thetas: Array, taus: Array) -> RolloutResult:
        """Pure (to JAX): (B, P), (B,) -> RolloutResult of (B,), by MuJoCo C."""
        return self._task.evaluate_info_c(thetas, taus).result

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager, checked: the wrapped task's MuJoCo C rollout."""
        return self._task.rollout_c(thetas, taus)
