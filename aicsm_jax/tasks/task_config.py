"""What every built-in task's config holds: the physics backend and, for the arm
tasks, the episode, the batching and the solver.

Each task module declares its knobs next to it as a frozen dataclass that
extends one of these (``ball_in_cup.BallInCupConfig``, ...) with its
``default_config()``; ``aicsm_jax.tasks.load(name, config, overrides)`` builds
the task from one. A config checks its own fields when it is made (also by
``dataclasses.replace``), so a bad value fails before any model is compiled.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from numbers import Real
from typing import Any

from aicsm_jax import batching
from aicsm_jax.tasks.scene import IMPLS

BACKENDS = ("mjx", "c")


@dataclasses.dataclass(frozen=True, kw_only=True)
class TaskConfig:
    """The physics backend, which ``aicsm_jax.tasks.load`` applies.

    Attributes:
      backend: ``"mjx"`` (MuJoCo MJX in the JAX program; fast on a GPU) or
        ``"c"`` (MuJoCo C through ``jax.pure_callback``, ``c_backend.CTask``;
        fast on a CPU). The task class builds both; ``load`` wraps it for C.
      impl: MJX's implementation, ``"jax"`` or ``"warp"`` (MuJoCo Warp behind
        MJX's API, NVIDIA GPUs only); None leaves ``physics``'s own (MJX-JAX by
        default). Shorthand for ``physics={"impl": ...}``, merged into it.
    """

    backend: str = "mjx"
    impl: str | None = None

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be 'mjx' or 'c', got {self.backend!r}")
        if self.impl is not None and self.impl not in IMPLS:
            raise ValueError(f"impl must be one of {list(IMPLS)}, got {self.impl!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ArmConfig(TaskConfig):
    """What both LWR4+ tasks take (``arm_task.ArmTask``).

    Attributes:
      horizon: simulated seconds per rollout (each task sets its default). The
        DMP keeps its duration; a shorter horizon truncates the episode (for
        fast tests), a longer one lets the DMP settle at its goal. At least two
        control periods.
      batch_mode: ``"auto"`` (vmap on accelerators, ``lax.map`` on the CPU),
        ``"vmap"`` or ``"map"``; see ``aicsm_jax.batching``.
      map_batch_size: with ``lax.map``, worlds vmapped together per step (None:
        one world per step).
      physics: solver overrides (``scene.PHYSICS_KEYS``: iterations,
        ls_iterations, jacobian, tolerance, scan_unroll, impl, ...) for MJX and
        MuJoCo C alike, or a ``scene.PHYSICS_PRESETS`` name; docs/scenes.md
        gives each one's measured effect. None: the scene files' own.
    """

    horizon: float
    batch_mode: batching.BatchMode = "auto"
    map_batch_size: int | None = None
    physics: Mapping[str, Any] | str | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, Real):
            raise TypeError(f"make_task: horizon must be a number, got {h!r:.60}")
        batching.resolve(self.batch_mode)  # raises on a bad mode

    def physics_overrides(self) -> dict | str | None:
        """``physics`` with ``impl`` merged in (what the scene is built with)."""
        if self.impl is None:
            return self.physics
        from aicsm_jax.tasks.scene import check_physics

        return {**check_physics(self.physics), "impl": self.impl}


def resolve(config, default, overrides: Mapping[str, Any] | None):
    """The config a task is built with: ``config`` (None: ``default()``) with
    ``overrides`` replaced; TypeError for a config of another task."""
    base = default()
    cfg = base if config is None else config
    if not isinstance(cfg, type(base)):
        raise TypeError(
            f"config must be a {type(base).__name__}, got {type(cfg).__name__}"
        )
    return dataclasses.replace(cfg, **overrides) if overrides else cfg
