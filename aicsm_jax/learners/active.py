"""Algorithm 2's chooser (lines 7-13): the reward GP R(tau) fitted to the CSM's
latest rewards on tau_eval, EISP from the learning-rate model J(t) (eqs.
36-39), tau* = argmax (eq. 40).

    st = view(ctx, learner_state)
    task_idx, eisp, lr = choose(key, ctx, st)       # task_idx () or (p,)

Options beyond the thesis, each off by default and selected once from the
config: the pick maximises EISP with an exploration bonus and/or a cap on
consecutive picks in one CSM region (``adjust``), J(t) is refitted to the
improvements observed so far (``refit.refit_lr``), and p = ``n_parallel``
tasks are picked greedily (``acquisition.select_batch``). The recorded EISP
is always the thesis's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from aicsm_jax import acquisition, csm, gp, learning_rate
from aicsm_jax._types import Array
from aicsm_jax.learners import refit
from aicsm_jax.learners.context import Context
from aicsm_jax.learners.state import RefitState


class State(NamedTuple):
    """What the active chooser reads of the run's state."""

    rewards: Array  # (K,) the CSM's latest model rewards on tau_eval
    lr: learning_rate.LRParams  # J(t) in force
    db: csm.Database  # D (its regions: the bonus and the streak cap)
    init_rewards: Array  # (n_init + 1,) model rewards of the initial run
    refit: RefitState | None  # lr_refit: the observed improvements
    n_blocks: Array  # () int32 blocks finished


def view(ctx: Context, s) -> State:
    """The chooser's state in a ``LearnerState``."""
    rewards = s.r_exp if ctx.model_reward == "reward_exp" else s.r_lin
    return State(rewards, s.lr, s.db, s.init_rewards, s.refit, s.n_blocks)


def reward_model(key: Array, ctx: Context, rewards: Array) -> Array:
    """Algorithm 2, lines 7-8: the reward GP R(tau)'s mean (K, 1) on tau_eval."""
    g = ctx.grid
    x = g.as_grid(g.scaled(g.tau_eval))
    y = rewards[:, None]
    mask = jnp.ones(g.n_tasks, bool)
    params = gp.fit(key, ctx.reward_gp, x, y, mask)
    post = gp.posterior(ctx.reward_gp, params, x, y, mask)
    mu, _ = gp.predict_batch(ctx.reward_gp, post, x)
    return mu


def choose(key: Array, ctx: Context, st: State, mu: Array | None = None):
    """(task index () or (p,), EISP (K,), the learning-rate model in force).

    ``mu``: the reward GP's mean where the caller fitted it already (a joint
    learner fits it once for all its active configs)."""
    if mu is None:
        mu = reward_model(key, ctx, st.rewards)
    lr = st.lr
    if ctx.cfg.lr_refit:
        lr = refit.refit_lr(
            ctx.cfg, ctx.lr_cfg, st.lr, st.init_rewards, st.refit, st.n_blocks
        )
    g = ctx.grid
    score = adjust(ctx, st.db)
    if ctx.n_par > 1:
        picks, eisp = acquisition.select_batch(
            ctx.eisp_cfg,
            ctx.lr_cfg,
            lr,
            g.as_grid(g.tau_eval),
            mu[:, 0],
            *g.bounds,
            ctx.n_par,
            score,
        )
        return picks.astype(jnp.int32), eisp, lr
    eisp = acquisition.eisp_learning_rate(
        ctx.eisp_cfg, ctx.lr_cfg, lr, g.as_grid(g.tau_eval), mu[:, 0], *g.bounds
    )
    if score is None:  # the thesis's choice
        return acquisition.select(eisp), eisp, lr
    return acquisition.select(score(eisp)), eisp, lr


def adjust(ctx: Context, db: csm.Database) -> Callable[[Array], Array] | None:
    """The score the pick maximises in place of EISP: EISP through the pieces
    the config switches on (exploration bonus, streak cap), or None for the
    thesis's (EISP itself)."""
    cfg = ctx.cfg
    if not (cfg.explore_bonus or cfg.max_region_streak):
        return None
    cell = jax.vmap(csm.region_index, in_axes=(None, 0))(ctx.csm_cfg, db.taus)
    cand = jnp.asarray(ctx.cand_region)  # (K,)
    pieces = []
    if cfg.explore_bonus:
        pieces.append(lambda e: _bonus(cfg.explore_bonus, e, db, cell, cand))
    if cfg.max_region_streak:
        m = cfg.max_region_streak * cfg.n_parallel
        pieces.append(lambda e: _streak_cap(m, e, db, cell, cand))

    def score(eisp: Array) -> Array:
        for piece in pieces:
            eisp = piece(eisp)
        return eisp

    return score


def _bonus(weight: float, eisp: Array, db, cell: Array, cand: Array) -> Array:
    """EISP + weight x max EISP / sqrt(1 + n), n the samples of D in each
    candidate's CSM region (``explore_bonus``)."""
    counts = jnp.sum((cell[None, :] == cand[:, None]) & db.valid[None, :], axis=1)
    return acquisition.exploration_bonus(eisp, counts, weight)


def _streak_cap(m: int, eisp: Array, db, cell: Array, cand: Array) -> Array:
    """EISP with the region of D's newest m samples excluded where all of them
    lie in it (``max_region_streak``)."""
    newest = db.valid & (db.stamp >= db.count - m)
    last = cell[jnp.argmax(jnp.where(db.valid, db.stamp, -1))]
    streak = (db.count >= m) & jnp.all(jnp.where(newest, cell == last, True))
    return acquisition.exclude(eisp, ~(streak & (cand == last)))
