"""The task parameters a learner works on: the evaluation grid tau_eval, tau0's
place in it, and the task range the reward GPs scale their inputs by.

A task with a scalar tau keeps (K,) grids and (U,) task records, and every
expression of the scalar path as it was (bit-identical runs); a vector tau
(k >= 1 columns) goes through the (K, k) path. Only this module tells the two
apart; the learner and its choosers call its methods.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks.protocol import Task


def _task_bound(task: Task, name: str, k: int) -> np.ndarray:
    """A vector task's ``tau_low`` or ``tau_high`` as (k,) float32; checks it."""
    v = np.asarray(getattr(task, name), np.float32)
    if v.shape != (k,):
        raise ValueError(f"{name} must have shape ({k},), got {v.shape}")
    return v


class TaskGrid:
    """tau_eval of a task, checked, with the shape-aware helpers on it.

    Attributes:
      tau_eval: (K,) or (K, k) the task parameters, float32.
      n_tasks: K.
      vector_tau: whether tau is a (k,) vector (False: a scalar).
      tau_dim: k (1 for a scalar tau).
      idx0: the index of tau0 in tau_eval.
      bounds: the task range (low, high): floats, or (k,) float32 arrays.
    """

    def __init__(self, task: Task):
        taus = np.asarray(task.tau_values, dtype=np.float32)
        if taus.ndim not in (1, 2) or taus.shape[0] < 1 or 0 in taus.shape:
            raise ValueError(
                f"tau_values must have shape (K,) or (K, k), got {taus.shape}"
            )
        self.vector_tau = taus.ndim == 2
        self.tau_dim = int(taus.shape[1]) if self.vector_tau else 1
        self.tau_eval = jnp.asarray(taus)  # (K,) or (K, k)
        self.n_tasks = int(taus.shape[0])
        if self.vector_tau:
            self.bounds = (
                _task_bound(task, "tau_low", self.tau_dim),
                _task_bound(task, "tau_high", self.tau_dim),
            )
            tau0 = np.asarray(task.tau0, np.float32)
            if tau0.shape != (self.tau_dim,):
                raise ValueError(
                    f"tau0 must have shape ({self.tau_dim},), got {tau0.shape}"
                )
            idx0 = np.flatnonzero(np.all(np.isclose(taus, tau0), axis=1))
        else:
            self.bounds = (task.tau_low, task.tau_high)
            idx0 = np.flatnonzero(np.isclose(taus, task.tau0))
        if idx0.size != 1:
            raise ValueError(f"tau0 = {task.tau0} must be one of tau_values {taus}")
        self.idx0 = int(idx0[0])

    def csm_bounds(self) -> tuple:
        """The task range as the CSM's config takes it (hashable)."""
        if self.vector_tau:
            return tuple(self.bounds[0].tolist()), tuple(self.bounds[1].tolist())
        return float(self.bounds[0]), float(self.bounds[1])

    def scaled(self, tau: Array) -> Array:
        """Task parameter scaled to [-1, 1] (inputs of the reward GPs).

        Per dimension for a vector tau (..., k).
        """
        if self.vector_tau:
            lo, hi = jnp.asarray(self.bounds[0]), jnp.asarray(self.bounds[1])
        else:
            lo, hi = self.bounds
        return 2.0 * (tau - lo) / (hi - lo) - 1.0

    def tau_vector(self, tau: Array) -> Array:
        """One task parameter, () or (k,), as the (k,) vector the CSM takes."""
        return tau if self.vector_tau else tau[None]

    def as_grid(self, taus: Array) -> Array:
        """Task parameters, (n,) or (n, k), as the (n, k) grid the GPs take."""
        return taus if self.vector_tau else taus[:, None]

    def repeat(self, tau: Array, n: int) -> Array:
        """One task parameter for a batch of n rollouts: (n,) or (n, k)."""
        if self.vector_tau:
            return jnp.broadcast_to(tau, (n, self.tau_dim))
        return jnp.full((n,), tau)

    def time_input(self, tau: Array, t: Array) -> Array:
        """(k + 1,) the spatio-temporal GP's input: tau scaled, then time t."""
        if self.vector_tau:
            return jnp.concatenate([self.scaled(tau), t.astype(jnp.float32)[None]])
        return jnp.stack([self.scaled(tau), t.astype(jnp.float32)])
