"""The suite's compiled programs go to a folder of its own, not the user's.

`aicsm-jax run` and the experiments turn JAX's persistent compilation cache on
(`aicsm_jax._cache`), in `~/.cache/aicsm_jax/xla` unless `$AICSM_JAX_CACHE_DIR`
names another folder. Tests that call them, in this process or in a subprocess
(which inherits the environment), would fill the user's cache and read what an
earlier run left there, so a run's time would depend on the runs before it.
Each test process (each pytest-xdist worker) gets a fresh folder, removed at
its end; a test that needs another folder sets the variable itself.
"""

import atexit
import os
import shutil
import tempfile

from aicsm_jax._cache import ENV_VAR

_CACHE = tempfile.mkdtemp(prefix="aicsm-jax-test-cache-")
os.environ[ENV_VAR] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
