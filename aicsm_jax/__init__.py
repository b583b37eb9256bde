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
"""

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
from aicsm_jax._version import __version__
from aicsm_jax.analysis import updates_to_success
from aicsm_jax.learners import History, Learner, LearnerConfig, make_run
from aicsm_jax.study import StudySpec, load_results, run_study
from aicsm_jax.tasks import Task, check_task, load_task, make_task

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
