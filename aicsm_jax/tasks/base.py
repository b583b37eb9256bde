"""What every task provides: a batched, jittable evaluation of policies.

A task maps policy parameters ``theta`` (DMP weights) and a task parameter
``tau`` to a :class:`RolloutResult`. ``evaluate`` is a pure function that may be
called inside ``jit``/``vmap``/``scan`` (the learners do); ``rollout`` is the
eager front door that checks shapes and ranges first and then calls a jitted
``evaluate``.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks import protocol


class RolloutResult(NamedTuple):
    """Outcome of one batch of rollouts; every field has shape (B,)."""

    reward_exp: Array  # (B,) eq. (41): exp(-150 d^2) exp(-0.0005 sum|v|), in [0, 1]
    reward_lin: Array  # (B,) eq. (44): -150 d^2 - 0.0005 sum|v|, <= 0
    distance: Array  # (B,) d of eqs. (41)/(44), metres
    success: Array  # (B,) bool
    diverged: Array  # (B,) bool: NaN or exploding state; rewards set to the worst


# The worst rewards a diverged world is given (eq. 41 form and eq. 44 form).
WORST_REWARD_EXP = 0.0
WORST_REWARD_LIN = -150.0 * 2.0**2  # a 2 m miss
WORST_DISTANCE = 2.0  # m, the distance reported for a diverged world


def rewards_from(distance: Array, sum_abs_vel: Array) -> tuple[Array, Array]:
    """Returns (R_exp, R_lin) of eqs. (41) and (44) from d (m) and sum |v| (rad/s)."""
    r_lin = -150.0 * distance**2 - 0.0005 * sum_abs_vel
    return jnp.exp(r_lin), r_lin


def scored(
    distance: Array,
    sum_abs_vel: Array,
    bad: Array,
    plan_ok: Array,
    success: Array,
    cap: bool = False,
) -> RolloutResult:
    """Returns one world's RolloutResult from its reward terms.

    A world is diverged when its state was flagged ``bad``, its plan was not
    finite, or a reward term is not finite; it then gets the worst rewards,
    ``WORST_DISTANCE`` and no success.

    Args:
      distance: () d of eqs. (41)/(44) with any plan penalty, m.
      sum_abs_vel: () sum |v|, rad/s.
      bad: () bool: a non-finite or exploding state was seen.
      plan_ok: () bool: the plan was finite.
      success: () bool: the task's success test on the episode.
      cap: cap the distance at ``WORST_DISTANCE`` and a finite world's eq. (44)
        reward at ``WORST_REWARD_LIN``, so that no finite policy scores below a
        diverged one (eq. (41) follows as exp of the capped eq. (44) reward).
    """
    diverged = bad | ~plan_ok | ~jnp.isfinite(distance) | ~jnp.isfinite(sum_abs_vel)
    if cap:
        distance = jnp.minimum(distance, WORST_DISTANCE)
    r_exp, r_lin = rewards_from(distance, sum_abs_vel)
    if cap:
        r_lin = jnp.maximum(r_lin, WORST_REWARD_LIN)
        r_exp = jnp.exp(r_lin)
    return RolloutResult(
        reward_exp=jnp.where(diverged, WORST_REWARD_EXP, r_exp),
        reward_lin=jnp.where(diverged, WORST_REWARD_LIN, r_lin),
        distance=jnp.where(diverged, WORST_DISTANCE, distance),
        success=success & ~diverged,
        diverged=diverged,
    )


@runtime_checkable
class Task(protocol.Task, Protocol):
    """The built-in tasks' interface: the task protocol
    (``aicsm_jax.tasks.protocol.Task``, what the learners use) and an eager
    ``rollout``.

    ``tau_values`` is the (K,) evaluation grid tau_eval in task units (cm), or
    (K, k) for a vector task parameter (then tau_low, tau_high and tau0 are
    (k,) and ``evaluate`` takes (B, k) task parameters).
    """

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager: validates inputs, then runs a jitted ``evaluate``."""
        ...


