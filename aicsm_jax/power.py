"""PoWER for episodic returns (thesis 3.2.2, Algorithm 1; Kober & Peters).

One iteration: sample N policies ``theta_i = theta + eps_i`` with
``eps_i ~ N(0, diag(sigma^2))`` (line 2), run them to get one return each
(line 3: for an episodic task Q-hat of the first step is the return), keep the
best ``n_best`` rollouts of all iterations so far (line 4, the importance
sampler), and move to their return-weighted mean (line 5):

    theta_new = theta + sum_i R_i (theta_i - theta) / sum_i R_i.

Choices (each one a resolved ambiguity of the thesis text):

* The importance sampler ranks every rollout ever made, not only the N of this
  iteration (as Kober & Peters' reference code does); ``reuse=False`` ranks
  only this iteration's N. The memory is a
  fixed-capacity keep-best buffer of M rollouts, sorted by return, best first;
  on a tie the newer rollout ranks first. Only its first ``n_best`` entries enter
  the update; a larger M only keeps more history for inspection.
* eps_i in line 5 is taken relative to the current theta (theta_i - theta), so
  stored rollouts of older iterations are reused as absolute parameters.
* Returns must be non-negative (use the eq. (41) form, exp-shaped, not eq. (44)).
  ``update`` rejects negative, NaN or infinite returns with a ValueError when
  they are concrete; under ``jit``/``vmap``/``scan`` they cannot be checked, and
  are sanitised instead: negative values are clipped to 0 and non-finite ones set
  to 0, so such a rollout gets zero weight.
* If the weights of the best rollouts sum to 0, theta is kept.
* sigma decays multiplicatively each update, ``max(sigma * sigma_decay,
  min_sigma)``; ``sigma_decay = 1`` keeps it fixed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array

# The importance sampler's default size: the best 3 of the ranked rollouts.
# Chosen by the ablation in docs/thesis_ambiguities.md ("PoWER's importance
# sampler"): against the best 10 it raised the ball-in-a-cup success area by
# 0.18 on seeds 0-15 and again on seeds 1000-1015. Results made before the
# change used 10 and record it in their studies' specs.
DEFAULT_N_BEST = 3


def default_n_best(n_rollouts: int) -> int:
    """The sampler size where none is given: ``min(n_rollouts, DEFAULT_N_BEST)``."""
    return min(int(n_rollouts), DEFAULT_N_BEST)


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True, kw_only=True)
class PowerConfig:
    """Shape-fixing PoWER settings (static under jit; fields are keyword-only).

    Attributes:
      n_params: P, size of theta.
      n_rollouts: N, rollouts sampled per iteration.
      n_best: rollouts the update uses (importance sampler).
      memory: M, capacity of the keep-best rollout memory, >= n_best.
      reuse: True ranks the rollouts of all iterations so far (the memory);
        False only this iteration's N ("best n << N per iteration", the
        thesis's wording; the memory then holds only the last iteration).
      sigma_decay: factor applied to sigma after every update, > 0.
      min_sigma: floor of sigma after decay, >= 0.
    """

    n_params: int
    n_rollouts: int = 10
    n_best: int = DEFAULT_N_BEST
    memory: int = 200
    sigma_decay: float = 1.0
    min_sigma: float = 0.0
    reuse: bool = True

    def __post_init__(self):
        for name in ("n_params", "n_rollouts", "n_best", "memory"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise TypeError(f"{name} must be an int, got {v!r}")
            if v < 1:
                raise ValueError(f"{name} must be >= 1, got {v}")
        if not isinstance(self.reuse, bool):
            raise TypeError(f"reuse must be a bool, got {self.reuse!r}")
        if not self.reuse and self.n_best > self.n_rollouts:
            raise ValueError(
                f"without reuse n_best must be <= n_rollouts, got "
                f"n_best={self.n_best}, n_rollouts={self.n_rollouts}"
            )
        if self.n_best > self.memory:
            raise ValueError(
                f"n_best must be <= memory, got n_best={self.n_best}, "
                f"memory={self.memory}"
            )
        if not (math.isfinite(self.sigma_decay) and self.sigma_decay > 0):
            raise ValueError(f"sigma_decay must be > 0, got {self.sigma_decay!r}")
        if not (math.isfinite(self.min_sigma) and self.min_sigma >= 0):
            raise ValueError(f"min_sigma must be >= 0, got {self.min_sigma!r}")


class PowerState(NamedTuple):
    """PoWER's carried state; memory rows are sorted by return, best first."""

    theta: Array  # (P,) current mean policy
    sigma: Array  # (P,) exploration std per parameter
    mem_theta: Array  # (M, P) absolute parameters of the stored rollouts
    mem_return: Array  # (M,) their returns, >= 0
    mem_valid: Array  # (M,) bool, which rows hold a rollout
    iteration: Array  # () int32, updates done


