"""The tasks of one run of the experiments, each made once: ``TaskCache``.

The driver (``runner``) owns one cache per console run and hands each
experiment its task and, for the study specs, the task's source. A user task
(``"package.module:factory"``) is named by its factory in a study's spec (so
that a resumed study rebuilds it) and by its ``name`` in the folders; the cache
is where the two meet, and where two user tasks whose folders would be the
same are refused.
"""

from __future__ import annotations

from typing import Any

from aicsm_jax.experiments.common import kwargs_key
from aicsm_jax.io import path_component
from aicsm_jax.task_options import TaskOptions, task_kwargs
from aicsm_jax.tasks import TASK_NAMES, load_task, protocol


class TaskCache:
    """Tasks by (``--task`` value, task options), and each user task's names."""

    def __init__(self) -> None:
        self._tasks: dict[tuple, Any] = {}
        # A user task's name -> the "package.module:factory" that made it, and back.
        self._sources: dict[str, str] = {}
        self._names: dict[str, str] = {}

    def get(self, name: str, o: TaskOptions):
        """The task of these options, made once per cache.

        ``name`` is a built-in task or ``"package.module:factory"`` (called with
        ``task_kwargs(name, o)``: ``horizon``, ``physics`` and ``backend`` where
        given); a user task's studies name its factory (``source``) and its
        folders its ``name`` (``folder``).

        Raises:
          TaskError: a task that cannot be loaded or does not meet the protocol;
            a user task named as a built-in one, or two factories whose tasks
            have the same name (``TaskValueError``).
        """
        kw = task_kwargs(name, o)
        key = (name, kwargs_key(kw))
        if key not in self._tasks:
            task = load_task(name, **kw)
            if protocol.is_factory(name):
                self._register(name, task.name)
            self._tasks[key] = task
        return self._tasks[key]

    def _register(self, source: str, task_name: str) -> None:
        """Records a user task's factory and name; refuses names that clash."""
        if task_name in TASK_NAMES:
            raise protocol.TaskValueError(
                f"the task of {source!r} is named {task_name!r}, as a built-in "
                "task is; the experiments name studies and folders by a "
                "task's name, so give it a name of its own"
            )
        clash = [
            src
            for n, src in self._sources.items()
            if src != source and path_component(n) == path_component(task_name)
        ]
        if clash:
            raise protocol.TaskValueError(
                f"the tasks of {clash[0]!r} and {source!r} have names that give "
                f"the same folder {path_component(task_name)!r}"
            )
        if self._sources.setdefault(task_name, source) != source:
            raise protocol.TaskValueError(
                f"the tasks of {self._sources[task_name]!r} and {source!r} are both "
                f"named {task_name!r}; their folders would be the same"
            )
        self._names[source] = task_name

    def source(self, task_name: str) -> str:
        """What a study's spec names for the task called ``task_name`` (``get``):
        the built-in name, or the factory that made the user task of that name."""
        return self._sources.get(task_name, task_name)

    def folder(self, name: str) -> str:
        """The folder ``OUT/<experiment>/<folder>`` of the ``--task`` value
        ``name``: the task's ``name`` (the built-in name, or a user task's once
        ``get`` has made it), as one path component (``io.path_component``: a
        user task's name is data, never a path)."""
        return path_component(self._names.get(name, name))
