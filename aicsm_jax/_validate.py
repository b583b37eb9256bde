"""The one numeric check of the package's dataclasses: a value against its rule.

Each refusal is one ``ValueError`` that starts with the field's name,
``"<name> must <rule>, got <value>"``, so that the console can turn the name
into its flag (``_flags.flag_error``). Several fields checked together (a
tuple of names) are said together: ``"n_steps and n_restarts must be >= 1,
got 300 and 0"``. A NaN passes no bound. This module imports nothing of the
package, so that every layer (the math modules included) may use it.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

INT32_MAX = 2**31 - 1  # the counters of a compiled loop are int32
F32_MAX = 3.4028234663852886e38  # float(numpy.finfo(numpy.float32).max)
# Bounds said as the powers of two they are.
_SAID = {INT32_MAX: "2**31 - 1", 2**32 - 1: "2**32 - 1"}


def said(bound) -> str:
    """A bound as a message writes it (``2**31 - 1``, ``0.0``, ``1``)."""
    return _SAID.get(bound, str(bound)) if isinstance(bound, int) else str(bound)


def require(ok: bool, names, values, rule: str, shown=str) -> None:
    """Raises ValueError ``"<names> must <rule>, got <values>"`` unless ``ok``.

    Args:
      names: a field's name, or a tuple of names said together.
      values: its value (a tuple of values, one per name).
      rule: what ``must`` is followed by (``"be >= 1"``, ``"lie in [0, 1]"``).
      shown: how a value is written (``str``, or ``repr`` for a wrong type).
    """
    if ok:
        return
    if isinstance(names, str):
        names, values = (names,), (values,)
    got = " and ".join(shown(v) for v in values)
    raise ValueError(f"{' and '.join(names)} must {rule}, got {got}")


def at_least(names, values, low, *, strict: bool = False, note: str = "") -> None:
    """Every value >= ``low`` (``strict``: > ``low``); ``note`` follows the rule
    (``" (0: off)"``)."""
    vals = (values,) if isinstance(names, str) else tuple(values)
    ok = all((v > low) if strict else (v >= low) for v in vals)
    require(ok, names, values, f"be {'>' if strict else '>='} {said(low)}{note}")


def at_most(name: str, value, high, *, words: str = "<=") -> None:
    """``value <= high``, the rule said with ``words`` (``"at most"``)."""
    require(value <= high, name, value, f"be {words} {said(high)}")


def within(name: str, value, low, high) -> None:
    """``low <= value <= high``: ``"<name> must lie in [low, high], got v"``."""
    require(low <= value <= high, name, value, f"lie in [{said(low)}, {said(high)}]")


def finite(name: str, value, low=None, *, strict: bool = False) -> None:
    """A finite number, and with ``low`` >= ``low`` (``strict``: >):
    ``"<name> must be a finite number >= 0, got nan"``."""
    ok = math.isfinite(value)
    rule = "be a finite number"
    if low is not None:
        ok = ok and ((value > low) if strict else (value >= low))
        rule += f" {'>' if strict else '>='} {said(low)}"
    require(ok, name, value, rule)


def finite_f32(name: str, value) -> None:
    """A number that float32 holds as a finite one."""
    ok = math.isfinite(value) and abs(value) <= F32_MAX
    require(ok, name, value, "be a finite number (float32)", shown=repr)


def of_type(name: str, value, integer: bool) -> None:
    """An integer (``integer``) or a real number, never a bool."""
    kind = Integral if integer else Real
    ok = isinstance(value, kind) and not isinstance(value, bool)
    rule = "be an integer" if integer else "be a real number"
    require(ok, name, value, rule, shown=repr)
