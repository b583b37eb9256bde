"""The experiments of the thesis's chapter 5, one module per section.

Each module declares its experiment once (an ``Experiment``: section, options
and presets, the thesis's numbers, its rollout plan and ``run``); ``REGISTRY``
lists them in the order ``all`` runs them (reward-model and ablation reuse the
active study of active-vs-random).

    from aicsm_jax import experiments
    exp = experiments.get("csm-optima")
    record = exp.run(task, exp.presets["small"], out)
"""

from aicsm_jax.experiments import (
    ablation,
    active_vs_random,
    csm_optima,
    learning_rate,
    optimum_learners,
    reward_model,
)
from aicsm_jax.experiments.common import Experiment

REGISTRY: dict[str, Experiment] = {
    e.name: e
    for e in (
        csm_optima.EXPERIMENT,
        learning_rate.EXPERIMENT,
        optimum_learners.RANDOM_OPTIMA,
        optimum_learners.DASILVA,
        active_vs_random.EXPERIMENT,
        reward_model.EXPERIMENT,
        ablation.EXPERIMENT,
    )
}
EXPERIMENTS = tuple(REGISTRY)
SCALES = ("small", "budget", "full")


def get(name: str) -> Experiment:
    """The experiment called ``name`` (a subcommand of thesis_experiments.py)."""
    if name not in REGISTRY:
        raise KeyError(f"no experiment {name!r}; choose from {list(REGISTRY)}")
    return REGISTRY[name]


__all__ = ["EXPERIMENTS", "REGISTRY", "SCALES", "Experiment", "get"]
