"""Our tasks for other tools: an evosax ``Problem`` and a Gymnasium ``Env``.

- :class:`TaskProblem`: policies of a task at one task parameter as an evosax
  problem, so that any evosax strategy can search them (evosax minimises: the
  fitness is minus the task's reward). Needs the ``es`` extra (evosax).
- :class:`TaskEnv`: a task as a Gymnasium environment of one-step episodes.
  ``reset`` picks a task parameter (``options={"tau": ...}`` or drawn uniformly
  from its range with the env's seed); the observation is that task parameter,
  the action a whole policy parameter vector (P,), and ``step`` runs one
  rollout and ends the episode with the task's reward. Built on the MuJoCo C
  backend by default (one rollout at a time is what the CPU does well). Needs
  the ``gym`` extra (gymnasium).

Both take a task as :func:`aicsm_jax.load_task` does: a built-in name, a
``"package.module:factory"`` or a task object.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks import TASK_NAMES, load_task
from aicsm_jax.tasks.base import check_inputs, rollout
from aicsm_jax.tasks.protocol import RESULT_FIELDS

REWARDS = ("reward_exp", "reward_lin")
MUJOCO_TASKS = tuple(n for n in TASK_NAMES if n != "toy")

try:
    from evosax.problems.problem import Problem as _Problem
    from evosax.problems.problem import State as ProblemState
except ImportError:  # the es extra is optional; TaskProblem says so when made
    _Problem, ProblemState = object, None

try:
    import gymnasium as _gym
except ImportError:  # the gym extra is optional; TaskEnv says so when made
    _gym = None


def _check_reward(reward: str) -> str:
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    return reward


def _one_tau(task, tau) -> np.ndarray:
    """``tau`` checked against the task's range: () or (k,) float32."""
    _, taus = check_inputs(task, np.asarray(task.demo_theta())[None], [tau])
    return taus[0]


class TaskProblem(_Problem):
    """An evosax problem: policies of ``task`` at task parameter ``tau``;
    fitness = minus the reward (evosax minimises).

    A solution is a (P,) vector. With ``scaled=True`` (the default) it is
    ``y = (theta - theta0) / sigma0``, the task's start policy ``theta0 =
    demo_theta()`` and exploration std ``sigma0 = exploration_std()``, so
    y = 0 is the demonstration and a strategy's unit step explores as PoWER
    does (the space ``aicsm_jax.policy_search`` searches; the built-in tasks'
    stds span two orders of magnitude, too wide for one isotropic step in
    theta). With ``scaled=False`` it is theta itself. :meth:`theta` maps
    solutions to policies.

    ``eval(key, solutions (N, P), state)`` returns the (N,) fitness, the state
    with its counter advanced, and the rollouts' ``reward_exp``,
    ``reward_lin``, ``distance``, ``success`` and ``diverged`` (each (N,)) as
    metrics. ``sample(key)`` draws the start policy plus exploration noise.

    Args:
      task: a task (name, factory or object; :func:`aicsm_jax.load_task`).
      tau: the task parameter, in the task's range and units.
      reward: ``"reward_exp"`` (eq. 41) or ``"reward_lin"`` (eq. 44).
      scaled: search y (above) rather than theta.
      **task_kwargs: for a task given by name or factory (``backend="c"``, ...).
    """

    def __init__(
        self,
        task,
        tau,
        reward: str = "reward_exp",
        scaled: bool = True,
        **task_kwargs,
    ):
        if ProblemState is None:
            raise ImportError(
                "TaskProblem needs evosax, which is not installed: "
                "pip install 'aicsm-jax[es]'"
            )
        self.task = load_task(task, **task_kwargs)
        self.tau = _one_tau(self.task, tau)
        self.reward = _check_reward(reward)
        self.theta0 = jnp.asarray(self.task.demo_theta(), jnp.float32)
        self.sigma0 = jnp.asarray(self.task.exploration_std(), jnp.float32)
        self.scaled = bool(scaled)
        if self.scaled and not bool(jnp.all(self.sigma0 > 0)):
            raise ValueError(
                f"scaled=True needs exploration_std() > 0 everywhere; task "
                f"{self.task.name} has zeros there: pass scaled=False"
            )

    def theta(self, solutions: Array) -> Array:
        """(..., P) policies of (..., P) solutions."""
        y = jnp.asarray(solutions, jnp.float32)
        return self.theta0 + self.sigma0 * y if self.scaled else y

    @property
    def num_dims(self) -> int:
        return int(self.task.n_params)

    @partial(jax.jit, static_argnames=("self",))
    def init(self, key: Array):
        return ProblemState(counter=0)

    @partial(jax.jit, static_argnames=("self",))
    def eval(self, key: Array, solutions: Array, state) -> tuple[Array, Any, dict]:
        P = self.num_dims
        if solutions.ndim != 2 or solutions.shape[1] != P:
            raise ValueError(
                f"solutions must have shape (N, {P}) for task {self.task.name}, "
                f"got {solutions.shape}"
            )
        n = solutions.shape[0]
        taus = jnp.broadcast_to(jnp.asarray(self.tau), (n, *self.tau.shape))
        res = self.task.evaluate(self.theta(solutions), taus)
        metrics = {f: getattr(res, f) for f in RESULT_FIELDS}
        fitness = -getattr(res, self.reward)
        return fitness, state.replace(counter=state.counter + 1), metrics

    @partial(jax.jit, static_argnames=("self",))
    def sample(self, key: Array) -> Array:
        z = jax.random.normal(key, self.theta0.shape)
        return z if self.scaled else self.theta0 + self.sigma0 * z


