"""Progress of a study: a bar with an ETA on stderr, and a callback for users.

``run_study(..., progress="bar")`` (the default) draws a tqdm bar over the
policy updates on stderr, after a "compiling ..." notice: the first chunk
includes XLA's compilation of the study's programs (minutes on a CPU, tens of
seconds on a GPU), so its ETA is only right from the second chunk on.
``progress`` may also be a function of one line (called once per chunk, and
with the "resuming" notice; e.g. ``print``) or ``None`` (silent).
``callback(update, metrics)`` is called for
every policy update, once its chunk has finished, with the numbers of
:func:`update_metrics`; log them to any tool (CSV, TensorBoard, W&B) without
this package depending on it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import numpy as np

Say = Callable[[str], None]


def update_metrics(hist, j: int) -> dict:
    """The per-seed means (and stds) of update ``j`` of a chunk's History.

    Returns a dict of floats: ``sp_exp``, ``sp_exp_std``, ``sp_lin``,
    ``success_rate``, ``success_rate_std``, ``rollouts`` (mean cumulative
    rollouts per seed).
    """
    sp = np.asarray(hist.sp_exp)[:, j]
    sr = np.asarray(hist.success_rate)[:, j]
    return {
        "sp_exp": float(sp.mean()),
        "sp_exp_std": float(sp.std()),
        "sp_lin": float(np.asarray(hist.sp_lin)[:, j].mean()),
        "success_rate": float(sr.mean()),
        "success_rate_std": float(sr.std()),
        "rollouts": float(np.asarray(hist.rollouts)[:, j].mean()),
    }


class StudyProgress:
    """What a study reports while it runs (see the module docstring).

    Args:
      progress: ``"bar"``, a function of one line, or ``None``.
      total: policy updates of the study.
      label: shown before the bar and the lines, e.g. ``"toy/active"``.
    """

    def __init__(self, progress, total: int, label: str):
        if not (progress is None or progress == "bar" or callable(progress)):
            raise ValueError(
                f"progress must be 'bar', a function or None, got {progress!r}"
            )
        self.mode = progress
        self.total = int(total)
        self.label = label
        self._bar = None

    def note(self, text: str) -> None:
        """A notice (resuming, compiling): on stderr for the bar, else a line."""
        if self.mode == "bar":
            if self._bar is not None:
                self._bar.write(text, file=sys.stderr)
            else:
                print(text, file=sys.stderr, flush=True)
        elif self.mode is not None:
            self.mode(text)

    def start(self, done: int) -> None:
        """Before the first chunk (which compiles)."""
        if self.mode == "bar" and done < self.total:
            self.note(
                f"[{self.label}] compiling the study's programs (the first chunk "
                "includes XLA compilation: minutes on a CPU; a 'Very slow "
                "compile?' message from XLA meanwhile is harmless) ..."
            )
        if self.mode == "bar":
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=self.total,
                initial=done,
                desc=self.label,
                unit="update",
                file=sys.stderr,
                dynamic_ncols=True,
            )

    def chunk(self, done: int, n: int, metrics: dict, seconds: float) -> None:
        """After a chunk of ``n`` updates; ``metrics`` of its last update."""
        if self.mode == "bar":
            self._bar.set_postfix(
                SP=f"{metrics['sp_exp']:.3f}",
                success=f"{metrics['success_rate'] * 100:.0f}%",
                refresh=False,
            )
            self._bar.update(n)
        elif self.mode is not None:
            self.mode(
                f"[{self.label}] updates {done}/{self.total}: "
                f"SP {metrics['sp_exp']:.3f} +- {metrics['sp_exp_std']:.3f}, "
                f"success {metrics['success_rate'] * 100:.0f}% ({seconds:.1f} s)"
            )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
