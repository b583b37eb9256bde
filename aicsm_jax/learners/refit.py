"""The online refit of J(t) (``lr_refit``, beyond the thesis): the improvements
observed on the practised tasks, and J(t)'s a and c refitted to them.

    refit = empty(n_block_slots, p)                     # LearnerState.refit
    refit = record(model_reward, p, s, ev, idx, start, end)   # every update
    lr = refit_lr(cfg, lr_cfg, s)                        # the active chooser

The thesis fits J(t) once, to the initial run on tau0; with ``lr_refit`` the
active chooser refits it at every block start after the first.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from aicsm_jax import learning_rate
from aicsm_jax._types import Array
from aicsm_jax.learners.config import LearnerConfig
from aicsm_jax.learners.state import RefitState


def empty(n_block_slots: int, p: int) -> RefitState:
    """No improvement observed yet: slots for p tasks of each finished block."""
    B = n_block_slots * p
    return RefitState(
        start=jnp.zeros(p),
        before=jnp.zeros(B),
        after=jnp.zeros(B),
        mask=jnp.zeros(B, bool),
    )


def record(
    model_reward: str, p: int, s, ev, idx: Array, start: Array, end: Array
) -> RefitState:
    """RefitState after an update: the model reward of the block's tasks
    (``idx``, (p,)) at its start, and the (start, end) pairs of each finished
    block after the initial one."""
    r_prev = s.r_exp if model_reward == "reward_exp" else s.r_lin
    st = jnp.where(start, r_prev[idx], s.refit.start)
    after = getattr(ev, model_reward)[idx]
    slots = jnp.maximum(s.n_blocks - 1, 0) * p + jnp.arange(p)
    rec = end & (s.n_blocks >= 1)
    return RefitState(
        start=st,
        before=jnp.where(rec, s.refit.before.at[slots].set(st), s.refit.before),
        after=jnp.where(rec, s.refit.after.at[slots].set(after), s.refit.after),
        mask=jnp.where(rec, s.refit.mask.at[slots].set(True), s.refit.mask),
    )


def refit_lr(
    cfg: LearnerConfig,
    lr_cfg: learning_rate.LRConfig,
    lr: learning_rate.LRParams,
    init_rewards: Array,
    refit: RefitState,
    n_blocks: Array,
) -> learning_rate.LRParams:
    """J(t) refitted to the improvements observed so far: the initial run's
    consecutive rewards and each finished block's; the model ``lr`` in force
    until a block after the initial one has finished."""
    n0, bu = cfg.n_init_updates, cfg.block_updates
    r = init_rewards
    B = refit.before.shape[0]
    new = learning_rate.refit_improvements(
        lr_cfg,
        lr,
        jnp.concatenate([r[:-1], refit.before]),
        jnp.concatenate([r[1:], refit.after]),
        jnp.concatenate([jnp.ones(n0), jnp.full(B, float(bu))]),
        jnp.concatenate([jnp.ones(n0, bool), refit.mask]),
        learning_rate.evaluate(lr_cfg, lr, 0.0),
    )
    # n_blocks counts the initial block: > 1 once a later block finished.
    return jax.tree.map(lambda a, b: jnp.where(n_blocks > 1, a, b), new, lr)
