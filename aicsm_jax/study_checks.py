"""What a study refuses of its task: before it is built, and after each chunk.

Before: a task that does not load, does not meet the protocol or fails on its
demonstration (``load_checked_task``). After each chunk, before the study goes
on: rewards of the CSM that are not finite or out of range (``check_chunk``),
and more diverged rollouts in one update than ``analysis.MAX_DIVERGED_SHARE``
(``check_divergence``; ``allowing_divergence`` lets studies go on past it).
The first update with a diverged rollout is always warned of, on stderr.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging

import numpy as np

import aicsm_jax.logs  # noqa: F401 - the package's default handler
from aicsm_jax import analysis
from aicsm_jax.machine import check_rollout
from aicsm_jax.spec import StudySpec
from aicsm_jax.tasks import TASK_NAMES, load_task, protocol

log = logging.getLogger(__name__)


class DivergenceError(RuntimeError):
    """More than ``analysis.MAX_DIVERGED_SHARE`` of one update's rollouts
    diverged, and the study was not told to go on (``allow_divergence``)."""


# Whether a study goes on past the divergence limit where its caller does not
# say (``allowing_divergence``: the experiments' ``--allow-divergence``).
_ALLOW_DIVERGENCE = contextvars.ContextVar("allow_divergence", default=False)


@contextlib.contextmanager
def allowing_divergence(allow: bool = True):
    """Within the block, ``run_study`` calls that do not say otherwise go on
    past the divergence limit (``allow_divergence``)."""
    token = _ALLOW_DIVERGENCE.set(bool(allow))
    try:
        yield
    finally:
        _ALLOW_DIVERGENCE.reset(token)


def divergence_allowed() -> bool:
    """Whether studies that do not say otherwise go on past the limit."""
    return _ALLOW_DIVERGENCE.get()


def load_checked_task(spec: StudySpec):
    """The spec's task; a user task (not built-in) is also run once on its
    demonstration, so one that returns NaN or rewards out of range fails now."""
    task = load_task(spec.task, **spec.task_kwargs)
    check_rollout(task, spec.learner.n_rollouts)
    if not (isinstance(spec.task, str) and spec.task in TASK_NAMES):
        protocol.probe(task)
    return task


def check_chunk(task, hist, done: int) -> None:  # done: before the chunk
    """Fails the study, before the chunk is saved, where the task's rewards of
    the CSM are not finite or out of their range (``protocol.REWARD_RANGES``)."""
    for f, (lo, hi) in protocol.REWARD_RANGES.items():
        v = np.asarray(getattr(hist, f))  # (seeds, n, K)
        bad = ~np.isfinite(v) | (v < lo - 1e-6) | (v > hi + 1e-6)
        if bad.any():
            s, j, k = (int(x[0]) for x in np.nonzero(bad))
            tau = np.asarray(task.tau_values)[k]
            raise protocol.TaskValueError(
                f"{protocol.task_label(task)!r} returned {f} {float(v[s, j, k])} "
                f"at tau {tau} (seed {s}, update {done + j + 1}); a task's "
                f"{f} must be finite and in [{lo:g}, {hi:g}]: the study stops "
                "(its finished chunks are kept)"
            )


def check_divergence(spec, task, hists: dict, done: int, warned: set, report):
    """Warns (one line on stderr) at the first update of each study in
    ``hists`` ({folder name: chunk History}) with diverged rollouts; raises
    DivergenceError where one update's share exceeds the limit, unless allowed.

    ``done``: updates before the chunk.
    """
    allow = divergence_allowed()
    n_roll = spec.learner.n_rollouts
    for name, hist in hists.items():
        d = analysis.diverged_per_update(
            hist.diverged_power, hist.diverged_eval, n_roll
        )
        for j in np.flatnonzero(d["power"] + d["evaluation"]):
            what = _diverged_line(spec, task, name, d, j, done)
            if name not in warned:
                warned.add(name)
                _warn(
                    report,
                    f"warning: {what}; a diverged rollout (NaN or exploding "
                    "physics) is scored as the worst result, so the study "
                    "learns as if those policies had failed",
                )
            share = float(d["share"][j])
            if share > analysis.MAX_DIVERGED_SHARE and not allow:
                raise DivergenceError(
                    f"{what}: {100 * share:.3g}% of the update's rollouts, more "
                    f"than the {100 * analysis.MAX_DIVERGED_SHARE:g}% a study "
                    'allows (docs/design.md, "Diverged rollouts"); the study '
                    "stops (its finished chunks are kept); resume it with "
                    "--resume --allow-divergence (allow_divergence=True) to go on"
                )


def _diverged_line(spec, task, name: str, d: dict, j: int, done: int) -> str:
    """``[task/name] n of m rollouts diverged at update u (...) at tau ...``."""
    taus = np.asarray(task.tau_values)
    per = d["per_tau"][j]
    at = ", ".join(
        f"{_tau_text(taus[k])} ({int(per[k])})" for k in np.flatnonzero(per)[:6]
    )
    more = f" and {np.count_nonzero(per) - 6} more" if np.count_nonzero(per) > 6 else ""
    units = getattr(task, "units", "")
    return (
        f"[{spec.task_name}/{name}] {int(d['power'][j] + d['evaluation'][j])} of "
        f"{d['rollouts']} rollouts diverged at update {done + j + 1} (PoWER "
        f"{int(d['power'][j])}, evaluation {int(d['evaluation'][j])}) at task "
        f"parameter {at}{more}{' ' + units if units else ''}"
    )


def _tau_text(tau) -> str:
    t = np.atleast_1d(np.asarray(tau, float))
    return f"{t[0]:g}" if t.size == 1 else "(" + ", ".join(f"{v:g}" for v in t) + ")"


def _warn(report, text: str) -> None:
    """A warning on stderr, above the progress bar where there is one; also
    with ``progress=None``: a divergence is never silent."""
    if report.mode == "bar":
        report.note(text)
    else:
        log.warning(text)
