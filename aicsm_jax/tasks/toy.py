"""An analytic contextual task: fast, exactly known, for tests and API examples.

The optimal policy is a known smooth (quadratic) function of the task parameter,
theta*(tau) = a + b u + c u^2 with u the task parameter scaled to [-1, 1]. A
policy's miss distance grows with its distance to theta*(tau), so the task has
the structure the thesis relies on (similar tasks have similar optimal
policies) without a simulator. Rewards follow eqs. (41) and (44).

With a vector task parameter (``tau_values`` of shape (K, k), or ``k`` >= 2
for the default product grid) the optimum is
theta*(tau) = a + sum_j (b_j u_j + c_j u_j^2) + e u_1 u_2 (the cross term for
k >= 2), a quadratic in the k scaled coordinates u_j.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array
from aicsm_jax.tasks.base import RolloutResult, check_inputs, rewards_from
from aicsm_jax.tasks.grid import product_grid
from aicsm_jax.tasks.task_config import TaskConfig, resolve


@dataclasses.dataclass(frozen=True, kw_only=True)
class ToyConfig(TaskConfig):
    """The toy task's knobs. It has no MuJoCo scene: ``impl`` must stay None
    and ``backend="c"`` is refused by ``tasks.load`` (no MuJoCo C path).

    Attributes:
      n_params: policy size P.
      tau_values: evaluation grid, (K,) for a scalar tau or (K, k) for a
        vector one, cm (None: the ball-in-a-cup grid 29..43 cm, or with
        ``k`` >= 2 the product of k copies of 29, 32.5, ..., 43 cm).
      tau0: the initial task parameter, () or (k,), cm (None: the median of
        each column, which lies on the default grids).
      seed: seed of the fixed coefficients a, b, c.
      scale: metres of miss per unit of RMS parameter error.
      success_distance: a miss below this (m) is a success.
      k: dimensions of tau for the default grid; None or 1 is the scalar task
        (inferred from ``tau_values`` when that is given).
    """

    n_params: int = 8
    tau_values: Any = None
    tau0: Any = None
    seed: int = 0
    scale: float = 0.1
    success_distance: float = 0.03
    k: int | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.impl is not None:
            raise ValueError("impl applies to the MuJoCo tasks, not to 'toy'")
        k = self.k
        if k is not None and (int(k) != k or k < 1):
            raise ValueError(f"k must be an integer >= 1, got {k!r}")


def default_config() -> ToyConfig:
    """An 8-parameter scalar task over 29..43 cm (``ToyConfig``'s defaults)."""
    return ToyConfig()


class ToyTask:
    """Quadratic-context task over tau in [tau_low, tau_high].

    Args:
      config: a ``ToyConfig`` (None: ``default_config()``).
      overrides: fields of the config to replace (``ToyTask(n_params=4, k=2)``).
    """

    def __init__(self, config: ToyConfig | None = None, **overrides):
        cfg = resolve(config, default_config, overrides)
        self.task_config = cfg
        n_params, tau_values, tau0, k = cfg.n_params, cfg.tau_values, cfg.tau0, cfg.k
        seed, scale, success_distance = cfg.seed, cfg.scale, cfg.success_distance
        vector = (k is not None and k > 1) or (
            tau_values is not None and np.ndim(tau_values) == 2
        )
        if vector:
            self._init_vector(n_params, tau_values, tau0, seed, scale, k)
            self.success_distance = float(success_distance)
            self._evaluate = jax.jit(self.evaluate)
            return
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

    def _init_vector(self, n_params, tau_values, tau0, seed, scale, k) -> None:
        if tau_values is None:
            tau_values = product_grid(*[np.linspace(29.0, 43.0, 5)] * int(k))
        taus = np.asarray(tau_values, dtype=np.float32)
        if (
            taus.ndim != 2
            or taus.shape[0] < 1
            or (k is not None and taus.shape[1] != k)
        ):
            raise ValueError(
                f"tau_values must have shape (K, {k or 'k'}), got {taus.shape}"
            )
        kd = taus.shape[1]
        self.name = "toy"
        self.units = "cm"
        self.tau_values = taus
        self.tau_low = taus.min(axis=0)
        self.tau_high = taus.max(axis=0)
        if np.any(self.tau_high <= self.tau_low):
            raise ValueError(f"every column of tau_values must vary, got {taus}")
        t0 = np.median(taus, axis=0) if tau0 is None else tau0
        self.tau0 = np.asarray(t0, np.float32)
        if self.tau0.shape != (kd,):
            raise ValueError(f"tau0 must have shape ({kd},), got {self.tau0.shape}")
        self.n_params = int(n_params)
        self.scale = float(scale)
        rng = np.random.default_rng(seed)
        # rows: a, b_1..b_k, c_1..c_k, e (the u_1 u_2 cross term)
        coef = rng.normal(size=(2 + 2 * kd, n_params)).astype(np.float32)
        coef[1 + kd : 1 + 2 * kd] *= 0.5
        coef[-1] *= 0.5 if kd > 1 else 0.0
        self._coef = coef
        self._offset = rng.normal(size=n_params).astype(np.float32)

    def optimum(self, tau: Array) -> Array:
        """(P,) optimal policy for one task parameter, () or (k,)."""
        if np.ndim(self.tau_values) == 2:
            kd = self.tau_values.shape[1]
            lo, hi = jnp.asarray(self.tau_low), jnp.asarray(self.tau_high)
            u = 2.0 * (tau - lo) / (hi - lo) - 1.0  # (k,)
            c = jnp.asarray(self._coef)
            cross = u[0] * u[1] if kd > 1 else 0.0
            return (
                c[0]
                + u @ c[1 : 1 + kd]
                + (u**2) @ c[1 + kd : 1 + 2 * kd]
                + (cross * c[-1])
            )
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
        """Pure: (B, P) policies, (B,) or (B, k) task parameters -> (B,) results."""
        return jax.vmap(self._one)(thetas, taus)

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager front door: checks shapes and ranges, then evaluates."""
        thetas, taus = check_inputs(self, thetas, taus)
        return self._evaluate(jnp.asarray(thetas), jnp.asarray(taus))
