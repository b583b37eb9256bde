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
parameters practised side by side per block (``n_parallel``).
``LearnerConfig.preset(name)`` gives a named learner (``PRESETS``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import acquisition, csm, gp, learning_rate, policy_search, power
from aicsm_jax._types import Array
from aicsm_jax.tasks.protocol import Task

LearnerKind = Literal["active", "random", "dasilva"]


@dataclass(frozen=True)
class LearnerConfig:
    """Static settings of a learner run (hashable; fixes every shape).

    Attributes:
      learner: ``"active"`` (Algorithm 2), ``"random"`` or ``"dasilva"``.
      n_updates: budget of policy updates, the initial PoWER run on tau0 included.
      n_init_updates: PoWER updates on tau0 before the loop (thesis: 6 / 5 until
        converged; a fixed count keeps the program one compiled loop).
      delta: PoWER updates per selected task (thesis: 2).
      dasilva_task_updates: PoWER updates per task for ``"dasilva"``.
      c_d: similarity constant of eq. (38), per task unit squared (thesis -0.1).
      eisp_variant: eq. (38) ``"as_written"`` (Delta R(tau), the default) or
        ``"candidate"`` (Delta R(tau_c)); docs/thesis_ambiguities.md.
      n_rollouts: PoWER rollouts per update (N of Algorithm 1).
      n_best: PoWER importance sampler: best n of the rollouts it ranks.
      power_reuse: the sampler ranks all rollouts of the current task's block
        (True) or only the current update's N (False; ``power.PowerConfig``).
      policy_search: the policy search of every update, one of
        ``policy_search.NAMES``: ``"power"`` (Algorithm 1) or an evolution
        strategy of evosax (``"sep_cma_es"``, ``"cma_es"``, ``"pgpe"``), which
        samples ``n_rollouts`` per update from ``sigma_scale`` times the task's
        exploration std; ``n_best``, ``power_reuse`` and ``sigma_decay`` are
        PoWER's alone.
      sigma_scale: multiplies the task's ``exploration_std()``.
      sigma_decay: PoWER exploration decay per update (1 = fixed).
      csm_kernel: ``"gpdmp"`` (squared dot product) or ``"rbf"``.
      csm_selection: ``"regions"`` (most recent of each region) or ``"all"``;
        ``None`` picks the thesis's choice for the learner (regions, and all for
        da Silva).
      n_regions: regions of the task range for ``"regions"`` (thesis: 3).
      fit_csm_hyper: fit the CSM GP's hyper-parameters by evidence each refit.
      lr_model: ``"exponential"`` (eq. 34), ``"exponential_c0"`` (eq. 45: the
        asymptote fixed at 0, the best eq. (44) reward) or ``"logistic"``
        (eq. 43 on eq. (41) rewards).
      gp_steps: Adam steps of each reward-GP evidence fit.
      gp_restarts: random restarts of each reward-GP fit (da Silva's GP too).
      gp_learning_rate: Adam's initial step of the reward-GP fit (log units).
      gp_init_lengthscale: the reward-GP fit's starting lengthscale, in the
        scaled inputs ([-1, 1]): restart 0's, and the centre of the others'
        (docs/design.md says how the start was chosen).
      gp_init_noise: the reward-GP fit's starting white-noise variance, in the
        normalised targets (with ``gp_normalize``).
      gp_polish_steps: L-BFGS steps after each restart's Adam run
        (``gp.GPConfig.polish_steps``); 0, see there.
      gp_low_noise_restarts: extra reward-GP restarts started at low noise
        (``gp.GPConfig.low_noise_restarts``), for an evidence optimum at the
        noise bound that the ordinary restarts miss (docs/design.md); 0 =
        none.
      gp_normalize: fit the reward GP to normalised rewards (zero mean, unit
        variance; scikit-learn's ``normalize_y``), docs/design.md.
      explore_bonus: active only: the pick maximises EISP + explore_bonus x
        max EISP / sqrt(1 + n), n the database's samples in the candidate's
        CSM region (0 = off, the thesis).
      max_region_streak: active only: when the newest max_region_streak x
        n_parallel samples of the database lie in one CSM region, the next
        pick avoids that region (0 = off, the thesis).
      lr_refit: active only: refit J(t)'s a and c at every block start after
        the first from the improvements observed so far (exponential models;
        False = fitted once on tau0, the thesis).
      n_parallel: task parameters practised side by side per block, greedy
        EISP picks (random: distinct draws), each with n_rollouts /
        n_parallel rollouts per update; the history's ``task`` records the
        first pick (1 = the thesis).
    """

    learner: LearnerKind = "active"
    n_updates: int = 40
    n_init_updates: int = 6
    delta: int = 2
    dasilva_task_updates: int = 6
    c_d: float = -0.1
    eisp_variant: Literal["as_written", "candidate"] = "as_written"
    n_rollouts: int = 10
    n_best: int = power.DEFAULT_N_BEST
    power_reuse: bool = True
    policy_search: Literal["power", "sep_cma_es", "cma_es", "pgpe"] = "power"
    sigma_scale: float = 1.0
    sigma_decay: float = 1.0
    csm_kernel: Literal["gpdmp", "rbf"] = "gpdmp"
    csm_selection: Literal["regions", "all"] | None = None
    n_regions: int = 3
    fit_csm_hyper: bool = False
    lr_model: Literal["exponential", "exponential_c0", "logistic"] = "exponential"
    gp_steps: int = 300
    gp_restarts: int = 16
    gp_learning_rate: float = 0.2
    gp_init_lengthscale: float = 0.3
    gp_init_noise: float = 0.1
    gp_polish_steps: int = 0
    gp_low_noise_restarts: int = 0
    gp_normalize: bool = True
    explore_bonus: float = 0.0
    max_region_streak: int = 0
    lr_refit: bool = False
    n_parallel: int = 1

    def replace(self, **kw) -> LearnerConfig:
        return dataclasses.replace(self, **kw)

    @classmethod
    def preset(cls, name: str, task: str | None = None, **kw) -> LearnerConfig:
        """The learner of the named preset (``PRESETS``) for ``task``, with ``kw``
        on top; ``"thesis"`` is the default learner."""
        return cls(**{**preset_overrides(name, task), **kw})

    def validate(self) -> None:
        """Raises ValueError for settings that cannot run."""
        if self.lr_model not in ("exponential", "exponential_c0", "logistic"):
            raise ValueError(
                "lr_model must be 'exponential', 'exponential_c0' or 'logistic', "
                f"got {self.lr_model!r}"
            )
        if self.learner not in ("active", "random", "dasilva"):
            raise ValueError(
                f"learner must be 'active', 'random' or 'dasilva', got {self.learner!r}"
            )
        if self.n_init_updates < 2:
            raise ValueError(
                f"n_init_updates must be >= 2 to fit a learning-rate model, got "
                f"{self.n_init_updates}"
            )
        if self.n_updates < self.n_init_updates:
            raise ValueError(
                f"n_updates ({self.n_updates}) must be >= n_init_updates "
                f"({self.n_init_updates})"
            )
        for name in (
            "delta",
            "dasilva_task_updates",
            "n_rollouts",
            "n_best",
            "n_parallel",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.explore_bonus >= 0:
            raise ValueError(f"explore_bonus must be >= 0, got {self.explore_bonus}")
        if self.max_region_streak < 0:
            raise ValueError(
                f"max_region_streak must be >= 0 (0: off), got {self.max_region_streak}"
            )
        if self.lr_refit and self.lr_model == "logistic":
            raise ValueError(
                "lr_refit needs an exponential lr_model ('exponential' or "
                f"'exponential_c0'), got {self.lr_model!r}"
            )
        if self.n_parallel > 1:
            if self.learner == "dasilva":
                raise ValueError(
                    "n_parallel > 1 runs with 'active' or 'random', not 'dasilva'"
                )
            if (
                self.n_rollouts % self.n_parallel
                or self.n_rollouts < 2 * self.n_parallel
            ):
                raise ValueError(
                    f"n_rollouts must be a multiple of n_parallel with >= 2 rollouts "
                    f"per task, got n_rollouts {self.n_rollouts} and n_parallel "
                    f"{self.n_parallel}"
                )
        check_numbers(self)
        policy_search.check_name(self.policy_search, self.n_rollouts // self.n_parallel)

    @property
    def block_updates(self) -> int:
        return self.dasilva_task_updates if self.learner == "dasilva" else self.delta

    @property
    def selection(self) -> str:
        if self.csm_selection is not None:
            return self.csm_selection
        return "all" if self.learner == "dasilva" else "regions"


# The numeric fields' admissible ranges: (low, high, low open?), None: unbounded.
# Integers are counters of a compiled loop (int32); floats must be finite in
# float32, the dtype they are used in.
_NUMBER_RANGES = {
    "n_updates": (1, None, False),
    "n_init_updates": (2, None, False),
    "delta": (1, None, False),
    "dasilva_task_updates": (1, None, False),
    "c_d": (None, 0.0, False),
    "n_rollouts": (1, None, False),
    "n_best": (1, None, False),
    "sigma_scale": (0.0, None, True),
    "sigma_decay": (0.0, None, True),
    "n_regions": (1, None, False),
    "gp_steps": (1, None, False),
    "gp_restarts": (1, None, False),
    "gp_learning_rate": (0.0, None, True),
    "gp_init_lengthscale": (0.0, None, True),
    "gp_init_noise": (0.0, None, True),
    "gp_polish_steps": (0, None, False),
    "gp_low_noise_restarts": (0, None, False),
    "explore_bonus": (0.0, None, False),
    "max_region_streak": (0, None, False),
    "n_parallel": (1, None, False),
}
_INT32_MAX = 2**31 - 1
_F32_MAX = float(np.finfo(np.float32).max)


def check_numbers(cfg: LearnerConfig) -> None:
    """Raises ValueError for a numeric field of ``cfg`` that is not a finite
    number of its type within its range (``_NUMBER_RANGES``)."""
    for name, (lo, hi, open_lo) in _NUMBER_RANGES.items():
        v = getattr(cfg, name)
        want_int = isinstance(getattr(LearnerConfig, name), int)
        if isinstance(v, bool) or not isinstance(
            v, (int, np.integer) if want_int else (int, float, np.integer, np.floating)
        ):
            kind = "an integer" if want_int else "a real number"
            raise ValueError(f"{name} must be {kind}, got {v!r}")  # noqa: TRY004
        if not want_int and not (np.isfinite(v) and abs(v) <= _F32_MAX):
            raise ValueError(f"{name} must be a finite number (float32), got {v!r}")
        if want_int and v > _INT32_MAX:
            raise ValueError(f"{name} must be at most 2**31 - 1, got {v}")
        if lo is not None and (v <= lo if open_lo else v < lo):
            raise ValueError(f"{name} must be {'>' if open_lo else '>='} {lo}, got {v}")
        if hi is not None and v > hi:
            raise ValueError(f"{name} must be <= {hi}, got {v}")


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
    """Carry of the update loop of one run."""

    key: Array  # PRNG key
    update: Array  # () int32, index of the next policy update
    block_end: Array  # () int32, update index at which the current task's block ends
    task_idx: Array  # () int32, index into tau_eval of the task being practised
    n_blocks: Array  # () int32, task blocks finished after the initial one
    power: policy_search.PolicySearchState  # PoWER's or an ES's (its .theta)
    db: csm.Database
    lr: learning_rate.LRParams
    init_rewards: Array  # (n_init + 1,) eq. (44) reward at tau0 after each update
    r_exp: Array  # (K,) latest CSM evaluation, eq. (41)
    r_lin: Array  # (K,) latest CSM evaluation, eq. (44)
    eisp: Array  # (K,) latest acquisition values
    obs_x: Array  # (C, k + 1) da Silva observations: (tau scaled, time)
    obs_y: Array  # (C,) their eq. (44) rewards
    obs_mask: Array  # (C,) bool
    rollouts: Array  # () int32 cumulative rollouts
    next_thetas: Array  # (N, P) PoWER rollouts of the next update, where it is in
    next_reward: Array  # (N,)   the same block (run by this update's physics call)
    learner_idx: Array  # () int32, which of a joint learner's configs this run uses
    # Carried only where an option needs them (None adds no leaves, so the
    # default learner's state and checkpoints are as before).
    refit: RefitState | None = None  # lr_refit: the observed improvements
    par: ParallelState | None = None  # n_parallel > 1: the tasks and searches
    next_diverged: Array | None = None  # (N,) bool which of next_thetas diverged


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


# Settings in which the configs of a joint learner may differ: the ones that only
# the choice of the next task reads (``Learner._choose``).
JOINT_FIELDS = (
    "learner",
    "c_d",
    "eisp_variant",
    "explore_bonus",
    "max_region_streak",
    "lr_refit",
)

# Named learners: overrides of LearnerConfig's defaults, optionally with
# per-task overrides on top under "per_task" ({task name: {field: value}}).
# A preset sets a learner's options, never ``learner`` itself (the command line
# runs a preset as the active learner, random order, or both).
# docs/design.md, "Beyond the thesis", says how a preset is chosen.
PRESETS: dict[str, dict] = {"thesis": {}}


def preset_overrides(name: str, task: str | None = None) -> dict:
    """The ``LearnerConfig`` fields the preset ``name`` sets on ``task``."""
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
    over = dict(PRESETS[name])
    per_task = over.pop("per_task", {})
    over = {**over, **per_task.get(task, {})}
    if "learner" in over:
        raise ValueError(f"preset {name!r} sets 'learner'; a preset sets options only")
    return over


class Learner:
    """A learner bound to one task: ``init(key)``, ``advance(state, n, u0)``, ``run(key)``.

    The methods are pure functions of their arguments; jit and vmap them (the
    study does) to run many seeds at once.

    Args:
      task: the task (``aicsm_jax.tasks``).
      cfg: the learner's settings.
      fuse_physics: run the CSM's evaluation and the next update's rollouts as
        one physics call (False: two calls; the same run, for tests).
      joint: further configs run by the same program (a *joint* learner):
        ``init(key, i)`` starts a run of ``(cfg, *joint)[i]``. They may differ
        from ``cfg`` only in ``JOINT_FIELDS`` and must keep its block schedule
        (active and random, or eq. 38's variants), so that a batch of
        (config, seed) pairs runs as one program with the sequential physics
        calls of one run; each run equals the run of its config alone.
    """

    def __init__(
        self, task: Task, cfg: LearnerConfig, joint=(), fuse_physics: bool = True
    ):
        if not isinstance(cfg, LearnerConfig):
            raise TypeError(  # one line, naming the argument
                f"Learner: cfg must be a LearnerConfig, got {type(cfg).__name__} "
                f"{cfg!r:.60}"
            )
        cfg.validate()
        if isinstance(task, str):  # a task name, as run_study takes one
            from aicsm_jax.tasks import load_task

            task = load_task(task)
        self.task = task
        self.cfg = cfg
        self.fuse_physics = fuse_physics
        self.configs = (cfg, *joint)
        for c in joint:
            c.validate()
            diff = [
                f.name
                for f in dataclasses.fields(cfg)
                if f.name not in JOINT_FIELDS
                and getattr(c, f.name) != getattr(cfg, f.name)
            ]
            if (
                diff
                or c.block_updates != cfg.block_updates
                or c.selection != (cfg.selection)
            ):
                raise ValueError(
                    f"a joint learner's configs may differ only in {JOINT_FIELDS} "
                    f"and keep one block schedule; {c.learner!r} differs from "
                    f"{cfg.learner!r} in {diff or ['the block schedule']}"
                )
        taus = np.asarray(task.tau_values, dtype=np.float32)
        if taus.ndim not in (1, 2) or taus.shape[0] < 1 or 0 in taus.shape:
            raise ValueError(
                f"tau_values must have shape (K,) or (K, k), got {taus.shape}"
            )
        # A task with a scalar tau keeps (K,) grids and (U,) task records, and
        # every expression of the scalar path as it was (bit-identical runs);
        # a vector tau (k >= 1 columns) goes through the (K, k) path.
        self.vector_tau = taus.ndim == 2
        self.tau_dim = int(taus.shape[1]) if self.vector_tau else 1
        self.tau_eval = jnp.asarray(taus)  # (K,) or (K, k)
        self.n_tasks = int(taus.shape[0])
        if self.vector_tau:
            self._tau_lo = _task_bound(task, "tau_low", self.tau_dim)
            self._tau_hi = _task_bound(task, "tau_high", self.tau_dim)
            tau0 = np.asarray(task.tau0, np.float32)
            if tau0.shape != (self.tau_dim,):
                raise ValueError(
                    f"tau0 must have shape ({self.tau_dim},), got {tau0.shape}"
                )
            idx0 = np.flatnonzero(np.all(np.isclose(taus, tau0), axis=1))
        else:
            idx0 = np.flatnonzero(np.isclose(taus, task.tau0))
        if idx0.size != 1:
            raise ValueError(f"tau0 = {task.tau0} must be one of tau_values {taus}")
        self.idx0 = int(idx0[0])
        self.n_par = cfg.n_parallel
        if self.n_par > self.n_tasks:
            raise ValueError(
                f"n_parallel must be <= the {self.n_tasks} task parameters, got "
                f"{self.n_par}"
            )
        # Finished blocks after the initial run, at most (slots of RefitState).
        self.n_block_slots = (cfg.n_updates - cfg.n_init_updates) // max(
            cfg.block_updates, 1
        ) + 1
        self.capacity = cfg.n_updates + 2
        if self.n_par > 1:
            self.capacity = max(
                self.capacity, self.n_par * (self.n_block_slots + 1) + 1
            )
        if self.vector_tau:
            bounds = tuple(self._tau_lo.tolist()), tuple(self._tau_hi.tolist())
        else:
            bounds = float(task.tau_low), float(task.tau_high)
        self.csm_cfg = csm.CSMConfig(
            kernel=cfg.csm_kernel,
            selection=cfg.selection,
            n_regions=cfg.n_regions,
            tau_low=bounds[0],
            tau_high=bounds[1],
            capacity=self.capacity,
            fit_hyper=cfg.fit_csm_hyper,
        )
        self.power_cfg = power.PowerConfig(
            n_params=task.n_params,
            n_rollouts=cfg.n_rollouts,
            n_best=cfg.n_best,
            memory=max(
                cfg.n_best, cfg.n_rollouts * max(cfg.block_updates, cfg.n_init_updates)
            ),
            sigma_decay=cfg.sigma_decay,
            reuse=cfg.power_reuse,
        )
        # The policy search of every update: PoWER's config itself, or an ES's.
        self.search_cfg = policy_search.config(cfg.policy_search, self.power_cfg)
        if self.n_par > 1:  # each parallel task's search: N / p rollouts
            n = cfg.n_rollouts // self.n_par
            self.par_search_cfg = policy_search.config(
                cfg.policy_search,
                dataclasses.replace(
                    self.power_cfg,
                    n_rollouts=n,
                    memory=max(cfg.n_best, n * cfg.block_updates),
                ),
            )
        self.sigma0 = jnp.asarray(task.exploration_std(), jnp.float32) * cfg.sigma_scale
        self.theta_demo = jnp.asarray(task.demo_theta(), jnp.float32)
        # Section 5.2: the logistic model (eq. 43, d = best reward on tau0) goes
        # with eq. (41) rewards, the exponential model (eq. 34) with eq. (44).
        if cfg.lr_model == "logistic":
            self.lr_cfg = learning_rate.eq43("best")
        elif cfg.lr_model == "exponential_c0":
            self.lr_cfg = learning_rate.eq45()
        else:
            self.lr_cfg = learning_rate.LRConfig(model="exponential")
        self._model_reward = (
            "reward_exp" if cfg.lr_model == "logistic" else "reward_lin"
        )
        self.reward_gp = reward_gp_config(cfg)
        self.dasilva_gp = dasilva_gp_config(cfg)
        self.eisp_cfg = acquisition.EISPConfig(
            delta=cfg.delta, c_d=cfg.c_d, variant=cfg.eisp_variant
        )
        choosers = {
            "active": self._choose_active,
            "random": self._choose_random,
            "dasilva": self._choose_dasilva,
        }
        self._choose_own = choosers[cfg.learner]
        self._choosers = [self._choose_own] + [
            Learner(task, c)._choose_own for c in joint
        ]
        # Carried where any of the configs needs it (a joint learner's state
        # is one pytree for all).
        self._keep_refit = any(c.lr_refit for c in self.configs)
        # CSM region of each candidate (the exploration bonus, the streak cap).
        self._cand_region = np.asarray(
            jax.vmap(lambda t: csm.region_index(self.csm_cfg, self.tau_vector(t)))(
                self.tau_eval
            )
        )

    # -- helpers ---------------------------------------------------------------
    def _scaled(self, tau: Array) -> Array:
        """Task parameter scaled to [-1, 1] (inputs of the reward GPs).

        Per dimension for a vector tau (..., k).
        """
        if self.vector_tau:
            lo, hi = jnp.asarray(self._tau_lo), jnp.asarray(self._tau_hi)
        else:
            lo, hi = self.task.tau_low, self.task.tau_high
        return 2.0 * (tau - lo) / (hi - lo) - 1.0

    def tau_vector(self, tau: Array) -> Array:
        """One task parameter, () or (k,), as the (k,) vector the CSM takes."""
        return tau if self.vector_tau else tau[None]

    def _as_grid(self, taus: Array) -> Array:
        """Task parameters, (n,) or (n, k), as the (n, k) grid the GPs take."""
        return taus if self.vector_tau else taus[:, None]

    def _repeat(self, tau: Array, n: int) -> Array:
        """One task parameter for a batch of n rollouts: (n,) or (n, k)."""
        if self.vector_tau:
            return jnp.broadcast_to(tau, (n, self.tau_dim))
        return jnp.full((n,), tau)

    def csm_thetas(self, key: Array, db: csm.Database) -> Array:
        """(K, P) policies of the CSM fitted on ``db`` for every task of tau_eval."""
        model = csm.fit(key, self.csm_cfg, db)
        return jax.vmap(lambda t: csm.predict(self.csm_cfg, model, self.tau_vector(t)))(
            self.tau_eval
        )

    def _block_end(self, u: Array) -> Array:
        """The update index at which the block holding update ``u`` ends."""
        n0, bu = self.cfg.n_init_updates, self.cfg.block_updates
        return jnp.where(u < n0, n0, n0 + bu * ((u - n0) // bu + 1))

    # -- the run ---------------------------------------------------------------
    def init(self, key: Array, learner_idx: int | Array = 0) -> LearnerState:
        """Returns the state before the first policy update (PoWER on tau0 from the demo).

        Args:
          key: the run's PRNG key.
          learner_idx: with a joint learner, the index of the run's config.
        """
        K = self.n_tasks
        cap = self.capacity
        N, P = self.cfg.n_rollouts, self.task.n_params
        key, _ = jax.random.split(key)  # the second key is unused; kept so that
        # every seed's run stays what it was
        res = self.task.evaluate(
            jnp.broadcast_to(self.theta_demo, (K, self.task.n_params)), self.tau_eval
        )
        init_rewards = (
            jnp.zeros(self.cfg.n_init_updates + 1).at[0].set(res.reward_lin[self.idx0])
        )
        return LearnerState(
            key=key,
            update=jnp.int32(0),
            block_end=jnp.int32(self.cfg.n_init_updates),
            task_idx=jnp.int32(self.idx0),
            n_blocks=jnp.int32(0),
            power=policy_search.init(self.search_cfg, self.theta_demo, self.sigma0),
            db=csm.empty_database(self.csm_cfg, self.task.n_params),
            lr=learning_rate.LRParams(
                a=jnp.float32(1.0),
                b=jnp.float32(0.0),
                c=jnp.float32(0.0),
                d=jnp.float32(0.0),
            ),
            init_rewards=init_rewards,
            r_exp=res.reward_exp,
            r_lin=res.reward_lin,
            eisp=jnp.zeros(K),
            obs_x=jnp.zeros((cap, self.tau_dim + 1)),
            obs_y=jnp.zeros(cap),
            obs_mask=jnp.zeros(cap, bool),
            rollouts=jnp.int32(K),
            next_thetas=jnp.zeros((N, P)),
            next_reward=jnp.zeros(N),
            learner_idx=jnp.int32(learner_idx),
            refit=self._empty_refit() if self._keep_refit else None,
            par=self._empty_par() if self.n_par > 1 else None,
            next_diverged=jnp.zeros(N, bool),
        )

    def _empty_refit(self) -> RefitState:
        B = self.n_block_slots * self.n_par
        return RefitState(
            start=jnp.zeros(self.n_par),
            before=jnp.zeros(B),
            after=jnp.zeros(B),
            mask=jnp.zeros(B, bool),
        )

    def _empty_par(self) -> ParallelState:
        thetas = jnp.broadcast_to(self.theta_demo, (self.n_par, self.task.n_params))
        return ParallelState(
            task_idx=jnp.full(self.n_par, self.idx0, jnp.int32),
            power=jax.vmap(
                lambda th: policy_search.init(self.par_search_cfg, th, self.sigma0)
            )(thetas),
        )

    # -- the choice of the next task: one chooser per learner --------------------
    def _choose(self, key: Array, s: LearnerState) -> tuple[Array, Array, Array]:
        """Returns (task index () or (n_parallel,), EISP values (K,), the
        learning-rate model in force) for the next block."""
        if len(self._choosers) == 1:
            return self._choose_own(key, s)
        # Under vmap a switch runs every branch: the reward GP, the same for
        # every active config (its settings are not JOINT_FIELDS), is fitted
        # once for all of them, outside the switch.
        mu = None
        if any(c.learner == "active" for c in self.configs):
            mu = self._reward_model(key, s)
        return jax.lax.switch(s.learner_idx, self._choosers, key, s, mu)

    def _choose_random(self, key: Array, s: LearnerState, mu=None):
        """The thesis's baseline: a task drawn uniformly from tau_eval."""
        K = self.n_tasks
        if self.n_par > 1:  # distinct tasks, uniformly
            idx = jax.random.choice(key, K, (self.n_par,), replace=False)
            return idx.astype(jnp.int32), jnp.zeros(K), s.lr
        return jax.random.randint(key, (), 0, K), jnp.zeros(K), s.lr

    def _reward_model(self, key: Array, s: LearnerState) -> Array:
        """Algorithm 2, lines 7-8: the reward GP R(tau)'s mean (K, 1) on tau_eval."""
        K = self.n_tasks
        x = self._as_grid(self._scaled(self.tau_eval))
        y = (s.r_exp if self._model_reward == "reward_exp" else s.r_lin)[:, None]
        mask = jnp.ones(K, bool)
        params = gp.fit(key, self.reward_gp, x, y, mask)
        post = gp.posterior(self.reward_gp, params, x, y, mask)
        mu, _ = gp.predict_batch(self.reward_gp, post, x)
        return mu

    def _choose_active(self, key: Array, s: LearnerState, mu=None):
        """Algorithm 2, lines 7-13: reward GP R(tau), EISP (eqs. 36-39), eq. (40).

        ``mu``: the reward GP's mean where the caller fitted it already."""
        if mu is None:
            mu = self._reward_model(key, s)
        lr = self._refit_lr(s) if self.cfg.lr_refit else s.lr
        bounds = (
            (self._tau_lo, self._tau_hi)
            if self.vector_tau
            else (self.task.tau_low, self.task.tau_high)
        )
        adjust = self._adjust(s)
        if self.n_par > 1:
            picks, eisp = acquisition.select_batch(
                self.eisp_cfg,
                self.lr_cfg,
                lr,
                self._as_grid(self.tau_eval),
                mu[:, 0],
                *bounds,
                self.n_par,
                adjust,
            )
            return picks.astype(jnp.int32), eisp, lr
        eisp = acquisition.eisp_learning_rate(
            self.eisp_cfg,
            self.lr_cfg,
            lr,
            self._as_grid(self.tau_eval),
            mu[:, 0],
            *bounds,
        )
        if adjust is None:  # the thesis's choice
            return acquisition.select(eisp), eisp, lr
        return acquisition.select(adjust(eisp)), eisp, lr

    def _adjust(self, s: LearnerState):
        """The score the pick maximises in place of EISP (exploration bonus,
        streak cap), or None for the thesis's (EISP itself)."""
        cfg = self.cfg
        if not (cfg.explore_bonus or cfg.max_region_streak):
            return None
        db = s.db
        cell = jax.vmap(csm.region_index, in_axes=(None, 0))(self.csm_cfg, db.taus)
        cand = jnp.asarray(self._cand_region)  # (K,)

        def adjust(eisp: Array) -> Array:
            out = eisp
            if cfg.explore_bonus:
                counts = jnp.sum(
                    (cell[None, :] == cand[:, None]) & db.valid[None, :], axis=1
                )
                out = acquisition.exploration_bonus(out, counts, cfg.explore_bonus)
            if cfg.max_region_streak:
                m = cfg.max_region_streak * cfg.n_parallel
                newest = db.valid & (db.stamp >= db.count - m)
                last = cell[jnp.argmax(jnp.where(db.valid, db.stamp, -1))]
                streak = (db.count >= m) & jnp.all(
                    jnp.where(newest, cell == last, True)
                )
                out = acquisition.exclude(out, ~(streak & (cand == last)))
            return out

        return adjust

    def _refit_lr(self, s: LearnerState) -> learning_rate.LRParams:
        """J(t) refitted to the improvements observed so far (``lr_refit``):
        the initial run's consecutive rewards and each finished block's; the
        model in force until a block after the initial one has finished."""
        n0, bu = self.cfg.n_init_updates, self.cfg.block_updates
        r = s.init_rewards
        B = s.refit.before.shape[0]
        new = learning_rate.refit_improvements(
            self.lr_cfg,
            s.lr,
            jnp.concatenate([r[:-1], s.refit.before]),
            jnp.concatenate([r[1:], s.refit.after]),
            jnp.concatenate([jnp.ones(n0), jnp.full(B, float(bu))]),
            jnp.concatenate([jnp.ones(n0, bool), s.refit.mask]),
            learning_rate.evaluate(self.lr_cfg, s.lr, 0.0),
        )
        # n_blocks counts the initial block: > 1 once a later block finished.
        return jax.tree.map(lambda a, b: jnp.where(s.n_blocks > 1, a, b), new, s.lr)

    def _choose_dasilva(self, key: Array, s: LearnerState, mu=None):
        """da Silva et al. 2014: spatio-temporal reward GP over (tau, time), eqs. 1-4."""
        params = gp.fit(key, self.dasilva_gp, s.obs_x, s.obs_y[:, None], s.obs_mask)
        x = self._as_grid(self._scaled(self.tau_eval))
        eisp = acquisition.eisp_dasilva(
            self.dasilva_gp,
            params,
            s.obs_x,
            s.obs_y,
            s.obs_mask,
            x,
            x,
            (s.n_blocks - 1).astype(jnp.float32),
        )
        return acquisition.select(eisp), eisp, s.lr

    def _fit_lr(self, s: LearnerState) -> learning_rate.LRParams:
        t_init = jnp.arange(self.cfg.n_init_updates + 1, dtype=jnp.float32)
        return learning_rate.fit(
            self.lr_cfg, t_init, s.init_rewards, jnp.ones_like(t_init, bool)
        )

    def _start_block(self, k_choose, k_csm, s: LearnerState):
        """Chooses the next task; returns (its index, EISP (K,), PoWER state on
        it, the learning-rate model in force)."""
        idx_new, eisp_new, lr = self._choose(k_choose, s)
        theta_start = csm.predict(
            self.csm_cfg,
            csm.fit(k_csm, self.csm_cfg, s.db),
            self.tau_vector(self.tau_eval[idx_new]),
        )
        return (
            idx_new,
            eisp_new,
            policy_search.init(self.search_cfg, theta_start, self.sigma0),
            lr,
        )

    def _start_block_par(self, k_choose, k_csm, s: LearnerState):
        """``_start_block`` for n_parallel tasks: (first pick, EISP (K,), the
        block's ParallelState, the learning-rate model in force)."""
        picks, eisp_new, lr = self._choose(k_choose, s)
        model = csm.fit(k_csm, self.csm_cfg, s.db)
        thetas = jax.vmap(
            lambda t: csm.predict(self.csm_cfg, model, self.tau_vector(t))
        )(self.tau_eval[picks])
        pws = jax.vmap(
            lambda th: policy_search.init(self.par_search_cfg, th, self.sigma0)
        )(thetas)
        return picks[0], eisp_new, ParallelState(task_idx=picks, power=pws), lr

    def _par_taus(self, par: ParallelState) -> Array:
        """(N,) or (N, k) task parameters of the parallel rollouts, task by task."""
        n = self.cfg.n_rollouts // self.n_par
        return jnp.repeat(self.tau_eval[par.task_idx], n, axis=0)

    def _par_sample(self, key: Array, par: ParallelState) -> Array:
        """(N, P) rollouts of the parallel searches, task by task."""
        keys = jax.random.split(key, self.n_par)
        th = jax.vmap(lambda k, st: policy_search.sample(k, self.par_search_cfg, st))(
            keys, par.power
        )
        return th.reshape(self.cfg.n_rollouts, -1)

    def _step(self, s: LearnerState, u: Array) -> tuple[LearnerState, History]:
        """One policy update; ``u`` is its index, the same for every seed.

        Because ``u`` is known outside the seed batch, the schedule (block
        starts and ends) is too: the block-start fits and the two kinds of
        physics call run under real, unbatched ``lax.cond``s.
        """
        cfg = self.cfg
        N, K = cfg.n_rollouts, self.n_tasks
        n0, bu = cfg.n_init_updates, cfg.block_updates
        key, k_choose, k_sample, k_csm = jax.random.split(s.key, 4)

        # Lines 3 and 7-13 of Algorithm 2: at the start of a block, fit J(t) (once,
        # after the initial run) and choose the next task.
        lr = jax.lax.cond(u == n0, self._fit_lr, lambda st: st.lr, s)
        s = s._replace(lr=lr)
        start = (u >= n0) & ((u - n0) % bu == 0)
        k_sample_next = jax.random.split(key, 4)[2]
        if self.n_par == 1:
            task_idx, eisp, pw, lr = jax.lax.cond(
                start,
                lambda st: self._start_block(k_choose, k_csm, st),
                lambda st: (st.task_idx, st.eisp, st.power, st.lr),
                s,
            )
            par = s.par
        else:
            task_idx, eisp, par, lr = jax.lax.cond(
                start,
                lambda st: self._start_block_par(k_choose, k_csm, st),
                lambda st: (st.task_idx, st.eisp, st.par, st.lr),
                s,
            )
            pw = s.power
        block_end = self._block_end(u)
        tau = self.tau_eval[task_idx]

        # Line 14 (and line 2 during the initial run): one PoWER update on tau.
        # Its rollouts run here at a block's first update; later in the block the
        # previous update's physics call ran them (they depend only on its policy).
        def fresh(_):
            thetas = policy_search.sample(k_sample, self.search_cfg, pw)
            res = self.task.evaluate(thetas, self._repeat(tau, N))
            return thetas, res.reward_exp, res.diverged

        def carried(_):
            return s.next_thetas, s.next_reward, s.next_diverged

        if self.n_par == 1:
            thetas, reward, div = jax.lax.cond(start | (u == 0), fresh, carried, None)
            roll_idx = jnp.broadcast_to(task_idx, (N,))
            pw = policy_search.update(self.search_cfg, pw, thetas, reward)

            # Lines 15-16: the current policy of tau is the CSM's newest sample;
            # it is committed to D when the block ends.
            db_prov = csm.add(s.db, self.tau_vector(tau), policy_search.mean(pw))
            roll_taus = self._repeat(tau, N)

            def sample_next():
                return policy_search.sample(k_sample_next, self.search_cfg, pw)
        else:
            pw, par, db_prov, th_par, div = jax.lax.cond(
                u < n0,
                lambda _: self._update_single(
                    s, pw, par, tau, u, fresh, carried, k_sample_next
                ),
                lambda _: self._update_par(
                    s, pw, par, start, carried, k_sample, k_sample_next
                ),
                None,
            )
            roll_idx = jnp.where(
                u < n0,
                jnp.full(N, self.idx0, jnp.int32),
                jnp.repeat(par.task_idx, N // self.n_par),
            )
            roll_taus = jnp.where(
                u < n0, self._repeat(self.tau_eval[self.idx0], N), self._par_taus(par)
            )

            def sample_next():
                return th_par

        end = u + 1 == block_end
        db = jax.tree.map(lambda a, b: jnp.where(end, a, b), db_prov, s.db)

        # One physics call: the CSM on every task parameter and, unless the block
        # ends here, the next update's PoWER rollouts (sampled with the key that
        # update would use, so the run is the same as with two calls).
        theta_csm = self.csm_thetas(k_csm, db_prov)

        def eval_only(_):
            ev = self.task.evaluate(theta_csm, self.tau_eval)
            return (
                ev,
                jnp.zeros_like(s.next_thetas),
                jnp.zeros_like(s.next_reward),
                jnp.zeros_like(s.next_diverged),
            )

        def eval_and_next(_):
            th_next = sample_next()
            if not self.fuse_physics:
                ev = self.task.evaluate(theta_csm, self.tau_eval)
                nxt = self.task.evaluate(th_next, roll_taus)
                return ev, th_next, nxt.reward_exp, nxt.diverged
            res = self.task.evaluate(
                jnp.concatenate([theta_csm, th_next]),
                jnp.concatenate([self.tau_eval, roll_taus]),
            )
            ev = jax.tree.map(lambda x: x[:K], res)
            return ev, th_next, res.reward_exp[K:], res.diverged[K:]

        ev, next_thetas, next_reward, next_diverged = jax.lax.cond(
            end, eval_only, eval_and_next, None
        )

        init_rewards = jnp.where(
            u < n0,
            s.init_rewards.at[jnp.minimum(u + 1, n0)].set(
                getattr(ev, self._model_reward)[self.idx0]
            ),
            s.init_rewards,
        )
        # da Silva's observations: the reward of each learned task, at its time.
        slot = s.n_blocks
        obs_x = s.obs_x.at[slot].set(
            jnp.concatenate([self._scaled(tau), s.n_blocks.astype(jnp.float32)[None]])
            if self.vector_tau
            else jnp.stack([self._scaled(tau), s.n_blocks.astype(jnp.float32)])
        )
        obs_y = s.obs_y.at[slot].set(ev.reward_lin[task_idx])
        obs_mask = s.obs_mask.at[slot].set(True)
        new = LearnerState(
            key=key,
            update=s.update + 1,
            block_end=jnp.broadcast_to(block_end, s.block_end.shape),
            task_idx=task_idx,
            n_blocks=jnp.where(end, s.n_blocks + 1, s.n_blocks),
            power=pw,
            db=db,
            lr=lr,
            init_rewards=init_rewards,
            r_exp=ev.reward_exp,
            r_lin=ev.reward_lin,
            eisp=eisp,
            obs_x=jnp.where(end, obs_x, s.obs_x),
            obs_y=jnp.where(end, obs_y, s.obs_y),
            obs_mask=jnp.where(end, obs_mask, s.obs_mask),
            rollouts=s.rollouts + N + K,
            next_thetas=next_thetas,
            next_reward=next_reward,
            learner_idx=s.learner_idx,
            refit=self._record_refit(s, ev, task_idx, par, start, end),
            par=par,
            next_diverged=next_diverged,
        )
        rec = History(
            sp_exp=jnp.mean(ev.reward_exp),  # eq. (32), uniform P(tau) on tau_eval
            sp_lin=jnp.mean(ev.reward_lin),
            success_rate=jnp.mean(ev.success.astype(jnp.float32)),
            reward_exp=ev.reward_exp,
            reward_lin=ev.reward_lin,
            task=tau,
            eisp=eisp,
            lr_params=jnp.stack([lr.a, lr.b, lr.c]),
            rollouts=new.rollouts,
            diverged_power=jnp.zeros(K, jnp.int32)
            .at[roll_idx]
            .add(div.astype(jnp.int32)),
            diverged_eval=ev.diverged,
        )
        return new, rec

    def _update_single(self, s, pw, par, tau, u, fresh, carried, k_next):
        """n_parallel > 1, the initial run: the thesis's one search on tau0.
        Returns (its state, ParallelState, provisional D, next rollouts, which
        of this update's rollouts diverged)."""
        thetas, reward, div = jax.lax.cond(u == 0, fresh, carried, None)
        pw = policy_search.update(self.search_cfg, pw, thetas, reward)
        db_prov = csm.add(s.db, self.tau_vector(tau), policy_search.mean(pw))
        nxt = policy_search.sample(k_next, self.search_cfg, pw)
        return pw, par, db_prov, nxt, div

    def _update_par(self, s, pw, par, start, carried, k_sample, k_next):
        """n_parallel > 1, a block: one update of each task's search on its
        N / p rollouts. Returns (the tau0 search, ParallelState, provisional D
        holding every task's current policy, next rollouts, which of this
        update's rollouts diverged)."""
        p, n = self.n_par, self.cfg.n_rollouts // self.n_par

        def fresh(_):
            th = self._par_sample(k_sample, par)
            res = self.task.evaluate(th, self._par_taus(par))
            return th, res.reward_exp, res.diverged

        thetas, reward, div = jax.lax.cond(start, fresh, carried, None)
        pws = jax.vmap(
            lambda st, th, r: policy_search.update(self.par_search_cfg, st, th, r)
        )(par.power, thetas.reshape(p, n, -1), reward.reshape(p, n))
        par = par._replace(power=pws)
        means = jax.vmap(policy_search.mean)(pws)  # (p, P)
        db_prov = s.db
        for j in range(p):
            db_prov = csm.add(
                db_prov, self.tau_vector(self.tau_eval[par.task_idx[j]]), means[j]
            )
        return pw, par, db_prov, self._par_sample(k_next, par), div

    def _record_refit(self, s, ev, task_idx, par, start, end):
        """RefitState after this update: the model reward of the block's tasks
        at its start, and the (start, end) pairs of each finished block after
        the initial one; None where no config refits."""
        if not self._keep_refit:
            return None
        p = self.n_par
        idx = task_idx[None] if p == 1 else par.task_idx
        r_prev = s.r_exp if self._model_reward == "reward_exp" else s.r_lin
        st = jnp.where(start, r_prev[idx], s.refit.start)
        after = getattr(ev, self._model_reward)[idx]
        slots = jnp.maximum(s.n_blocks - 1, 0) * p + jnp.arange(p)
        rec = end & (s.n_blocks >= 1)
        return RefitState(
            start=st,
            before=jnp.where(rec, s.refit.before.at[slots].set(st), s.refit.before),
            after=jnp.where(rec, s.refit.after.at[slots].set(after), s.refit.after),
            mask=jnp.where(rec, s.refit.mask.at[slots].set(True), s.refit.mask),
        )

    def advance(
        self, state: LearnerState, n: int, first_update: int | Array
    ) -> tuple[LearnerState, History]:
        """Runs ``n`` policy updates; returns the new state and their records.

        Args:
          state: the carried state (``init`` or an earlier ``advance``).
          n: updates to run (static).
          first_update: the number of updates ``state`` has done (an int, or an
            unbatched traced scalar under ``vmap``: it is the same for every
            seed). It must equal ``state.update``; a wrong value shifts every
            block start silently (``study.run_study`` checks it per chunk).
        """
        xs = jnp.asarray(first_update, jnp.int32) + jnp.arange(n, dtype=jnp.int32)
        return jax.lax.scan(self._step, state, xs)

    def run(self, key: Array, learner_idx: int | Array = 0) -> History:
        """Runs the whole budget of ``cfg.n_updates`` updates from a key."""
        _, hist = self.advance(self.init(key, learner_idx), self.cfg.n_updates, 0)
        return hist


def _task_bound(task: Task, name: str, k: int) -> np.ndarray:
    """A vector task's ``tau_low`` or ``tau_high`` as (k,) float32; checks it."""
    v = np.asarray(getattr(task, name), np.float32)
    if v.shape != (k,):
        raise ValueError(f"{name} must have shape ({k},), got {v.shape}")
    return v


def reward_gp_config(cfg: LearnerConfig) -> gp.GPConfig:
    """The reward GP R(tau; beta_R) of Algorithm 2, line 8, as ``cfg`` sets it."""
    return gp.GPConfig(
        kind="rbf",
        noise=True,
        center_y=True,
        scale_y=cfg.gp_normalize,
        init_lengthscale=cfg.gp_init_lengthscale,
        init_noise=cfg.gp_init_noise,
        n_steps=cfg.gp_steps,
        n_restarts=cfg.gp_restarts,
        learning_rate=cfg.gp_learning_rate,
        polish_steps=cfg.gp_polish_steps,
        low_noise_restarts=cfg.gp_low_noise_restarts,
    )


def dasilva_gp_config(cfg: LearnerConfig) -> gp.GPConfig:
    """da Silva's spatio-temporal reward GP: raw targets, so ``gp.GPConfig``'s
    own start and step (the reward GP's are in normalised units); the steps,
    restarts and polish are the reward GP's."""
    return gp.GPConfig(
        kind="spatiotemporal",
        noise=True,
        center_y=True,
        n_steps=cfg.gp_steps,
        n_restarts=cfg.gp_restarts,
        polish_steps=cfg.gp_polish_steps,
    )


def make_run(task: Task, cfg: LearnerConfig):
    """Returns ``run(key) -> History`` for ``jax.jit(jax.vmap(run))(keys)``."""
    return Learner(task, cfg).run
