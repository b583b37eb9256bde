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

__version__ = "0.1.0"

# The names below are imported when first used (PEP 562), so that importing
# the package, or starting the console script, does not import JAX at once: a
# Ctrl-C while it starts reaches the command line's handler.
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


def __getattr__(name: str):
    import importlib

    if name in _MODULES:
        return importlib.import_module(f"aicsm_jax.{name}")
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'aicsm_jax' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_MODULES, *_NAMES])


__all__ = [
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
