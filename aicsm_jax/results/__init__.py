"""A study folder's files: reading, writing, validating and migrating them.

Files in the output folder:
- ``config.json``: the study spec, its fingerprint, the seeds, package
  versions, device, progress (``config``).
- ``checkpoint.npz``: the carried learner state after the last finished chunk,
  one array per leaf named by its path in the state (``state.power.theta``)
  (``checkpoint``).
- ``results.npz``: the histories (seeds, updates, ...) of the finished chunks
  and each seed's CSM database after the last of them (``db_*``)
  (``histories``).
- ``.aicsm_jax.lock``: the lock a running study holds on the folder
  (``io.FolderLock``).

``results.npz`` and ``checkpoint.npz`` carry the fingerprint of the study that
wrote them (a hash of its spec); loading and resuming check it against
``config.json``, so files of another study are refused, not mixed in. Files
of older versions of the package are read as they were written (named or
positional checkpoint leaves, leaves and histories added since, fingerprints
of a spec hashed with fields added since).

The study's chunk loop (``aicsm_jax.study``) knows none of this: it opens a
folder (``folder.open_folder``) and saves after each chunk
(``StudyFolder.save``).
"""

from aicsm_jax.results.checkpoint import leaf_names
from aicsm_jax.results.exceptions import ResultsError
from aicsm_jax.results.folder import (
    STUDY_FILES,
    StudyFolder,
    check_folder,
    open_folder,
)
from aicsm_jax.results.histories import RESULTS_MEMBERS, csm_database, load_results
from aicsm_jax.results.study_config import MAX_CONFIG_BYTES, load_config, no_fingerprint

__all__ = [
    "MAX_CONFIG_BYTES",
    "RESULTS_MEMBERS",
    "STUDY_FILES",
    "ResultsError",
    "StudyFolder",
    "check_folder",
    "csm_database",
    "leaf_names",
    "load_config",
    "load_results",
    "no_fingerprint",
    "open_folder",
]
