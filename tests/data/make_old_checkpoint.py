"""Writes tests/data/old_checkpoint/: a toy study stopped after its first chunk,
as the code before named checkpoint leaves wrote it (``leaf_0000``, ...), and
tests/data/old_checkpoint_uninterrupted.npz: the same study's histories run
without a stop, by the same code.

Kept so that the fixtures can be remade and read; they were made with the
package at commit b08dd8a, from the repository root:
``PYTHONPATH=. python tests/data/make_old_checkpoint.py``. Rerunning it with
newer code writes the newer checkpoint format, not the old one.
"""

import contextlib
import shutil
from pathlib import Path

import numpy as np

from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import StudySpec, run_study

CFG = LearnerConfig(
    n_updates=4, n_init_updates=2, n_rollouts=4, n_best=4, gp_steps=5, gp_restarts=1
)
SPEC = StudySpec(task="toy", learner=CFG, n_seeds=2, chunk=2)
OUT = Path(__file__).parent / "old_checkpoint"
UNINTERRUPTED = Path(__file__).parent / "old_checkpoint_uninterrupted.npz"


class _Stop(Exception):
    pass


def _stop_after_first_chunk(update, metrics):
    if update == SPEC.chunk:  # the first chunk is on disk by now
        raise _Stop


if __name__ == "__main__":
    shutil.rmtree(OUT, ignore_errors=True)
    with contextlib.suppress(_Stop):
        run_study(SPEC, OUT, progress=None, callback=_stop_after_first_chunk)
    (OUT / ".aicsm_jax.lock").unlink(missing_ok=True)
    np.savez(UNINTERRUPTED, **run_study(SPEC, None, progress=None))
    print(sorted(p.name for p in OUT.iterdir()))