class TaskEnv(_gym.Env if _gym is not None else object):
    """A task as a Gymnasium environment: one episode is one rollout.

    Observation: the task parameter, (k,) float32 in [tau_low, tau_high]
    (k = 1 for a scalar task parameter). Action: a policy parameter vector
    (P,) float32 (unbounded; the task's ``demo_theta()`` is its start policy).
    Reward: the rollout's ``reward`` (eq. 41 form by default). Every step
    terminates the episode; ``info`` holds the rollout's ``distance`` (m),
    ``success``, ``diverged`` and both rewards.

    Args:
      task: a task (name, factory or object; :func:`aicsm_jax.load_task`).
      backend: ``"c"`` (MuJoCo C) or ``"mjx"``; None: MuJoCo C for a built-in
        MuJoCo task given by name, the task's own otherwise (the toy task has
        no physics).
      reward: ``"reward_exp"`` (eq. 41, in [0, 1]) or ``"reward_lin"`` (eq. 44).
      **task_kwargs: for a task given by name or factory (``horizon=``, ...).
    """

    metadata: dict = {"render_modes": []}

    def __init__(
        self,
        task="ball_in_cup",
        backend: str | None = None,
        reward: str = "reward_exp",
        **kw,
    ):
        if _gym is None:
            raise ImportError(
                "TaskEnv needs gymnasium, which is not installed: "
                "pip install 'aicsm-jax[gym]'"
            )
        if backend is None and task in MUJOCO_TASKS:
            backend = "c"
        if backend is not None:
            kw["backend"] = backend
        self.task = load_task(task, **kw)
        self.reward = _check_reward(reward)
        lo = np.atleast_1d(np.asarray(self.task.tau_low, np.float32))
        hi = np.atleast_1d(np.asarray(self.task.tau_high, np.float32))
        self._scalar = np.ndim(self.task.tau_values) == 1
        self.observation_space = _gym.spaces.Box(lo, hi, dtype=np.float32)
        P = int(self.task.n_params)
        self.action_space = _gym.spaces.Box(-np.inf, np.inf, (P,), np.float32)
        self._tau: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts an episode at ``options["tau"]``, or at a task parameter drawn
        uniformly from the task's range; returns (tau (k,), info)."""
        super().reset(seed=seed)
        space = self.observation_space
        if options is not None and "tau" in options:
            tau = _one_tau(self.task, options["tau"])
        else:
            tau = self.np_random.uniform(space.low, space.high).astype(np.float32)
            tau = tau[0] if self._scalar else tau
        self._tau = np.atleast_1d(np.asarray(tau, np.float32))
        return self._tau.copy(), {"tau": self._tau.copy()}

    def step(self, action):
        """Rolls out the policy ``action`` (P,) at the episode's task parameter;
        returns (tau, reward, terminated=True, truncated=False, info)."""
        if self._tau is None:
            raise RuntimeError("call reset() before step()")
        theta = np.asarray(action, np.float32)
        if theta.shape != self.action_space.shape:
            raise ValueError(
                f"the action must be a policy of shape {self.action_space.shape}, "
                f"got {theta.shape}"
            )
        tau = self._tau[0] if self._scalar else self._tau
        res = rollout(self.task, theta[None], np.asarray(tau)[None])
        info = {f: np.asarray(getattr(res, f))[0].item() for f in RESULT_FIELDS}
        reward = float(info[self.reward])
        return self._tau.copy(), reward, True, False, info
