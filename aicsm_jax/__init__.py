"""aicsm_jax: Active Incremental Learning of a Contextual Skill Model, in JAX + MJX.

The public API:

- math modules: :mod:`dmp`, :mod:`power`, :mod:`gp`, :mod:`csm`,
  :mod:`learning_rate`, :mod:`acquisition`;
- policy search behind one interface: :mod:`policy_search` (PoWER, evosax ES);
- tasks: :func:`make_task` (``ball_in_cup``, ``basketball``, ``basketball2d``,
  ``toy``); your own: the :class:`Task` protocol, :func:`check_task`,
  :func:`load_task` (a name, ``package.module:factory`` or a task object);
- learners: :class:`LearnerConfig`, :class:`Learner`, :func:`make_run`;
- studies: :class:`StudySpec` (one learner, or several run jointly),
  :func:`run_study`, :func:`load_results`,
  :mod:`export` (tidy rows, the learned CSM's policy),
  :func:`enable_compilation_cache`;
- analysis of a study's histories: :func:`updates_to_success`.

Each name is imported on first use (PEP 562), so ``import aicsm_jax`` and the
console script's ``--version`` and ``--help`` do not import JAX.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from aicsm_jax._version import __version__

# name -> the module that defines it
_NAMES = {
    "enable_compilation_cache": "aicsm_jax._cache",
    "updates_to_success": "aicsm_jax.analysis",
    "History": "aicsm_jax.learners",
    "Learner": "aicsm_jax.learners",
    "LearnerConfig": "aicsm_jax.learners",
    "make_run": "aicsm_jax.learners",
    "StudySpec": "aicsm_jax.study",
    "load_results": "aicsm_jax.study",
    "run_study": "aicsm_jax.study",
    "Task": "aicsm_jax.tasks",
    "check_task": "aicsm_jax.tasks",
    "load_task": "aicsm_jax.tasks",
    "make_task": "aicsm_jax.tasks",
}
_MODULES = (
    "acquisition",
    "csm",
    "dmp",
    "export",
    "gp",
    "learning_rate",
    "policy_search",
    "power",
)

if TYPE_CHECKING:  # what the names are, for type checkers and readers
    from aicsm_jax import (
        acquisition,
        csm,
        dmp,
        export,
        gp,
        learning_rate,
        policy_search,
        power,
    )
    from aicsm_jax._cache import enable_compilation_cache
    from aicsm_jax.analysis import updates_to_success
    from aicsm_jax.learners import History, Learner, LearnerConfig, make_run
    from aicsm_jax.study import StudySpec, load_results, run_study
    from aicsm_jax.tasks import Task, check_task, load_task, make_task


def __getattr__(name: str):
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
    elif name in _MODULES or (
        not name.startswith("__") and importlib.util.find_spec(f"{__name__}.{name}")
    ):  # any submodule, as when this file imported them all
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "__version__",
    "History",
    "Learner",
    "LearnerConfig",
    "StudySpec",
    "Task",
    "acquisition",
    "check_task",
    "csm",
    "dmp",
    "enable_compilation_cache",
    "export",
    "gp",
    "learning_rate",
    "load_results",
    "load_task",
    "make_run",
    "make_task",
    "policy_search",
    "power",
    "run_study",
    "updates_to_success",
]
