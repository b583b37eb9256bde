"""PoWER (or another policy search) from a start policy on given task
parameters, many runs as one batch.

Item b of a batch runs a policy search (``policy_search.init / sample /
update``: Algorithm 1 for a ``power.PowerConfig``, else an evolution strategy)
on the task parameter taus[b] from the start policy (by default the task's
demonstration, with the task's exploration std). Per update all B * N
exploratory rollouts go to the task in one ``evaluate`` call, then the B mean
policies in another; their results are the learning curves of thesis 5.2 and
the "PoWER on tau0" runs of 5.4. Each run's keys are given per update, so a
run does not depend on what runs beside it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from aicsm_jax import policy_search, power
from aicsm_jax._types import Array

# The learners' importance-sampler size, the scripts' default.
DEFAULT_N_BEST = power.DEFAULT_N_BEST


class PowerCurves(NamedTuple):
    """Mean policy before the first (index 0) and after each update."""

    theta: Array  # (U+1, B, P) policy parameters
    reward_exp: Array  # (U+1, B) eq. (41)
    reward_lin: Array  # (U+1, B) eq. (44)
    success: Array  # (U+1, B) bool
    distance: Array  # (U+1, B) m
    diverged: Array  # (U+1, B) bool
    diverged_rollouts: Array  # (U+1, B) int32 the update's diverged rollouts (0 at 0)


def config(
    task,
    n_updates: int,
    n_rollouts: int,
    n_best: int,
    reuse: bool = True,
    search: str = "power",
) -> policy_search.PolicySearchConfig:
    """PoWER settings for ``n_updates`` updates of ``n_rollouts`` on ``task``.

    The memory holds every rollout of the run (it only keeps history; the
    update uses the best ``n_best`` of the rollouts made so far, or with
    ``reuse=False`` of the current update's). ``search`` names another policy
    search of ``policy_search.NAMES`` with the same population (PoWER's
    settings do not apply to it).
    """
    cfg = power.PowerConfig(
        n_params=task.n_params,
        n_rollouts=n_rollouts,
        n_best=n_best,
        memory=max(n_best, n_rollouts * n_updates),
        reuse=reuse,
    )
    return policy_search.config(search, cfg)


def make_power_curves(
    task,
    cfg: policy_search.PolicySearchConfig,
    theta0: Array | None = None,
    sigma0: Array | None = None,
) -> Callable[[Array, Array], PowerCurves]:
    """Returns jitted ``run(keys (U, B, 2), taus (B,), thetas0=None) -> PowerCurves``.

    Args:
      task: a ``Task`` (its ``evaluate`` takes (n, P) policies and (n,) taus).
      cfg: the policy search (``config``); ``cfg.n_params`` must be the task's.
      theta0: (P,) start policy; default the task's demonstration.
      sigma0: () or (P,) exploration std; default the task's.

    ``keys[u, b]`` draws the exploration noise of run b's update u + 1; the
    number of updates U is the keys' first axis. ``thetas0`` (B, P), if given,
    starts each run from its own policy instead of ``theta0``.
    """
    if cfg.n_params != task.n_params:
        raise ValueError(f"cfg.n_params must be {task.n_params}, got {cfg.n_params}")
    theta0 = jnp.asarray(task.demo_theta() if theta0 is None else theta0, jnp.float32)
    sigma0 = jnp.asarray(
        task.exploration_std() if sigma0 is None else sigma0, jnp.float32
    )
    P, N = cfg.n_params, cfg.n_rollouts

    def run(keys: Array, taus: Array, thetas0: Array | None = None) -> PowerCurves:
        B = taus.shape[0]
        if thetas0 is None:
            st0 = policy_search.init(cfg, theta0, sigma0)
            st = jax.tree.map(lambda x: jnp.broadcast_to(x, (B, *x.shape)), st0)
            start = jnp.broadcast_to(theta0, (B, P))
        else:
            start = jnp.asarray(thetas0, jnp.float32)
            if start.shape != (B, P):
                raise ValueError(f"thetas0 must have shape {(B, P)}, got {start.shape}")
            st = jax.vmap(lambda th: policy_search.init(cfg, th, sigma0))(start)
        ev0 = task.evaluate(start, taus)

        def step(st, ks):  # ks (B, 2): this update's key of every run
            thetas = jax.vmap(lambda k, s: policy_search.sample(k, cfg, s))(ks, st)
            res = task.evaluate(thetas.reshape(B * N, P), jnp.repeat(taus, N))
            st = jax.vmap(lambda s, th, r: policy_search.update(cfg, s, th, r))(
                st, thetas, res.reward_exp.reshape(B, N)
            )
            theta = jax.vmap(policy_search.mean)(st)
            n_div = jnp.sum(res.diverged.reshape(B, N), axis=1, dtype=jnp.int32)
            return st, (theta, task.evaluate(theta, taus), n_div)

        _, (ths, evs, n_divs) = jax.lax.scan(step, st, keys)

        def cat(first, rest):
            return jnp.concatenate([first[None], rest])

        return PowerCurves(
            theta=cat(start, ths),
            reward_exp=cat(ev0.reward_exp, evs.reward_exp),
            reward_lin=cat(ev0.reward_lin, evs.reward_lin),
            success=cat(ev0.success, evs.success),
            distance=cat(ev0.distance, evs.distance),
            diverged=cat(ev0.diverged, evs.diverged),
            diverged_rollouts=cat(jnp.zeros(B, jnp.int32), n_divs),
        )

    return jax.jit(run)


def fold_in_keys(keys: Array, n_updates: int) -> Array:
    """(U, B, 2) keys: update u of run b draws with ``fold_in(keys[b], u)``."""
    return jax.vmap(lambda u: jax.vmap(lambda k: jax.random.fold_in(k, u))(keys))(
        jnp.arange(n_updates)
    )
