"""Basketball over two task parameters: basket distance x basket height.

The scene, the policy (three DMPs for A2, A4, A6; 60 weights), the control, the
rewards and the success test are those of :mod:`aicsm_jax.tasks.basketball`;
only the task parameter differs. tau = (distance, height) in cm: the hoop
centre lies ``distance`` in front of the robot base along +x at ``height``
above the floor. Both are the per-world ``body_pos`` of the body "hoop", so
any batch of (theta, tau) runs as one compiled call (MJX) or one MuJoCo C
rollout, exactly as the 1-D task.

Grid (``tau_values``, a product grid, distance varying slowest): distances
120, 140, ..., 240 cm (7) x heights 135, 145, 155 cm (3), 21 tasks;
tau0 = (180, 145) cm, the middle of both ranges. Every height is above the
highest point the arm can carry the ball to (1.26 m), so the ball passes down
through the hoop plane only in free flight (the 1-D task's argument); the
demonstration's apex is 1.62 m, so it reaches every hoop plane of the grid.
The demo (the 1-D task's scripted throw) crosses the plane of the tau0 hoop
about 0.39 m short of its centre (docs/scenes.md gives the demo over the grid).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from aicsm_jax.tasks.basketball import Basketball, BasketballConfig, BasketballWorld
from aicsm_jax.tasks.grid import product_grid
from aicsm_jax.tasks.task_config import resolve

DISTANCES = tuple(np.arange(120.0, 241.0, 20.0).tolist())  # cm, 7 values
HEIGHTS = (135.0, 145.0, 155.0)  # cm above the floor
TAU0 = (180.0, 145.0)  # cm
MIN_HEIGHT = 135.0  # cm: above the arm's reach with the ball (1.26 m)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Basketball2DConfig(BasketballConfig):
    """The 2-D basketball task's knobs: ``BasketballConfig``'s and the grid.

    Attributes:
      distances: the grid's basket distances in front of the base, cm (> 0);
        default 120..240 step 20.
      heights: the grid's basket heights above the floor, cm (each >= 135,
        above the arm's reach with the ball); default 135, 145, 155.
      tau0: the initial task parameter (distance, height), cm, a grid point.
    """

    distances: tuple = DISTANCES
    heights: tuple = HEIGHTS
    tau0: tuple = TAU0

    def __post_init__(self) -> None:
        super().__post_init__()
        grid = self.grid()
        if np.any(grid[:, 1] < MIN_HEIGHT - 1e-4):
            raise ValueError(
                f"heights must be >= {MIN_HEIGHT:g} cm (above the arm's reach), "
                f"got {list(self.heights)}"
            )
        if np.any(grid[:, 0] <= 0):
            raise ValueError(f"distances must be > 0 cm, got {list(self.distances)}")
        if np.any(grid.max(axis=0) <= grid.min(axis=0)):
            raise ValueError(
                "need at least two distances and two heights, got "
                f"{list(self.distances)} and {list(self.heights)}"
            )
        tau0 = np.asarray(self.tau0, np.float32)
        if tau0.shape != (2,) or not np.any(np.all(np.isclose(grid, tau0), axis=1)):
            raise ValueError(f"tau0 must be a point of the grid, got {self.tau0}")

    def grid(self) -> np.ndarray:
        """(K, 2) the product grid, distance varying slowest, cm."""
        return product_grid(self.distances, self.heights)


def default_config() -> Basketball2DConfig:
    """The 7 x 3 grid of the module doc (``Basketball2DConfig``'s defaults)."""
    return Basketball2DConfig()


class Basketball2D(Basketball):
    """The basketball task over tau = (basket distance, basket height) in cm.

    Args:
      config: a ``Basketball2DConfig`` (None: ``default_config()``).
      overrides: fields of the config to replace
        (``Basketball2D(heights=(135.0, 155.0))``).
    """

    name = "basketball2d"
    units = "cm"
    tau_dim = 2

    def __init__(self, config: Basketball2DConfig | None = None, **overrides):
        cfg = resolve(config, default_config, overrides)
        grid = cfg.grid()
        self.tau_values = grid  # (K, 2)
        self.tau_low = grid.min(axis=0)
        self.tau_high = grid.max(axis=0)
        self.tau0 = np.asarray(cfg.tau0, np.float32)
        super().__init__(cfg)
        self.tau_values = grid  # Basketball's __init__ set its 1-D grid

    def world(self, tau) -> BasketballWorld:
        """The hoop centre for tau = (distance, height) in cm, m (numpy or JAX)."""
        return BasketballWorld(
            hoop=np.array([1.0, 0.0, 0.0]) * self.to_si(tau[0])
            + np.array([0.0, 0.0, 1.0]) * self.to_si(tau[1])
        )
