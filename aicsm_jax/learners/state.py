"""The traced state of a learner run and its per-update records.

``LearnerState`` is what a study checkpoints: its leaves, by their path names,
are the checkpoint's arrays (``aicsm_jax.results.checkpoint``), so a field is
renamed or dropped only together with the file format. A field that only some
learners read is None in the others' (None adds no leaves): ``carried`` says
which a learner's configs need, so a checkpoint holds only the state its
learner uses (da Silva's observations only da Silva's, a joint learner's
config index only a joint learner's). Checkpoints that hold more (written
before, or by a joint study) still resume.
"""

from __future__ import annotations

from typing import NamedTuple

from aicsm_jax import csm, learning_rate, policy_search
from aicsm_jax._types import Array
from aicsm_jax.learners.config import model_reward


class History(NamedTuple):
    """Per policy update records of one run (leading axis U = n_updates)."""

    sp_exp: Array  # (U,) skill performance, eq. (32), with eq. (41) rewards
    sp_lin: Array  # (U,) skill performance with eq. (44) rewards
    success_rate: Array  # (U,) fraction of tau_eval where the CSM succeeds
    reward_exp: Array  # (U, K) CSM reward per task parameter, eq. (41)
    reward_lin: Array  # (U, K) CSM reward per task parameter, eq. (44)
    task: Array  # (U,) or (U, k) task parameter practised in this update
    eisp: Array  # (U, K) last acquisition values (zeros before the first choice)
    lr_params: Array  # (U, 3) learning-rate model (a, b, c) in force
    rollouts: Array  # (U,) cumulative rollouts spent (PoWER + evaluation)
    # Diverged rollouts (``diverged`` of the task's result: a NaN or exploding
    # state, scored as the worst result), per task parameter of tau_eval.
    diverged_power: Array  # (U, K) int32 this update's PoWER rollouts
    diverged_eval: Array  # (U, K) bool the CSM's evaluation


class LearnerState(NamedTuple):
    """Carry of the update loop of one run.

    The fields marked ``| None`` are carried where a piece of the learner's
    configs reads them and None elsewhere (``carried``).
    """

    key: Array  # PRNG key
    update: Array  # () int32, index of the next policy update
    block_end: Array  # () int32, update index at which the current task's block ends
    task_idx: Array  # () int32, index into tau_eval of the task being practised
    n_blocks: Array | None  # () int32, task blocks finished (initial one included)
    power: policy_search.PolicySearchState  # PoWER's or an ES's (its .theta)
    db: csm.Database
    lr: learning_rate.LRParams
    init_rewards: Array  # (n_init + 1,) eq. (44) reward at tau0 after each update
    r_exp: Array | None  # (K,) latest CSM evaluation, eq. (41)
    r_lin: Array | None  # (K,) latest CSM evaluation, eq. (44)
    eisp: Array  # (K,) latest acquisition values
    obs_x: Array | None  # (C, k + 1) da Silva observations: (tau scaled, time)
    obs_y: Array | None  # (C,) their eq. (44) rewards
    obs_mask: Array | None  # (C,) bool
    rollouts: Array  # () int32 cumulative rollouts
    next_thetas: Array  # (N, P) PoWER rollouts of the next update, where it is in
    next_reward: Array  # (N,)   the same block (run by this update's physics call)
    learner_idx: Array | None  # () int32, which of a joint learner's configs runs
    refit: RefitState | None = None  # lr_refit: the observed improvements
    par: ParallelState | None = None  # n_parallel > 1: the tasks and searches
    next_diverged: Array | None = None  # (N,) bool which of next_thetas diverged


def carried(configs) -> frozenset[str]:
    """The optional fields of ``LearnerState`` that the learner of ``configs``
    (one config, or a joint learner's) carries: those a piece of any of them
    reads (a joint learner's state is one pytree for all its configs).

    ``n_blocks`` is da Silva's time and the refit's slot; ``r_exp`` or
    ``r_lin`` (the kind J(t) is fitted to) is the active chooser's reward GP's
    data and the refit's; the observations are da Silva's; ``learner_idx``
    switches a joint learner's choosers.
    """
    kinds = {c.learner for c in configs}
    refit = any(c.lr_refit for c in configs)
    out = set()
    if "dasilva" in kinds:
        out |= {"obs_x", "obs_y", "obs_mask"}
    if "dasilva" in kinds or refit:
        out.add("n_blocks")
    if "active" in kinds or refit:
        out.add("r_exp" if model_reward(configs[0]) == "reward_exp" else "r_lin")
    if refit:
        out.add("refit")
    if configs[0].n_parallel > 1:
        out.add("par")
    if len(configs) > 1:
        out.add("learner_idx")
    return frozenset(out)


# The fields ``carried`` decides on (the others every learner carries).
OPTIONAL = (
    "n_blocks",
    "r_exp",
    "r_lin",
    "obs_x",
    "obs_y",
    "obs_mask",
    "learner_idx",
    "refit",
    "par",
)


def keep_only(state: LearnerState, fields) -> LearnerState:
    """``state`` with None in the ``OPTIONAL`` fields not in ``fields``."""
    return state._replace(**{f: None for f in OPTIONAL if f not in fields})


class RefitState(NamedTuple):
    """Improvements observed on the practised tasks (``lr_refit``)."""

    start: Array  # (p,) model reward of the block's tasks when it started
    before: Array  # (B,) model reward of a finished block's task at its start
    after: Array  # (B,) ... and at its end
    mask: Array  # (B,) bool


class ParallelState(NamedTuple):
    """The tasks of a block practised side by side (``n_parallel`` = p > 1)."""

    task_idx: Array  # (p,) int32 indices into tau_eval
    power: policy_search.PolicySearchState  # leading axis p
