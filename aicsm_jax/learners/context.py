"""What a task chooser knows besides the run's state: its config, the grid and
the static configs built from them, once per learner config.

A joint learner builds one ``Context`` per config; the configs differ only in
``JOINT_FIELDS``, so everything here but ``cfg`` and ``eisp_cfg`` is the same
for all of them.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from aicsm_jax import acquisition, csm, gp, learning_rate
from aicsm_jax.learners.config import (
    LearnerConfig,
    dasilva_gp_config,
    lr_config,
    model_reward,
    reward_gp_config,
)
from aicsm_jax.learners.task_grid import TaskGrid


@dataclasses.dataclass(frozen=True, eq=False)
class Context:
    """The static side of one config's choice of the next task.

    Attributes:
      cfg: the config.
      grid: the task parameters (``TaskGrid``).
      csm_cfg: the CSM's config (its regions: the bonus and the streak cap).
      lr_cfg: the learning-rate model J(t).
      eisp_cfg: eq. (38)'s settings.
      reward_gp: the reward GP R(tau) of Algorithm 2, line 8.
      dasilva_gp: da Silva's spatio-temporal reward GP.
      model_reward: the ``TaskResult`` field J(t) and R(tau) are fitted to.
      cand_region: (K,) the CSM region of each candidate of tau_eval.
    """

    cfg: LearnerConfig
    grid: TaskGrid
    csm_cfg: csm.CSMConfig
    lr_cfg: learning_rate.LRConfig
    eisp_cfg: acquisition.EISPConfig
    reward_gp: gp.GPConfig
    dasilva_gp: gp.GPConfig
    model_reward: str
    cand_region: np.ndarray

    @property
    def n_par(self) -> int:
        return self.cfg.n_parallel


def make_context(
    cfg: LearnerConfig, grid: TaskGrid, csm_cfg: csm.CSMConfig, cand_region=None
) -> Context:
    """The context of ``cfg``; ``cand_region`` where another config's context
    computed it already (it depends only on the grid and the CSM)."""
    if cand_region is None:
        cand_region = np.asarray(
            jax.vmap(lambda t: csm.region_index(csm_cfg, grid.tau_vector(t)))(
                grid.tau_eval
            )
        )
    return Context(
        cfg=cfg,
        grid=grid,
        csm_cfg=csm_cfg,
        lr_cfg=lr_config(cfg),
        eisp_cfg=acquisition.EISPConfig(
            delta=cfg.delta, c_d=cfg.c_d, variant=cfg.eisp_variant
        ),
        reward_gp=reward_gp_config(cfg),
        dasilva_gp=dasilva_gp_config(cfg),
        model_reward=model_reward(cfg),
        cand_region=cand_region,
    )
