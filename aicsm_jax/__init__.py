"""aicsm_jax: Active Incremental Learning of a Contextual Skill Model, in JAX + MJX.

The public API:

- math modules: :mod:`dmp`, :mod:`power`, :mod:`gp`, :mod:`csm`,
  :mod:`learning_rate`, :mod:`acquisition`;
- tasks: :func:`make_task` (``ball_in_cup``, ``basketball``, ``toy``);
- learners: :class:`LearnerConfig`, :class:`Learner`, :func:`make_run`;
- studies: :class:`StudySpec`, :func:`run_study`, :func:`load_results`.
"""

__version__ = "0.1.0"

import os as _os


def _single_threaded_cpu_eigen() -> None:
    """Work around XLA CPU's intra-op (Eigen) thread pool wedging.

    A batched Cholesky (jaxlib's LAPACK kernel parallelises over the batch on
    that pool) hung a da Silva study with every pool thread idle and the
    kernel waiting on them; the same pool is where a vmapped graph is known to
    wedge (--xla_cpu_multi_thread_eigen=false is the known cure). Our CPU work
    is MuJoCo C on its own threads and small GP algebra, so a single-threaded
    Eigen costs little. It only takes effect if set before JAX starts its CPU
    backend; set AICSM_JAX_CPU_MULTITHREAD_EIGEN=1 to keep XLA's default.
    """
    if _os.environ.get("AICSM_JAX_CPU_MULTITHREAD_EIGEN") == "1":
        return
    flags = _os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:
        _os.environ["XLA_FLAGS"] = (flags + " --xla_cpu_multi_thread_eigen=false").strip()


_single_threaded_cpu_eigen()

from aicsm_jax import acquisition, csm, dmp, gp, learning_rate, power
from aicsm_jax.learners import History, Learner, LearnerConfig, make_run
from aicsm_jax.study import StudySpec, load_results, run_study
from aicsm_jax.tasks import make_task

__all__ = [
    "History",
    "Learner",
    "LearnerConfig",
    "StudySpec",
    "acquisition",
    "csm",
    "dmp",
    "gp",
    "learning_rate",
    "load_results",
    "make_run",
    "make_task",
    "power",
    "run_study",
]
