"""The thesis's baseline chooser: the next task drawn uniformly from tau_eval.

    st = view(ctx, learner_state)
    task_idx, eisp, lr = choose(key, ctx, st)

With ``n_parallel`` = p > 1 it draws p distinct tasks. Its EISP record is
zeros; the learning-rate model stays the one in force.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from aicsm_jax import learning_rate
from aicsm_jax._types import Array
from aicsm_jax.learners.context import Context


class State(NamedTuple):
    """What the random chooser reads of the run's state."""

    lr: learning_rate.LRParams  # passed through as the model in force


def view(ctx: Context, s) -> State:
    """The chooser's state in a ``LearnerState``."""
    return State(lr=s.lr)


def choose(key: Array, ctx: Context, st: State, mu=None):
    """(task index () or (p,), EISP (K,) zeros, the learning-rate model);
    ``mu`` (a joint learner's reward-GP mean) is not used."""
    K = ctx.grid.n_tasks
    if ctx.n_par > 1:  # distinct tasks, uniformly
        idx = jax.random.choice(key, K, (ctx.n_par,), replace=False)
        return idx.astype(jnp.int32), jnp.zeros(K), st.lr
    return jax.random.randint(key, (), 0, K), jnp.zeros(K), st.lr
