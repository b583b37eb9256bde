"""The experiments of the thesis's chapter 5, one module per section.

Each module declares its experiment once (an ``Experiment``: section, options
and presets, the thesis's numbers, its rollout plan and ``run``); ``REGISTRY``
lists them in the order ``all`` runs them (reward-model and ablation reuse the
active study of active-vs-random).

    from aicsm_jax import experiments
    exp = experiments.get("csm-optima")
    record = exp.run(task, exp.presets["small"], out)
"""

from __future__ import annotations

import typing

if typing.TYPE_CHECKING:
    from aicsm_jax.experiments.common import Experiment

SCALES = ("small", "budget", "full")


def _registry() -> dict[str, Experiment]:
    from aicsm_jax.experiments import (
        ablation,
        active_vs_random,
        csm_optima,
        learning_rate,
        optimum_learners,
        reward_model,
    )

    return {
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


def __getattr__(name: str):
    """``REGISTRY``, ``EXPERIMENTS`` and ``Experiment`` are made on first use, so
    that importing ``aicsm_jax.experiments.command`` (the parser) imports no
    experiment module, nor JAX."""
    if name == "REGISTRY":
        value = _registry()
    elif name == "EXPERIMENTS":
        value = tuple(__getattr__("REGISTRY"))
    elif name == "Experiment":
        from aicsm_jax.experiments.common import Experiment as value
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def get(name: str) -> Experiment:
    """The experiment called ``name`` (a subcommand of thesis_experiments.py)."""
    registry = __getattr__("REGISTRY")
    if name not in registry:
        raise KeyError(f"no experiment {name!r}; choose from {list(registry)}")
    return registry[name]


__all__ = ["EXPERIMENTS", "REGISTRY", "SCALES", "Experiment", "get"]
