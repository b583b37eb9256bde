"""Writes the flag table the parsers read (``aicsm_jax._flags`` says why):

    python -m aicsm_jax.experiments.flag_table

``collect()`` reads the flags from the modules that define them (it imports
JAX); tests/test_cli.py checks the stored table against it.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from pathlib import Path

from aicsm_jax import _flags

TABLE_FILE = Path(_flags.__file__).with_name(_flags.TABLE_NAME)


def _field_kind(cls, f, hint) -> dict:
    """A dataclass field as a flag: its kind (choices, bool, int, float, str)
    and, for a Literal, its choices (an Optional field's None aside); a tuple
    of one kind (``tuple[int, ...]``) takes one or more values (``nargs``)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple and len(args) == 2 and args[1] is Ellipsis:
        return {**_field_kind(cls, f, args[0]), "nargs": "+"}
    base = [a for a in args if a is not type(None)] or [hint]
    if typing.get_origin(hint) is typing.Literal:
        base = [hint]
    if len(base) == 1 and typing.get_origin(base[0]) is typing.Literal:
        return {"kind": "choices", "choices": list(typing.get_args(base[0]))}
    if hint is bool:
        return {"kind": "bool"}
    if len(base) == 1 and base[0] in (int, float, str):
        return {"kind": base[0].__name__}
    raise TypeError(f"{cls.__name__}.{f.name}: no flag for type {hint}")


def _rows(cls, choices: dict | None = None, docs=None, only=None) -> list[dict]:
    """The flag table's rows of dataclass ``cls``: per field its kind, help
    (its docstring's ``Attributes:``, else ``docs``) and default; ``choices``
    gives a field's choices where its type cannot (a name table kept
    elsewhere); ``only``: the fields that are flags (default: every one)."""
    choices = choices or {}
    hints = typing.get_type_hints(cls)
    docs = {**(docs or {}), **_flags.docstring_attributes(cls)}
    derived = _flags.derived_defaults() if cls.__name__ == "LearnerConfig" else {}
    rows = []
    for f in dataclasses.fields(cls):
        if only is not None and f.name not in only:
            continue
        if f.name in choices:
            row = {"name": f.name, "kind": "choices", "choices": choices[f.name]}
        else:
            row = {"name": f.name, **_field_kind(cls, f, hints[f.name])}
        row["doc"] = docs.get(f.name, f.name)
        row["default"] = f.default
        if f.name in derived:
            row["shown"] = derived[f.name][0]
        rows.append(row)
    return rows


def collect() -> dict:
    """The table, read from the modules that define the flags (imports JAX)."""
    from aicsm_jax.experiments import EXPERIMENTS, REGISTRY, SCALES, time_model
    from aicsm_jax.experiments.common import OPTION_DOCS, own_fields
    from aicsm_jax.learners import PRESETS, LearnerConfig
    from aicsm_jax.spec import StudySpec
    from aicsm_jax.task_options import TaskOptions
    from aicsm_jax.tasks import TASK_NAMES
    from aicsm_jax.tasks.scene import IMPLS, PHYSICS_PRESETS

    task_options = _rows(
        TaskOptions, {"physics": sorted(PHYSICS_PRESETS), "impl": list(IMPLS)}
    )

    experiments = {
        name: {
            "section": e.section,
            "first_task_only": e.first_task_only,
            "options": _rows(
                e.options, docs={**OPTION_DOCS, **e.docs}, only=own_fields(e.options)
            ),
        }
        for name, e in ((n, REGISTRY[n]) for n in EXPERIMENTS)
    }
    return {
        "learner_config": _rows(LearnerConfig),
        "task_options": task_options,
        # StudySpec's other fields are TaskOptions' (seed, batch_mode), the
        # learners' or not numbers (task, task_kwargs)
        "study_spec": _rows(StudySpec, only=("n_seeds", "chunk")),
        "learner_presets": sorted(PRESETS),
        "physics_presets": sorted(PHYSICS_PRESETS),
        "impls": list(IMPLS),
        "task_names": list(TASK_NAMES),
        "experiments": experiments,
        "scales": list(SCALES),
        "time_model": _rows(time_model.TimeModel),
    }


def _flat(x) -> bool:
    """A value JSON writes on one line: a scalar, or a list or dict of scalars
    and lists of scalars (a row of the table)."""
    if isinstance(x, dict):
        return all(_flat(v) and not isinstance(v, dict) for v in x.values())
    if isinstance(x, list):
        return all(not isinstance(v, (dict, list)) for v in x)
    return True


def dumps(x, indent: int = 0) -> str:
    """JSON of ``x``, a row of the table to a line, so that its diffs show
    which flags changed."""
    if _flat(x) or not x:
        return json.dumps(x, ensure_ascii=False)
    pad, end = " " * (indent + 1), " " * indent
    if isinstance(x, dict):
        items = [f"{pad}{json.dumps(k)}: {dumps(v, indent + 1)}" for k, v in x.items()]
        return "{\n" + ",\n".join(items) + "\n" + end + "}"
    items = [pad + dumps(v, indent + 1) for v in x]
    return "[\n" + ",\n".join(items) + "\n" + end + "]"


def write() -> None:
    """Writes ``collect()`` into ``aicsm_jax/flags_table.json``."""
    TABLE_FILE.write_text(dumps(collect()) + "\n", encoding="utf-8")


if __name__ == "__main__":
    write()
    print(TABLE_FILE)
