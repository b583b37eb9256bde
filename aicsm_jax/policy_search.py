"""Episodic policy search behind one interface: PoWER or an evolution strategy.

A method is a static, hashable config; four pure functions drive it, each
jit-, vmap- and scan-able:

    state = init(cfg, theta0, sigma0)             # theta0 (P,), sigma0 () or (P,)
    thetas = sample(key, cfg, state)              # (N, P) policies to roll out
    state = update(cfg, state, thetas, rewards)   # rewards (N,), eq. (41), >= 0
    theta = mean(state)                           # (P,) the policy it stands for

Methods (``NAMES``; ``config(name, power_cfg)`` builds one):

* ``"power"``: PoWER, Algorithm 1 (``aicsm_jax.power``; the config is a
  ``power.PowerConfig`` and the functions are ``power``'s own, so its runs are
  bit for bit those of ``power.init / sample / update``). ``mean`` is theta.
* ``"sep_cma_es"``, ``"cma_es"``, ``"pgpe"``: evolution strategies of evosax
  (Sep-CMA-ES, Ros & Hansen 2008; CMA-ES, Hansen 2016; PGPE, Sehnke et al.
  2010), population N. ``mean`` is the search distribution's mean.

The evolution strategies, as we set them up:

* Fitness. evosax minimises; it is given ``-R``, minus the eq. (41) reward
  (the same non-negative reward PoWER weights its rollouts by). All three
  methods use only the ranks of the fitness in a population (CMA-ES's
  recombination weights, PGPE's centred ranks), so any strictly decreasing
  function of the reward (``-log R``, i.e. eq. 44, included) gives the same run.
  A non-finite reward ranks last (NaN fitness; evosax ranks it worst).
* Start and exploration. Each searches the scaled space
  ``y = (theta - theta0) / sigma0`` from y = 0 with unit step size (CMA-ES:
  sigma = 1, C = I; PGPE: std = 1 per coordinate). So the first population is
  ``theta0 + sigma0 * z``, z ~ N(0, I): the distribution of PoWER's first
  exploration (PGPE draws it in antithetic pairs), with a per-parameter sigma0
  (a task's ``exploration_std()``) for every method, and CMA-ES adapts its
  covariance relative to it.
* PGPE's mean moves by plain gradient steps (``optax.sgd``, learning rate
  ``pgpe_lr``) along its estimate from centred ranks; a step scales with
  PGPE's std, so it shrinks as the std does. evosax's default, ClipUp, moves
  at a fixed speed: on the 40-D quadratic of the tests, with its speed scaled
  to sigma0, it circled the optimum about as far away as it started
  (docs/design.md, "Policy search").
* The learner restarts a method at every task block (``init`` from the CSM's
  policy), as Algorithm 2 restarts PoWER: evolution paths, step sizes and
  PGPE's stds do not carry across tasks.

evosax is an optional dependency (the ``es`` extra); choosing an evolution
strategy without it raises ImportError naming the extra.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from aicsm_jax import power
from aicsm_jax._types import Array

ES_NAMES = ("sep_cma_es", "cma_es", "pgpe")
NAMES = ("power", *ES_NAMES)


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True, kw_only=True)
class ESConfig:
    """Shape-fixing settings of an evosax evolution strategy (static under jit).

    Attributes:
      algorithm: ``"sep_cma_es"``, ``"cma_es"`` or ``"pgpe"``.
      n_params: P, size of theta.
      n_rollouts: N, the population per update (>= 2; even for PGPE, which
        samples antithetic pairs).
      pgpe_lr: learning rate of PGPE's mean (a gradient step in y, the space
        scaled by sigma0), > 0.
      pgpe_std_lr: PGPE's learning rate of its per-coordinate std (evosax's
        default).
    """

    algorithm: str
    n_params: int
    n_rollouts: int
    pgpe_lr: float = 2.0
    pgpe_std_lr: float = 0.1

    def __post_init__(self):
        if self.algorithm not in ES_NAMES:
            raise ValueError(
                f"algorithm must be one of {ES_NAMES}, got {self.algorithm!r}"
            )
        for name in ("n_params", "n_rollouts"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise TypeError(f"{name} must be an int, got {v!r}")
        if self.n_params < 1:
            raise ValueError(f"n_params must be >= 1, got {self.n_params}")
        if self.n_rollouts < 2:
            raise ValueError(
                f"{self.algorithm} needs n_rollouts >= 2, got {self.n_rollouts}"
            )
        if self.algorithm == "pgpe" and self.n_rollouts % 2:
            raise ValueError(
                f"pgpe samples antithetic pairs: n_rollouts must be even, got "
                f"{self.n_rollouts}"
            )
        for name in ("pgpe_lr", "pgpe_std_lr"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")


class ESState(NamedTuple):
    """An evolution strategy's carried state; it searches
    y = (theta - center) / scale."""

    center: Array  # (P,) theta0 of init
    scale: Array  # (P,) sigma0 of init, > 0
    es: Any  # evosax's state over y (a flax struct; its mean is (P,))

    @property
    def theta(self) -> Array:
        """(P,) the search distribution's mean, in policy parameters."""
        return self.center + self.scale * self.es.mean