def check_inputs(task: Task, thetas, taus) -> tuple[np.ndarray, np.ndarray]:
    """Validates shapes and ranges before anything is traced.

    Returns the inputs as (B, n_params) and (B,) float32 arrays; for a task
    whose ``tau_values`` is (K, k) (a vector task parameter), (B, k).

    Raises:
      ValueError: with what was expected and what came.
    """
    if np.ndim(task.tau_values) == 2:
        return _check_inputs_vector(task, thetas, taus)
    thetas = np.asarray(thetas, dtype=np.float32)
    taus = np.asarray(taus, dtype=np.float32)
    if thetas.ndim == 1:
        thetas = thetas[None]
    taus = np.atleast_1d(taus)
    if thetas.ndim != 2 or thetas.shape[1] != task.n_params:
        raise ValueError(
            f"{task.name}: policy parameters must have shape (B, {task.n_params}), "
            f"got {thetas.shape}"
        )
    if taus.ndim != 1:
        raise ValueError(f"{task.name}: tau must have shape (B,), got {taus.shape}")
    thetas, taus = _pair_batches(task, thetas, taus)
    bad = (
        (taus < task.tau_low - 1e-6)
        | (taus > task.tau_high + 1e-6)
        | ~np.isfinite(taus)
    )
    if np.any(bad):
        raise ValueError(
            f"{task.name}: tau must lie in [{task.tau_low:g}, {task.tau_high:g}] "
            f"{task.units}, got {taus[bad].tolist()}"
        )
    return thetas, taus


def rollout(task, thetas, taus):
    """Eager, checked evaluation: ``task.rollout`` where it has one, else
    ``check_inputs`` and a jitted ``evaluate`` (ValueError for bad inputs)."""
    if hasattr(task, "rollout"):
        return task.rollout(thetas, taus)
    thetas, taus = check_inputs(task, thetas, taus)
    return jax.jit(task.evaluate)(jnp.asarray(thetas), jnp.asarray(taus))


def _pair_batches(task: Task, thetas, taus) -> tuple[np.ndarray, np.ndarray]:
    """One policy or one tau repeated to the other's batch; counts must then
    agree and the policies be finite (the shared part of ``check_inputs``)."""
    if taus.shape[0] == 1 and thetas.shape[0] > 1:
        taus = np.repeat(taus, thetas.shape[0], axis=0)
    if thetas.shape[0] == 1 and taus.shape[0] > 1:
        thetas = np.repeat(thetas, taus.shape[0], axis=0)
    if taus.shape[0] != thetas.shape[0]:
        raise ValueError(
            f"{task.name}: got {thetas.shape[0]} policies but {taus.shape[0]} task "
            "parameters"
        )
    if not np.all(np.isfinite(thetas)):
        raise ValueError(f"{task.name}: policy parameters contain NaN or inf")
    return thetas, taus


def _check_inputs_vector(task: Task, thetas, taus) -> tuple[np.ndarray, np.ndarray]:
    """``check_inputs`` for a k-dimensional tau: (B, P) and (B, k) float32."""
    k = np.shape(task.tau_values)[1]
    thetas = np.asarray(thetas, dtype=np.float32)
    taus = np.asarray(taus, dtype=np.float32)
    if thetas.ndim == 1:
        thetas = thetas[None]
    if taus.ndim == 1:
        taus = taus[None]
    if thetas.ndim != 2 or thetas.shape[1] != task.n_params:
        raise ValueError(
            f"{task.name}: policy parameters must have shape (B, {task.n_params}), "
            f"got {thetas.shape}"
        )
    if taus.ndim != 2 or taus.shape[1] != k:
        raise ValueError(f"{task.name}: tau must have shape (B, {k}), got {taus.shape}")
    thetas, taus = _pair_batches(task, thetas, taus)
    lo = np.asarray(task.tau_low, np.float32)
    hi = np.asarray(task.tau_high, np.float32)
    bad = np.any((taus < lo - 1e-6) | (taus > hi + 1e-6) | ~np.isfinite(taus), axis=1)
    if np.any(bad):
        raise ValueError(
            f"{task.name}: tau must lie in [{lo.tolist()}, {hi.tolist()}] "
            f"{task.units}, got {taus[bad].tolist()}"
        )
    return thetas, taus
