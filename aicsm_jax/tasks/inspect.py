"""Looking inside an arm task's physics: the entry points of the tools.

A task's public face is ``plan`` / ``evaluate`` / ``rollout`` (``protocol``);
benchmarks, parity checks and capacity scans need more: one physics stage
alone, the control sequences of a batch, the raw recorded states, the cached
MuJoCo C models and initial states. They live here, as functions of a task
(an ``arm_task.ArmTask``, or the ``c_backend.CTask`` wrapping one), so the
task class stays the three stages and their front doors, and a tool's reach
into a task is written in one place.

Every function returns what the task's own physics computes, bit for bit
(``tests/test_mjx_parity.py``, ``tests/test_c_backend.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks.base import check_inputs
from aicsm_jax.tasks.physics import Trajectory


def controls(task, thetas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Control sequences of a batch of policies (B, P), as ``evaluate`` plans them.

    Returns ctrl (B, n_control, nu) float64, the plan's diagnostic (B,) (the
    IK error or the joint-limit excess) and whether the plan is finite (B,).
    """
    thetas, _ = check_inputs(task, thetas, task.tau0)
    plan = task._plan_batch(jnp.asarray(thetas))
    return (
        np.asarray(plan.ctrl, float),
        np.asarray(plan.diagnostic),
        np.asarray(plan.ok),
    )


def simulate_ctrl_c(task, ctrl, taus, n_threads: int | None = None) -> dict:
    """MuJoCo C rollouts of control sequences ctrl (B, n_control, nu).

    Each control is held for one control period from the task's initial state
    for each tau (task units). Returns numpy ``qpos``, ``qvel`` and
    ``sensordata`` (B, T, n) after every control period.
    """
    return task._c.simulate(ctrl, taus, n_threads)._asdict()


def simulate_c(task, thetas, taus, n_threads: int | None = None) -> dict:
    """MuJoCo C rollouts (``mujoco.rollout``) of the same plans as ``evaluate``.

    Returns the arrays of ``simulate_ctrl_c`` plus the plan's diagnostic (named
    by the task's ``plan_diagnostic``) and ``plan_ok`` (B,).
    """
    thetas, taus = check_inputs(task, thetas, taus)
    ctrl, diag, ok = controls(task, thetas)
    out = simulate_ctrl_c(task, ctrl, taus, n_threads)
    return dict(out, **{task.plan_diagnostic: diag}, plan_ok=ok)


def physics_c(task, ctrl, taus) -> Trajectory:
    """The MuJoCo C callback's work alone (numpy in, float32 numpy out, no JAX
    call) for ctrl (..., T, nu) and taus (...)."""
    return task._c._callback(ctrl, taus)


def physics_mjx(task, ctrl: Array, taus: Array) -> Trajectory:
    """Pure, jittable: the MJX physics stage alone (no plan, no score) for ctrl
    (B, T, nu) and taus (B,) or (B, k), every world in one vmap; the
    counterpart of ``physics_c`` for benchmarks and parity checks."""
    task._mjx.reserve(ctrl.shape[0])

    def one(u, tau):
        world = task.world(tau)
        return task._mjx.run(u, task.model_fields(world), *task.initial_state(world))

    return jax.vmap(one)(ctrl, taus)


def trajectory_mjx(task, theta, tau: float) -> dict:
    """MJX run of one policy: numpy ``qpos`` (T, nq), ``qvel`` (T, nv) and
    ``sensordata`` (T, ns) after every control period, as ``simulate_c``."""
    thetas, taus = check_inputs(task, theta, tau)
    traj = task._trajectory_jit(jnp.asarray(thetas[0]), jnp.asarray(taus[0]))
    return {k: np.asarray(v) for k, v in traj._asdict().items()}


def initial_state_c(task, tau: float) -> np.ndarray:
    """The full-physics MuJoCo state at t = 0 for tau (a copy of the cached one)."""
    return task._c.rollout.state0(tau).copy()


def c_models(task):
    """The task's cache of MuJoCo C models, one per rounded tau (an LRU mapping
    with ``maxsize``)."""
    return task._c.models


def c_rollout(task):
    """The task's ``c_rollout.CRollout``: its ``mujoco.rollout`` thread pool,
    ``MjData`` and initial states, kept for the task's life."""
    return task._c.rollout


def mjx_model(task):
    """The MJX model the task's MJX physics stage runs."""
    return task._mjx.model
