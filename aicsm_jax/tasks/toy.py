"""An analytic contextual task: fast, exactly known, for tests and API examples.

The optimal policy is a known smooth (quadratic) function of the task parameter,
theta*(tau) = a + b u + c u^2 with u the task parameter scaled to [-1, 1]. A
policy's miss distance grows with its distance to theta*(tau), so the task has
the structure the thesis relies on (similar tasks have similar optimal
policies) without a simulator. Rewards follow eqs. (41) and (44).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks.base import RolloutResult, check_inputs, rewards_from


class ToyTask:
    """Quadratic-context task over tau in [tau_low, tau_high].

    Args:
      n_params: policy size P.
      tau_values: evaluation grid (defaults to the ball-in-a-cup grid 29..43 cm).
      seed: seed of the fixed coefficients a, b, c.
      scale: metres of miss per unit of RMS parameter error.
      success_distance: a miss below this (m) is a success.
    """

    def __init__(
        self,
        n_params: int = 8,
        tau_values=None,
        tau0: float | None = None,
        seed: int = 0,
        scale: float = 0.1,
        success_distance: float = 0.03,
    ):
        tau_values = np.arange(29.0, 44.0) if tau_values is None else tau_values
        self.name = "toy"
        self.units = "cm"
        self.tau_values = np.asarray(tau_values, dtype=np.float32)
        self.tau_low = float(self.tau_values.min())
        self.tau_high = float(self.tau_values.max())
        self.tau0 = float(np.median(self.tau_values) if tau0 is None else tau0)
        self.n_params = int(n_params)
        self.scale = float(scale)
        self.success_distance = float(success_distance)
        rng = np.random.default_rng(seed)
        self._coef = rng.normal(size=(3, n_params)).astype(np.float32)
        self._coef[2] *= 0.5
        self._offset = rng.normal(size=n_params).astype(np.float32)
        self._evaluate = jax.jit(self.evaluate)

    def optimum(self, tau: Array) -> Array:
        """(P,) optimal policy for one task parameter."""
        u = 2.0 * (tau - self.tau_low) / (self.tau_high - self.tau_low) - 1.0
        a, b, c = jnp.asarray(self._coef)
        return a + b * u + c * u**2

    def demo_theta(self) -> np.ndarray:
        """(P,) a demonstration: the optimum at tau0 plus a fixed offset."""
        return np.asarray(self.optimum(self.tau0)) + 0.6 * self._offset

    def exploration_std(self) -> np.ndarray:
        return np.full(self.n_params, 0.25, dtype=np.float32)

    def _one(self, theta: Array, tau: Array) -> RolloutResult:
        err = theta - self.optimum(tau)
        dist = self.scale * jnp.sqrt(jnp.mean(err**2))
        sum_v = 10.0 * jnp.mean(jnp.abs(theta))
        r_exp, r_lin = rewards_from(dist, sum_v)
        return RolloutResult(
            r_exp, r_lin, dist, dist < self.success_distance, jnp.isnan(dist)
        )

    def evaluate(self, thetas: Array, taus: Array) -> RolloutResult:
        """Pure: (B, P) policies, (B,) task parameters -> RolloutResult of (B,)."""
        return jax.vmap(self._one)(thetas, taus)

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager front door: checks shapes and ranges, then evaluates."""
        thetas, taus = check_inputs(self, thetas, taus)
        return self._evaluate(jnp.asarray(thetas), jnp.asarray(taus))
