"""Writes the flag table the parsers read (``aicsm_jax._flags`` says why):

    python -m aicsm_jax.experiments.flag_table

``collect()`` reads the flags from the modules that define them (it imports
JAX); tests/test_cli.py checks the stored table against it.
"""

from __future__ import annotations

import dataclasses
import pprint
import shutil
import subprocess
import sys
import typing
from pathlib import Path

from aicsm_jax import _flags

TABLE_FILE = Path(_flags.__file__).with_name("_flags_table.py")


def _field_kind(cls, f, hint) -> dict:
    """A dataclass field as a flag: its kind (choices, bool, int, float, str)
    and, for a Literal, its choices (an Optional field's None aside)."""
    args = typing.get_args(hint)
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


def _rows(cls, choices: dict | None = None) -> list[dict]:
    """The flag table's rows of dataclass ``cls``: per field its kind, help
    (its docstring's ``Attributes:``) and default; ``choices`` gives a field's
    choices where its type cannot (a name table kept elsewhere)."""
    choices = choices or {}
    hints = typing.get_type_hints(cls)
    docs = _flags.docstring_attributes(cls)
    derived = _flags.derived_defaults() if cls.__name__ == "LearnerConfig" else {}
    rows = []
    for f in dataclasses.fields(cls):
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
    from aicsm_jax.experiments import (
        EXPERIMENTS,
        REGISTRY,
        SCALES,
        ablation,
        time_model,
    )
    from aicsm_jax.experiments.common import COMMON
    from aicsm_jax.learners import PRESETS, LearnerConfig
    from aicsm_jax.task_options import TaskOptions
    from aicsm_jax.tasks import TASK_NAMES
    from aicsm_jax.tasks.scene import IMPLS, PHYSICS_PRESETS

    task_options = _rows(
        TaskOptions, {"physics": sorted(PHYSICS_PRESETS), "impl": list(IMPLS)}
    )

    def kind(f) -> str:
        if f.type in ("bool", bool):
            return "bool"
        return f.name if f.name in ("variants", "report_seeds") else "int"

    experiments = {
        name: {
            "section": REGISTRY[name].section,
            "first_task_only": REGISTRY[name].first_task_only,
            "fields": [
                [f.name, kind(f)]
                for f in dataclasses.fields(REGISTRY[name].options)
                if f.name not in COMMON
            ],
        }
        for name in EXPERIMENTS
    }
    return {
        "learner_config": _rows(LearnerConfig),
        "task_options": task_options,
        "learner_presets": sorted(PRESETS),
        "physics_presets": sorted(PHYSICS_PRESETS),
        "impls": list(IMPLS),
        "task_names": list(TASK_NAMES),
        "experiments": experiments,
        "scales": list(SCALES),
        "variants": list(ablation.VARIANTS),
        "time_model": {
            "step_ms": time_model.STEP_MS,
            "world_us": time_model.WORLD_US,
            "c_step_us": time_model.C_STEP_US,
        },
    }


def write() -> None:
    """Writes ``collect()`` into ``_flags_table.py``."""
    text = pprint.pformat(collect(), width=84, sort_dicts=False)
    TABLE_FILE.write_text(
        '"""Written by python -m aicsm_jax.experiments.flag_table; do not edit."""\n\n'
        f"TABLE = {text}\n"
    )
    beside = Path(sys.executable).with_name("ruff")  # a virtual environment's
    ruff = shutil.which("ruff") or (str(beside) if beside.exists() else None)
    if ruff:  # the committed file is ruff-formatted: keep its diffs small
        subprocess.run([ruff, "format", "-q", str(TABLE_FILE)], check=False)


if __name__ == "__main__":
    write()
    print(TABLE_FILE)
