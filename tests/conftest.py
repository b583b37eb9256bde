"""One compilation cache per test run, shared by its workers, not the user's;
XLA's CPU programs compiled without its fusion emitters (below).

`aicsm-jax run` and the experiments turn JAX's persistent compilation cache on
(`aicsm_jax._cache`), in `~/.cache/aicsm_jax/xla` unless `$AICSM_JAX_CACHE_DIR`
names another folder. Tests that call them, in this process or in a subprocess
(which inherits the environment), would fill the user's cache and read what an
earlier run left there, so a run's time would depend on the runs before it.

So a run gets a fresh folder, made by the process pytest was started in and
removed at its end. Its pytest-xdist workers inherit that process's
environment and use the same folder, so a program one worker (or one of its
subprocesses) compiled is read, not compiled again, by the other: most tests
build the same toy study, and compiling it is most of their time. The tests'
own processes use the cache too (through JAX's environment variables, read
when JAX is imported), and every program is kept, however fast it compiled,
since the many small ones of a toy study add up. A run still starts cold: the
folder is empty at its start. A cached program is the compiled program itself,
so no number changes (the byte-identical regression tests run with it). A test
that needs another folder sets the variables itself.
"""

import atexit
import os
import shutil
import sys
import tempfile

from aicsm_jax._cache import ENV_VAR

# The run's folder, as the first process made it; its workers inherit it.
_RUN_CACHE = "_AICSM_JAX_SUITE_CACHE"


def _run_cache() -> str:
    inherited = os.environ.get(_RUN_CACHE)
    if os.environ.get("PYTEST_XDIST_WORKER") and inherited:
        return inherited  # the folder belongs to the process that made it
    folder = tempfile.mkdtemp(prefix="aicsm-jax-test-cache-")
    os.environ[_RUN_CACHE] = folder
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


_CACHE = _run_cache()
os.environ[ENV_VAR] = _CACHE
os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
# XLA's CPU programs are compiled without its fusion emitters (the older loop
# emitters instead): most of the suite's time is compiling the many small
# programs of toy studies, which then run for milliseconds, and these compile
# faster (test_learners' chunk and fused-call tests, one process on an idle
# 2-core machine: 45 s of CPU instead of 69 with XLA's defaults; LLVM's
# optimisation level 1 instead of 2 gained nothing there). The numbers are the
# same: the whole suite, its byte-identical and regression records (written
# with XLA's defaults) included, passes either way. A run that sets the flag
# itself keeps its own.
_XLA_FLAGS = os.environ.get("XLA_FLAGS", "")
_NO_FUSION_EMITTERS = "--xla_cpu_use_fusion_emitters=false"
if "xla_cpu_use_fusion_emitters" not in _XLA_FLAGS:
    os.environ["XLA_FLAGS"] = f"{_XLA_FLAGS} {_NO_FUSION_EMITTERS}".strip()
if "jax" in sys.modules:  # imported before this file (a plugin): set it directly
    from aicsm_jax._cache import enable_compilation_cache

    enable_compilation_cache(_CACHE, min_compile_time_s=0)


# The files that take longest, longest first (by the sums of their tests'
# durations in a run of the whole suite on 2 cores). pytest-xdist gives each
# worker a whole file (`--dist loadfile`) in the order of collection
# (`--no-loadscope-reorder`: its default order is by number of tests, which put
# the files of a few long studies last); starting the long ones first lets the
# short ones fill in, so the workers finish together. A file missing here only
# starts later; the order never changes what is tested.
LONG_FILES = (
    "test_learners.py",
    "test_study.py",
    "test_scripts.py",
    "test_policy_search.py",
    "test_gp.py",
    "test_examples.py",
    "test_c_backend.py",
    "test_mjx_parity.py",
    "test_ball_in_cup.py",
    "test_acquisition.py",
    "test_reliability.py",
    "test_cli.py",
    "test_learning_rate.py",
    "test_basketball.py",
    "test_divergence.py",
    "test_choose_learner.py",
    "test_csm.py",
    "test_dmp.py",
)


def pytest_collection_modifyitems(config, items):
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return  # one process (`-n 0`): the order of the files stays theirs
    rank = {name: i for i, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