def _is_traced(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def _check_shape(name: str, x, want: tuple[int, ...]) -> None:
    got = jnp.shape(x)
    if got != want:
        raise ValueError(f"{name} must have shape {want}, got {got}")


def _check_state(cfg: PowerConfig, state: PowerState) -> None:
    p, m = cfg.n_params, cfg.memory
    want = {
        "theta": (p,),
        "sigma": (p,),
        "mem_theta": (m, p),
        "mem_return": (m,),
        "mem_valid": (m,),
        "iteration": (),
    }
    for name, shape in want.items():
        _check_shape(f"state.{name}", getattr(state, name), shape)


def check_returns(returns) -> np.ndarray:
    """Returns the concrete returns as an array, or raises ValueError.

    PoWER weights rollouts by their returns, so they must be finite and >= 0.
    """
    r = np.asarray(returns)
    if not np.all(np.isfinite(r)):
        raise ValueError(f"returns must be finite, got {r[~np.isfinite(r)][:5]}")
    if np.any(r < 0):
        raise ValueError(
            "PoWER needs non-negative returns (eq. 41 form, e.g. exp of eq. 44), "
            f"got min {r.min()}"
        )
    return r


def init(cfg: PowerConfig, theta0: Array, sigma0: float | Array) -> PowerState:
    """Returns a state at theta0 with exploration std sigma0 and empty memory.

    Args:
      cfg: static settings.
      theta0: (P,) initial policy, e.g. DMP weights fitted to a demonstration.
      sigma0: () or (P,) exploration std, > 0.
    """
    _check_shape("theta0", theta0, (cfg.n_params,))
    if jnp.shape(sigma0) not in ((), (cfg.n_params,)):
        raise ValueError(
            f"sigma0 must be a scalar or have shape ({cfg.n_params},), "
            f"got {jnp.shape(sigma0)}"
        )
    if not _is_traced(sigma0):
        s = np.asarray(sigma0)
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError(f"sigma0 must be finite and > 0, got {sigma0}")
    theta = jnp.asarray(theta0)
    theta = theta.astype(jnp.result_type(theta.dtype, jnp.float32))
    sigma = jnp.broadcast_to(jnp.asarray(sigma0, theta.dtype), theta.shape)
    m = cfg.memory
    return PowerState(
        theta=theta,
        sigma=sigma,
        mem_theta=jnp.zeros((m, cfg.n_params), theta.dtype),
        mem_return=jnp.zeros((m,), theta.dtype),
        mem_valid=jnp.zeros((m,), bool),
        iteration=jnp.zeros((), jnp.int32),
    )


def clear_memory(state: PowerState) -> PowerState:
    """Returns state with the rollout memory emptied (theta, sigma kept).

    For when the returns of stored rollouts no longer apply (a new task).
    """
    return state._replace(
        mem_return=jnp.zeros_like(state.mem_return),
        mem_valid=jnp.zeros_like(state.mem_valid),
    )


def sample(key: Array, cfg: PowerConfig, state: PowerState) -> Array:
    """Returns (N, P) exploratory policies theta + eps, eps ~ N(0, sigma^2).

    Algorithm 1, line 2 (one eps per rollout, constant over the episode).
    """
    _check_state(cfg, state)
    eps = jax.random.normal(key, (cfg.n_rollouts, cfg.n_params), state.theta.dtype)
    return state.theta + state.sigma * eps


def update(
    cfg: PowerConfig, state: PowerState, thetas: Array, returns: Array
) -> PowerState:
    """Stores N rollouts and moves theta to the return-weighted best ones.

    Algorithm 1, lines 4-5. Concrete returns are checked (non-negative, finite);
    traced ones are clipped to 0 where negative or non-finite (module docstring).

    Args:
      cfg: static settings.
      state: current state.
      thetas: (N, P) absolute parameters of the rollouts, e.g. from ``sample``.
      returns: (N,) their returns, >= 0.

    Returns:
      The new state: memory updated, theta moved, sigma decayed, iteration + 1.
    """
    _check_state(cfg, state)
    _check_shape("thetas", thetas, (cfg.n_rollouts, cfg.n_params))
    _check_shape("returns", returns, (cfg.n_rollouts,))
    if not _is_traced(returns):
        check_returns(returns)
    return _update(cfg, state, thetas, returns)


@jax.jit
def _update(
    cfg: PowerConfig, state: PowerState, thetas: Array, returns: Array
) -> PowerState:
    dtype = state.theta.dtype
    thetas = jnp.asarray(thetas, dtype)
    r = jnp.asarray(returns, dtype)
    r = jnp.where(jnp.isfinite(r), jnp.maximum(r, 0.0), 0.0)

    # Line 4: keep the best M of memory and the new rollouts (new ones first, so
    # they win ties under the stable sort).
    cand_theta = jnp.concatenate([thetas, state.mem_theta])
    cand_return = jnp.concatenate([r, state.mem_return])
    old_valid = state.mem_valid if cfg.reuse else jnp.zeros_like(state.mem_valid)
    cand_valid = jnp.concatenate([jnp.ones_like(r, bool), old_valid])
    rank_key = jnp.where(cand_valid, cand_return, -jnp.inf)
    order = jnp.argsort(-rank_key, stable=True)[: cfg.memory]
    mem_theta = cand_theta[order]
    mem_return = cand_return[order]
    mem_valid = cand_valid[order]

    # Line 5 over the best n_best valid rollouts, returns as weights.
    w = jnp.where(mem_valid[: cfg.n_best], mem_return[: cfg.n_best], 0.0)
    total = jnp.sum(w)
    eps = mem_theta[: cfg.n_best] - state.theta
    step = (w @ eps) / jnp.where(total > 0, total, 1.0)
    theta = jnp.where(total > 0, state.theta + step, state.theta)

    sigma = jnp.maximum(state.sigma * cfg.sigma_decay, cfg.min_sigma).astype(dtype)
    return PowerState(
        theta=theta,
        sigma=sigma,
        mem_theta=mem_theta,
        mem_return=mem_return,
        mem_valid=mem_valid,
        iteration=state.iteration + 1,
    )


def iterate(
    key: Array,
    cfg: PowerConfig,
    state: PowerState,
    return_fn: Callable[[Array], Array],
) -> tuple[PowerState, Array]:
    """One PoWER iteration: sample, evaluate, update. Scannable.

    Args:
      key: PRNG key for the exploration noise.
      cfg: static settings.
      state: current state.
      return_fn: pure function (N, P) policies -> (N,) non-negative returns.

    Returns:
      (new state, (N,) returns of this iteration's rollouts).
    """
    thetas = sample(key, cfg, state)
    returns = return_fn(thetas)
    return update(cfg, state, thetas, returns), returns
