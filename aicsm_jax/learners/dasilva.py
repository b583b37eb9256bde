"""da Silva et al. 2014's chooser: a reward GP with a spatio-temporal kernel
over (tau, time) fitted to the rewards of the tasks learned so far, EISP with
the mu + 1.96 sigma fantasy (eqs. 1-4).

    st = view(ctx, learner_state)
    task_idx, eisp, lr = choose(key, ctx, st)
    obs_x, obs_y, obs_mask = observe(ctx.grid, learner_state, tau, idx, ev, end)

``observe`` records, when a task's block ends, the eq. (44) reward of the CSM
on that task at its time (the count of blocks learned before it).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from aicsm_jax import acquisition, gp, learning_rate
from aicsm_jax._types import Array
from aicsm_jax.learners.context import Context
from aicsm_jax.learners.task_grid import TaskGrid


class State(NamedTuple):
    """What da Silva's chooser reads of the run's state."""

    obs_x: Array  # (C, k + 1) observations: (tau scaled, time)
    obs_y: Array  # (C,) their eq. (44) rewards
    obs_mask: Array  # (C,) bool
    n_blocks: Array  # () int32 blocks finished (the time of the next task)
    lr: learning_rate.LRParams  # passed through as the model in force


def view(ctx: Context, s) -> State:
    """The chooser's state in a ``LearnerState``."""
    return State(s.obs_x, s.obs_y, s.obs_mask, s.n_blocks, s.lr)


def empty(capacity: int, tau_dim: int) -> tuple[Array, Array, Array]:
    """(obs_x, obs_y, obs_mask) with no observation, ``capacity`` slots."""
    return (
        jnp.zeros((capacity, tau_dim + 1)),
        jnp.zeros(capacity),
        jnp.zeros(capacity, bool),
    )


def choose(key: Array, ctx: Context, st: State, mu=None):
    """(task index, EISP (K,), the learning-rate model in force); ``mu`` (a
    joint learner's reward-GP mean) is not used."""
    params = gp.fit(key, ctx.dasilva_gp, st.obs_x, st.obs_y[:, None], st.obs_mask)
    x = ctx.grid.as_grid(ctx.grid.scaled(ctx.grid.tau_eval))
    eisp = acquisition.eisp_dasilva(
        ctx.dasilva_gp,
        params,
        st.obs_x,
        st.obs_y,
        st.obs_mask,
        x,
        x,
        (st.n_blocks - 1).astype(jnp.float32),
    )
    return acquisition.select(eisp), eisp, st.lr


def observe(grid: TaskGrid, s, tau: Array, task_idx: Array, ev, end: Array):
    """(obs_x, obs_y, obs_mask) after an update: the reward ``ev.reward_lin``
    of the practised task added at slot ``s.n_blocks`` where its block ``end``s."""
    slot = s.n_blocks
    obs_x = s.obs_x.at[slot].set(grid.time_input(tau, s.n_blocks))
    obs_y = s.obs_y.at[slot].set(ev.reward_lin[task_idx])
    obs_mask = s.obs_mask.at[slot].set(True)
    return (
        jnp.where(end, obs_x, s.obs_x),
        jnp.where(end, obs_y, s.obs_y),
        jnp.where(end, obs_mask, s.obs_mask),
    )
