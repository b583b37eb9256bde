"""The MuJoCo C rollout that both tasks' C paths share.

``mujoco.rollout`` steps a batch of worlds on a pool of threads. What made our
C path slow was around it, not in it: every call built a new thread pool and
new ``MjData`` per thread, and every world's initial state was rebuilt from
scratch (for ball-in-a-cup, a jitted JAX call per world, which costs a device
dispatch on a GPU host). ``CRollout`` keeps one pool, its ``MjData`` and one
initial state per task parameter for the life of the task.
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS

# Task parameters whose C model and initial state are kept (least recently used
# dropped). Without a bound, 2,204 distinct task parameters through the API held
# 3.85 GB (about 1.7 MB each); a study uses its K evaluation values (15-25).
C_CACHE_SIZE = 256


class LRUCache(OrderedDict):
    """A dict that keeps its ``maxsize`` most recently used entries (thread-safe
    lookups; two callers may both make a missing entry, and one is kept)."""

    def __init__(self, maxsize: int = C_CACHE_SIZE):
        super().__init__()
        self.maxsize = int(maxsize)
        self._lru_lock = threading.Lock()

    def get_or_make(self, key, make: Callable):
        """The entry for key, made by ``make(key)`` if missing."""
        with self._lru_lock:
            if key in self:
                self.move_to_end(key)
                return self[key]
        value = make(key)
        with self._lru_lock:
            self[key] = value
            while len(self) > self.maxsize:
                self.popitem(last=False)
        return value


def cpu_cores() -> int:
    """Cores this process may use: its CPU affinity, capped by a cgroup quota.

    ``os.cpu_count()`` counts the host's cores, which in a container can be many
    more than the process gets; too many threads then slow MuJoCo C down. Only
    the cgroup-v2 quota at ``/sys/fs/cgroup/cpu.max`` is read (not cgroup v1,
    not a parent's quota); without one the affinity decides.
    """
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:
            quota, period = f.read().split()[:2]
        if quota != "max":
            n = min(n, max(1, int(int(quota) // int(period))))
    except (OSError, ValueError):
        pass
    return max(1, n)


class CRollout:
    """Cached thread pool, ``MjData`` and initial states for ``mujoco.rollout``.

    Args:
      n_substeps: physics steps per control step (each control is held for
        that many steps; the state is returned at the end of each control step).
      model_of: task parameter (rounded key) -> ``MjModel``.
      state0_of: task parameter (rounded key) -> full-physics initial state.
    """

    def __init__(
        self,
        n_substeps: int,
        model_of: Callable[[float], mujoco.MjModel],
        state0_of: Callable[[float], np.ndarray],
    ):
        self.n_substeps = int(n_substeps)
        self._model_of = model_of
        self._state0_of = state0_of
        self._state0 = LRUCache()
        self._pools: dict[int, tuple[mj_rollout.Rollout, list[mujoco.MjData]]] = {}
        # One pool's MjData must not be stepped by two callers at once (jax may
        # run the callbacks of several devices concurrently). The initial-state
        # cache is filled outside the lock: two callers may both build a state,
        # and either (equal) one is kept.
        self._lock = threading.Lock()

    @staticmethod
    def key(tau) -> float | tuple[float, ...]:
        """The cache key of a task parameter: a float, or a tuple for a vector."""
        if np.ndim(tau) == 0:
            return round(float(tau), 4)
        return tuple(round(float(v), 4) for v in np.ravel(tau))

    def state0(self, tau: float) -> np.ndarray:
        """The initial state for tau, built once (read-only view)."""

        def make(k):
            s = np.asarray(self._state0_of(k), float).copy()
            s.flags.writeable = False
            return s

        return self._state0.get_or_make(self.key(tau), make)

    def close(self) -> None:
        """Stops the thread pools (a later ``run`` starts new ones)."""
        with self._lock:
            for pool, _ in self._pools.values():
                pool.close()
            self._pools.clear()

    def _pool(self, n_threads: int, model: mujoco.MjModel):
        if n_threads not in self._pools:
            nthread = 0 if n_threads == 1 else n_threads
            pool = mj_rollout.Rollout(nthread=nthread)
            datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
            self._pools[n_threads] = (pool, datas)
        return self._pools[n_threads]

    def run(
        self,
        ctrl: np.ndarray,
        taus: Sequence[float],
        n_threads: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rolls out ctrl (B, n_control, nu) from each tau's initial state.

        ``taus`` is (B,), or (B, k) for a vector task parameter.

        Returns (state, sensordata) at the end of every control step:
        (B, n_control, nstate) and (B, n_control, nsensordata).
        """
        ctrl = np.asarray(ctrl, float)
        taus = np.asarray(taus, float)
        rows = taus.reshape(-1) if taus.ndim <= 1 else taus.reshape(taus.shape[0], -1)
        keys = [self.key(t) for t in rows]
        if ctrl.ndim != 3 or ctrl.shape[0] != len(keys):
            raise ValueError(
                f"ctrl must be (B, n_control, nu) with B = {len(keys)} task "
                f"parameters, got shape {ctrl.shape}"
            )
        models = [self._model_of(k) for k in keys]
        state0 = np.stack([self.state0(k) for k in keys])
        # One pool per thread count asked for; by default one thread per core
        # (a pool copes with fewer worlds than threads), so a task keeps one.
        n = n_threads or cpu_cores()
        sub = self.n_substeps
        with self._lock:
            pool, datas = self._pool(n, models[0])
            state, sens = pool.rollout(
                models, datas, state0, np.repeat(ctrl, sub, axis=1)
            )
        k = np.arange(sub - 1, ctrl.shape[1] * sub, sub)
        return state[:, k], sens[:, k]
