"""Tasks: MuJoCo MJX scenes (ball-in-a-cup, basketball) and an analytic toy task."""

from __future__ import annotations

from aicsm_jax.tasks.base import RolloutResult, Task, check_inputs

TASK_NAMES = ("ball_in_cup", "basketball", "toy")


def make_task(name: str, backend: str = "mjx", **kwargs) -> Task:
    """Returns the task called ``name`` built with ``kwargs``.

    Args:
      name: ``ball_in_cup``, ``basketball`` or ``toy``.
      backend: ``mjx`` (MuJoCo MJX in the JAX program; fast on a GPU) or ``c``
        (MuJoCo C through a callback; fast on a CPU), for the MuJoCo tasks.

    Raises:
      ValueError: for an unknown name or backend.
    """
    if backend not in ("mjx", "c"):
        raise ValueError(f"backend must be 'mjx' or 'c', got {backend!r}")
    task = _make(name, **kwargs)
    if backend == "c":
        from aicsm_jax.tasks.c_backend import CTask

        return CTask(task)
    return task


def _make(name: str, **kwargs) -> Task:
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