PolicySearchConfig = power.PowerConfig | ESConfig
PolicySearchState = power.PowerState | ESState


def config(name: str, power_cfg: power.PowerConfig, **es_kw) -> PolicySearchConfig:
    """The config of method ``name`` with the sizes (P, N) of ``power_cfg``.

    Args:
      name: one of ``NAMES``.
      power_cfg: PoWER's settings; returned as they are for ``"power"``; an
        evolution strategy takes its ``n_params`` and ``n_rollouts`` (its
        n_best, memory, reuse and sigma decay are PoWER's own).
      es_kw: further ``ESConfig`` fields.

    Raises:
      ValueError for an unknown name; ImportError for an evolution strategy
      when evosax is not installed.
    """
    if name == "power":
        return power_cfg
    if name not in ES_NAMES:
        raise ValueError(f"policy_search must be one of {NAMES}, got {name!r}")
    cfg = ESConfig(
        algorithm=name,
        n_params=power_cfg.n_params,
        n_rollouts=power_cfg.n_rollouts,
        **es_kw,
    )
    _algorithm(cfg)  # fail here, before tracing, when evosax is missing
    return cfg


def check_name(name: str, n_rollouts: int) -> None:
    """Raises ValueError when ``name`` is no method or cannot take N rollouts."""
    if name not in NAMES:
        raise ValueError(f"policy_search must be one of {NAMES}, got {name!r}")
    if name in ES_NAMES:
        ESConfig(algorithm=name, n_params=1, n_rollouts=n_rollouts)


@functools.cache
def _algorithm(cfg: ESConfig):
    """The evosax strategy object of ``cfg`` (one per config: its jitted methods
    take it as a static argument, so the same object means no recompilation)."""
    try:
        import evosax.algorithms as ea
    except ImportError as e:
        raise ImportError(
            f"policy_search={cfg.algorithm!r} needs evosax, which is not installed: "
            "pip install 'aicsm-jax[es]' (or pip install evosax)"
        ) from e
    # Built eagerly even when first asked for inside a trace: the object keeps
    # arrays, which must not be tracers.
    with jax.ensure_compile_time_eval():
        solution = jnp.zeros(cfg.n_params, jnp.float32)
        n = cfg.n_rollouts
        if cfg.algorithm == "sep_cma_es":
            return ea.Sep_CMA_ES(population_size=n, solution=solution)
        if cfg.algorithm == "cma_es":
            return ea.CMA_ES(population_size=n, solution=solution)
        return ea.PGPE(
            population_size=n, solution=solution, optimizer=optax.sgd(cfg.pgpe_lr)
        )


def _params(cfg: ESConfig):
    params = _algorithm(cfg).default_params
    if cfg.algorithm == "pgpe":
        params = params.replace(std_init=1.0, std_lr=cfg.pgpe_std_lr)
    return params


# The seed of the key that evosax's tell (for its metrics) and ``_sync``'s ask
# take; the population that ask draws with it is discarded.
_KEY0 = 0


def _strong(tree):
    """Drops weak types, so that states from init and update have one type."""
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.asarray(x).dtype), tree)


