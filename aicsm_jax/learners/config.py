"""A learner's static settings (``LearnerConfig``), its named presets and the
fields a joint learner's configs may differ in.

The dataclass is the one place that validates a learner's settings
(``LearnerConfig.validate``, ``check_numbers``); the configs of the GPs a
learner fits are built from it here, once per formula.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from aicsm_jax import _validate, gp, learning_rate, policy_search, power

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
        check_numbers(self)  # before the arithmetic below (n_rollouts % n_parallel)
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
    "explore_bonus": (0, None, False),
    "max_region_streak": (0, None, False),
    "n_parallel": (1, None, False),
}
# What a refusal adds to a field's rule.
_NOTES = {"max_region_streak": " (0: off)"}


def check_numbers(cfg: LearnerConfig) -> None:
    """Raises ValueError for a numeric field of ``cfg`` that is not a finite
    number of its type within its range (``_NUMBER_RANGES``)."""
    for name, (lo, hi, open_lo) in _NUMBER_RANGES.items():
        v = getattr(cfg, name)
        want_int = isinstance(getattr(LearnerConfig, name), int)
        _validate.of_type(name, v, integer=want_int)
        if want_int:
            _validate.at_most(name, v, _validate.INT32_MAX, words="at most")
        else:
            _validate.finite_f32(name, v)
        if lo is not None:
            _validate.at_least(name, v, lo, strict=open_lo, note=_NOTES.get(name, ""))
        if hi is not None:
            _validate.at_most(name, v, hi)


# Settings in which the configs of a joint learner may differ: the ones that only
# the choice of the next task reads (the choosers: ``active``, ``random``, ``dasilva``).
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


def _gp_fit(cfg: LearnerConfig) -> dict:
    """The ``gp.GPConfig`` fields of the fit that every reward GP of ``cfg``
    shares: Adam's steps, the restarts, the polish."""
    return {
        "n_steps": cfg.gp_steps,
        "n_restarts": cfg.gp_restarts,
        "polish_steps": cfg.gp_polish_steps,
    }


def reward_gp_config(cfg: LearnerConfig) -> gp.GPConfig:
    """The reward GP R(tau; beta_R) of Algorithm 2, line 8, as ``cfg`` sets it."""
    return gp.GPConfig(
        kind="rbf",
        noise=True,
        center_y=True,
        scale_y=cfg.gp_normalize,
        init_lengthscale=cfg.gp_init_lengthscale,
        init_noise=cfg.gp_init_noise,
        learning_rate=cfg.gp_learning_rate,
        low_noise_restarts=cfg.gp_low_noise_restarts,
        **_gp_fit(cfg),
    )


def dasilva_gp_config(cfg: LearnerConfig) -> gp.GPConfig:
    """da Silva's spatio-temporal reward GP: raw targets, so ``gp.GPConfig``'s
    own start and step (the reward GP's are in normalised units); the steps,
    restarts and polish are the reward GP's."""
    return gp.GPConfig(kind="spatiotemporal", noise=True, center_y=True, **_gp_fit(cfg))


def lr_config(cfg: LearnerConfig) -> learning_rate.LRConfig:
    """The learning-rate model J(t) of ``cfg.lr_model``. Section 5.2: the
    logistic model (eq. 43, d = best reward on tau0) goes with eq. (41)
    rewards, the exponential model (eq. 34) with eq. (44)."""
    if cfg.lr_model == "logistic":
        return learning_rate.eq43("best")
    if cfg.lr_model == "exponential_c0":
        return learning_rate.eq45()
    return learning_rate.LRConfig(model="exponential")


def model_reward(cfg: LearnerConfig) -> str:
    """The ``TaskResult`` field J(t) and the reward GP are fitted to: eq. (41)
    rewards for the logistic model, eq. (44) for the exponential ones."""
    return "reward_exp" if cfg.lr_model == "logistic" else "reward_lin"
