"""Algorithm 2 (active incremental learning of a CSM) and its baselines.

Every learner is one pure function of a PRNG key. Its loop is a ``lax.scan`` over
*policy updates*: every PoWER iteration counts as one update, for every learner
alike, and after every update the history records the skill performance of the
contextual skill model (CSM) over the whole evaluation grid.

Learners (``LearnerConfig.learner``):
- ``"active"``: the thesis's Algorithm 2. PoWER on tau0 for ``n_init_updates``;
  fit the learning-rate model J(t) (eq. 34) to the eq. (44) rewards at tau0
  after each of those updates; D = {(tau0, theta*)}. Then repeat: evaluate the
  CSM on tau_eval, fit the reward GP R(tau) by evidence maximisation, EISP for
  every candidate (eqs. 36-39), tau* = argmax (eq. 40), PoWER for ``delta``
  updates on tau* from S(tau*), add (tau*, theta) to D, refit the CSM.
- ``"random"``: the same loop with tau* drawn uniformly from tau_eval.
- ``"dasilva"``: da Silva et al. 2014: reward GP with a spatio-temporal kernel
  over (tau, time) fitted to the rewards of the tasks learned so far, EISP with
  the mu + 1.96 sigma fantasy (eqs. 1-4), each chosen task optimised by PoWER for
  ``dasilva_task_updates`` updates (our "until converged"), the CSM fitted on all
  learned policies.

While a task is being practised the CSM that is evaluated for the history holds
the current policy of that task as its newest sample; when the task's block of
updates ends the sample is committed to D. At the end of a block this is
exactly the CSM of Algorithm 2.

Physics calls: an update's PoWER rollouts depend only on the policy after the
update before, so inside a task's block the CSM's evaluation after update u and
the rollouts of update u + 1 run as one batched call of K + N worlds. A block of
delta updates makes delta + 1 sequential physics calls instead of 2 delta (3
instead of 4 for delta = 2; 7 instead of 12 for the initial run of 6), with the
same keys and so the same run. On a GPU a small study's wall time follows its
number of sequential calls (BENCHMARKS.md).

Joint learners: ``Learner(task, cfg, joint=(cfg_b, ...))`` runs several configs
that differ only in how the next task is chosen (``JOINT_FIELDS``: active and
random order, eq. 38's variants) as one program over (config, seed) pairs, so
a side-by-side study costs the sequential calls of one run.

``Learner.init`` / ``Learner.advance`` split a run into chunks of updates, so a
study can show progress and checkpoint between chunks (``aicsm_jax.study``).

Beyond the thesis (docs/design.md, "Beyond the thesis"): options of
``LearnerConfig`` that are off by default, so the default learner is
Algorithm 2 unchanged: an exploration bonus and a cap on consecutive picks in
one region (the task choice), an online refit of J(t), and several task

The package (docs/architecture.md): ``config`` (``LearnerConfig``, presets),
``state`` (the carried state and the history), ``grid`` (tau_eval and its
shapes), ``core`` (``Learner``: the schedule, the fused physics calls), one
module per task chooser (``active``, ``random``, ``dasilva``: each its own
``State`` view and one ``choose``), and the pieces of the options beyond the
thesis that the core composes (``blocks`` for ``n_parallel``, ``refit`` for
``lr_refit``; the bonus and the streak cap are the active chooser's).
"""

from aicsm_jax.learners.config import (
    _NUMBER_RANGES,
    JOINT_FIELDS,
    PRESETS,
    LearnerConfig,
    LearnerKind,
    check_numbers,
    dasilva_gp_config,
    preset_overrides,
    reward_gp_config,
)
from aicsm_jax.learners.core import Learner, make_run
from aicsm_jax.learners.state import History, LearnerState, ParallelState, RefitState
from aicsm_jax.learners.task_grid import TaskGrid

__all__ = [
    "JOINT_FIELDS",
    "PRESETS",
    "History",
    "Learner",
    "LearnerConfig",
    "LearnerKind",
    "LearnerState",
    "ParallelState",
    "RefitState",
    "TaskGrid",
    "check_numbers",
    "dasilva_gp_config",
    "make_run",
    "preset_overrides",
    "reward_gp_config",
    "_NUMBER_RANGES",
]