def _sync(cfg: ESConfig, es_state):
    """evosax's state as its ask leaves it (CMA-ES: eigenbasis of C), so that
    ``sample`` needs not return a state and ``update`` sees the same basis."""
    _, es_state = _algorithm(cfg).ask(jax.random.PRNGKey(_KEY0), es_state, _params(cfg))
    return _strong(es_state)


def _check_theta_sigma(n_params: int, theta0, sigma0) -> None:
    if jnp.shape(theta0) != (n_params,):
        raise ValueError(
            f"theta0 must have shape ({n_params},), got {jnp.shape(theta0)}"
        )
    if jnp.shape(sigma0) not in ((), (n_params,)):
        raise ValueError(
            f"sigma0 must be a scalar or have shape ({n_params},), "
            f"got {jnp.shape(sigma0)}"
        )
    if not isinstance(sigma0, jax.core.Tracer):
        s = np.asarray(sigma0)
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError(f"sigma0 must be finite and > 0, got {sigma0}")


def init(cfg: PolicySearchConfig, theta0: Array, sigma0: float | Array):
    """Returns a method's state at theta0 with exploration std sigma0.

    Args:
      cfg: a ``power.PowerConfig`` or an ``ESConfig``.
      theta0: (P,) start policy.
      sigma0: () or (P,) exploration std, > 0.
    """
    if isinstance(cfg, power.PowerConfig):
        return power.init(cfg, theta0, sigma0)
    _check_theta_sigma(cfg.n_params, theta0, sigma0)
    center = jnp.asarray(theta0, jnp.float32)
    scale = jnp.broadcast_to(jnp.asarray(sigma0, jnp.float32), center.shape)
    alg = _algorithm(cfg)
    es_state = alg.init(
        jax.random.PRNGKey(_KEY0), jnp.zeros(cfg.n_params, jnp.float32), _params(cfg)
    )
    return ESState(center=center, scale=scale, es=_sync(cfg, es_state))


def sample(key: Array, cfg: PolicySearchConfig, state) -> Array:
    """Returns (N, P) policies to roll out, drawn with ``key``."""
    if isinstance(cfg, power.PowerConfig):
        return power.sample(key, cfg, state)
    y, _ = _algorithm(cfg).ask(key, state.es, _params(cfg))
    return state.center + state.scale * y


def update(cfg: PolicySearchConfig, state, thetas: Array, rewards: Array):
    """Returns the state after N rollouts ``thetas`` (N, P) got ``rewards`` (N,).

    The rewards are eq. (41)'s, >= 0. PoWER checks concrete ones (non-negative,
    finite) and zeroes bad traced ones (``power.update``); an evolution
    strategy checks concrete ones for finiteness and ranks non-finite traced
    ones last (its fitness is ``-rewards``, module docstring).
    """
    if isinstance(cfg, power.PowerConfig):
        return power.update(cfg, state, thetas, rewards)
    n, p = cfg.n_rollouts, cfg.n_params
    if jnp.shape(thetas) != (n, p):
        raise ValueError(f"thetas must have shape {(n, p)}, got {jnp.shape(thetas)}")
    if jnp.shape(rewards) != (n,):
        raise ValueError(f"rewards must have shape {(n,)}, got {jnp.shape(rewards)}")
    if not isinstance(rewards, jax.core.Tracer):
        r = np.asarray(rewards)
        if not np.all(np.isfinite(r)):
            raise ValueError(f"rewards must be finite, got {r[~np.isfinite(r)][:5]}")
    r = jnp.asarray(rewards, jnp.float32)
    fitness = jnp.where(jnp.isfinite(r), -r, jnp.nan)
    y = (jnp.asarray(thetas, jnp.float32) - state.center) / state.scale
    es_state, _ = _algorithm(cfg).tell(
        jax.random.PRNGKey(_KEY0), y, fitness, state.es, _params(cfg)
    )
    return state._replace(es=_sync(cfg, es_state))


def mean(state) -> Array:
    """(P,) the policy a method's state stands for: PoWER's theta, an ES's mean."""
    return state.theta
