"""The one flag generator: dataclass fields -> argparse flags, without JAX.

``run``'s flags are the fields of ``LearnerConfig`` and an experiment's flags the
fields of its options dataclass; both live in modules that import JAX, scipy and
matplotlib, which take seconds to load. ``aicsm_jax.experiments.flag_table``
reads the flags from those modules and writes them into
``aicsm_jax/flags_table.json``, which this module reads, so that parsing and
``--help`` import none of them. After a change to a field, a preset, an
experiment or a physics setting, write the table again:

    python -m aicsm_jax.experiments.flag_table

tests/test_cli.py fails while the stored table and the modules differ.

``add_dataclass_flags`` turns a dataclass's rows of the table into flags (its
docstring's ``Attributes:`` give the help, ``docstring_attributes``); every
parser of the package (``aicsm-jax run``, the experiments' subcommands, the
scripts) builds its dataclass flags here, and the flag that ``run`` and the
experiments share beyond them (``add_allow_divergence``).
"""

from __future__ import annotations

import argparse
import functools
import json
import re
from pathlib import Path

# LearnerConfig fields whose flags predate the generated ones: the old name is
# kept (and shown first), the field's own name works too.
LEARNER_LEGACY_FLAGS = {
    "n_updates": "--updates",
    "n_init_updates": "--init-updates",
    "n_rollouts": "--rollouts",
    "csm_kernel": "--kernel",
    "csm_selection": "--selection",
}
# StudySpec's: the seed count is --seeds, as the experiments call it.
STUDY_LEGACY_FLAGS = {"n_seeds": "--seeds"}


TABLE_NAME = "flags_table.json"  # package data beside this module


@functools.cache
def table() -> dict:
    """The stored table (reads one JSON file; imports nothing heavy)."""
    text = (Path(__file__).parent / TABLE_NAME).read_text(encoding="utf-8")
    return json.loads(text)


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


def add_allow_divergence(parser) -> None:
    """``--allow-divergence``, one flag for ``run`` and the experiments
    (``run_study(..., allow_divergence=True)``)."""
    parser.add_argument(
        "--allow-divergence",
        action="store_true",
        help="go on where more than the share of one update's rollouts that "
        'docs/design.md sets ("Diverged rollouts") diverged; by default a '
        "study stops there",
    )


def flag_error(msg: str, fields, legacy=None) -> str:
    """A dataclass's refusal in the console's words: the field of ``fields``
    it starts with (``horizon must be ...``) becomes its flag (``--horizon
    must be ...``, or the older flag ``legacy`` maps it to, which ``--help``
    shows first); another message is left as it is."""
    field, _, rest = msg.partition(" ")
    if field in fields and rest:
        flag = (legacy or {}).get(field, f"--{field.replace('_', '-')}")
        return f"{flag} {rest}"
    return msg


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


# -- dataclass fields as flags ----------------------------------------------------
def _plain(text: str) -> str:
    return text.replace("``", "").replace("%", "%%")


def add_dataclass_flags(
    parser,
    name: str,
    rows: list[dict],
    legacy=None,
    several=(),
    *,
    only=None,
    given=None,
    types=None,
    aliases=None,
) -> list[str]:
    """Adds one flag per field of a dataclass, from its rows of the flag table
    (this module's ``table``: kind, choices, docstring, default), helped by its
    docstring, defaults shown; returns the fields.

    ``--field-name`` for every field (``legacy`` maps a field to an older flag
    that is kept as well, and shown first); Literal types give choices, bools a
    ``--x/--no-x`` pair, a tuple of numbers or strings (a row with ``nargs``)
    one or more values. A row with ``shown`` has a default that follows other
    flags (``derived_defaults``): it parses to None. A field in ``several``
    with choices takes a comma-separated list of them and parses to a tuple
    (its default too).

    Args:
      only: the fields to add, in the rows' order (default: every one).
      given: field -> (parsed default, shown default) where a flag not given
        parses to something else than the field's default (e.g. None: the
        command, or an experiment's preset, decides).
      types: field -> (argparse type, metavar) in place of the row's kind
        (e.g. ``preset_arg``, which imports the presets only when given).
      aliases: field -> more flags of it, shown after its own (another
        command's name for the quantity).
    """
    legacy, given, types = legacy or {}, given or {}, types or {}
    aliases = aliases or {}
    title = f"{name} (every field)" if only is None else name
    group = parser.add_argument_group(title)
    names = []
    for row in rows:
        field = row["name"]
        if only is not None and field not in only:
            continue
        own = f"--{field.replace('_', '-')}"
        flags = [*([legacy[field]] if field in legacy else []), own]
        flags += aliases.get(field, [])
        kw = _flag_kwargs(row, given.get(field), types.get(field))
        if field in several and "choices" in kw:
            kw["type"] = comma_list(own, kw.pop("choices"))
            kw["metavar"] += "[,...]"
        group.add_argument(*flags, **kw)
        names.append(field)
    return names


def _flag_kwargs(row: dict, given: tuple | None, typed: tuple | None) -> dict:
    """``add_argument``'s keywords of one row (see ``add_dataclass_flags``)."""
    kw: dict = {"dest": row["name"]}
    if typed is not None:
        kw["type"], kw["metavar"] = typed
    elif row["kind"] == "choices":
        kw["choices"] = list(row["choices"])
        kw["type"] = str
    elif row["kind"] == "bool":
        kw["action"] = argparse.BooleanOptionalAction
    else:
        kw["type"] = {"int": int, "float": float, "str": str}[row["kind"]]
        kw["metavar"] = row["kind"].upper()
    if "nargs" in row:
        kw["nargs"] = row["nargs"]
    if given is not None:
        kw["default"], shown = given
    elif "shown" in row:
        shown = row["shown"]
        kw["default"] = None
    else:
        shown = row["default"]
        kw["default"] = row["default"]
    kw["help"] = f"{_plain(row['doc'])} (default: {shown})"
    if "choices" in kw and "metavar" not in kw:
        kw["metavar"] = "{" + ",".join(map(str, kw["choices"])) + "}"
    return kw


def comma_list(flag: str, choices: list):
    """An argparse type: ``a,b`` -> ``("a", "b")``, each one of ``choices``."""

    def parse(text: str) -> tuple:
        items = tuple(x.strip() for x in str(text).split(","))
        bad = [x for x in items if x not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f"{flag} takes one or more of {choices}, comma-separated; got {text!r}"
            )
        return items

    return parse
