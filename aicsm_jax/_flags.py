"""What the console script's parsers need, without importing JAX.

``run``'s flags are the fields of ``LearnerConfig`` and an experiment's flags the
fields of its options dataclass; both live in modules that import JAX, scipy and
matplotlib, which take seconds to load. ``aicsm_jax.experiments.flag_table``
reads the flags from those modules and writes them into
``aicsm_jax/_flags_table.py``, which this module reads, so that parsing and
``--help`` import none of them. After a change to a field, a preset, an
experiment or a physics setting, write the table again:

    python -m aicsm_jax.experiments.flag_table

tests/test_cli.py fails while the stored table and the modules differ.
"""

from __future__ import annotations

import argparse
import re


def table() -> dict:
    """The stored table (imports nothing heavy)."""
    from aicsm_jax._flags_table import TABLE

    return TABLE


def preset_metavar() -> str:
    """The --preset flag's names as --help shows them."""
    return "{" + ",".join(table()["learner_presets"]) + "}"


def preset_arg(text: str) -> str:
    """An argparse type: a name of ``learners.PRESETS`` (imported only where
    --preset is given)."""
    from aicsm_jax.learners import PRESETS

    if text not in PRESETS:
        raise argparse.ArgumentTypeError(
            f"invalid choice: {text!r} (choose from {', '.join(sorted(PRESETS))})"
        )
    return text


def docstring_attributes(cls) -> dict[str, str]:
    """The ``Attributes:`` section of a Google-style docstring: name -> text."""
    doc = cls.__doc__ or ""
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes:")
    except StopIteration:
        return {}
    out: dict[str, str] = {}
    indent = None
    name = None
    for ln in lines[start + 1 :]:
        if not ln.strip():
            if out:
                break
            continue
        lead = len(ln) - len(ln.lstrip())
        if indent is None:
            indent = lead
        if lead < indent:
            break
        m = re.match(r"([\w, ]+):\s*(.*)", ln.strip())
        if lead == indent and m:
            names = [n.strip() for n in m.group(1).split(",")]
            for n in names:
                out[n] = m.group(2)
            name = names
        elif name is not None:
            for n in name:
                out[n] += " " + ln.strip()
    return out


def derived_defaults() -> dict:
    """Fields whose command-line default is derived from another setting:
    field -> (shown default, function of the parsed args).

    (A function: it imports JAX, which parsing does not; the parser shows the
    default the stored table recorded.)
    """
    from aicsm_jax.power import DEFAULT_N_BEST, default_n_best

    return {
        "n_best": (
            f"min(n_rollouts, {DEFAULT_N_BEST})",
            lambda a: default_n_best(a.n_rollouts),
        )
    }
