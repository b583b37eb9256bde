"""Tasks: MuJoCo MJX scenes (ball-in-a-cup, basketball) and an analytic toy task."""

from __future__ import annotations

from aicsm_jax.tasks.base import RolloutResult, Task, check_inputs

TASK_NAMES = ("ball_in_cup", "basketball", "toy")


def make_task(name: str, **kwargs) -> Task:
    """Returns the task called ``name`` built with ``kwargs``.

    Raises:
      ValueError: for an unknown name.
    """
    if name == "ball_in_cup":
        from aicsm_jax.tasks.ball_in_cup import BallInCup

        return BallInCup(**kwargs)
    if name == "basketball":
        from aicsm_jax.tasks.basketball import Basketball

        return Basketball(**kwargs)
    if name == "toy":
        from aicsm_jax.tasks.toy import ToyTask

        return ToyTask(**kwargs)
    raise ValueError(f"task must be one of {TASK_NAMES}, got {name!r}")


__all__ = ["TASK_NAMES", "RolloutResult", "Task", "check_inputs", "make_task"]
