"""The PoWER runs of 5.1.1 and 5.2: every (seed, tau) from the demo, one batch.

``power_runs`` runs them; a ``PowerRunCache`` (the driver owns one per
console run, ``runner.Driver``) keeps them, so that ``all`` runs
csm-optima's and learning-rate's taus of one task once.
"""

from __future__ import annotations

import logging

import jax
import jax.numpy as jnp
import numpy as np

import aicsm_jax.logs  # noqa: F401 - the package's default handler
from aicsm_jax import analysis, power_curves
from aicsm_jax.experiments.common import grid_index, kwargs_key, task_kwargs
from aicsm_jax.study import seed_keys

log = logging.getLogger(__name__)


class PowerRunCache:
    """PoWER runs kept in memory, by what fixes a batch (``power_key``): a
    later call for a subset of a batch's taus takes its curves from here."""

    def __init__(self) -> None:
        self._runs: dict[tuple, tuple[list[float], power_curves.PowerCurves]] = {}

    def get(self, key: tuple, taus: list[float]) -> power_curves.PowerCurves | None:
        """The curves of ``taus`` (leaves (U+1, S, T, ...)) from a batch of
        ``key`` that ran every one of them, else None."""
        hit = self._runs.get(key)
        if hit is None or not set(taus) <= set(hit[0]):
            return None
        idx = np.array([hit[0].index(t) for t in taus])
        return jax.tree.map(lambda x: x[:, :, idx], hit[1])

    def put(self, key: tuple, taus: list[float], cur: power_curves.PowerCurves):
        """Keeps the curves of a batch of ``key`` on ``taus``."""
        self._runs[key] = (list(taus), cur)


def power_key(task, o) -> tuple:
    """What fixes a batch of runs: the task, the seeds and PoWER's sizes."""
    kw = kwargs_key(task_kwargs(task.name, o))
    return (
        task.name,
        kw,
        int(o.seeds),
        int(o.seed),
        int(o.updates),
        int(o.rollouts),
        int(o.n_best),
    )


def power_rollouts(n_seeds: int, n_taus: int, n_updates: int, n_rollouts: int):
    """Rollouts of ``power_runs``: the demo, then per update N + the mean policy."""
    return n_seeds * n_taus * (1 + n_updates * (n_rollouts + 1))


def power_runs(
    task, taus: np.ndarray, o, cache: PowerRunCache | None = None
) -> tuple[power_curves.PowerCurves, int]:
    """PoWER on every (seed, tau): curves with leaves (U+1, S, T, ...).

    The key of (seed s, tau) is fold_in(seed key s, grid index of tau), so a
    curve does not depend on which other seeds or taus run beside it; with a
    ``cache``, the runs are kept there and a later call for a subset of their
    taus (same sizes) takes them from it.

    Returns:
      (curves, the rollouts they rest on).
    """
    S, T = int(o.seeds), len(taus)
    U, N = int(o.updates), int(o.rollouts)
    if not 1 <= int(o.n_best) <= U * N:
        raise ValueError(
            f"n_best must lie in [1, updates * rollouts], got {int(o.n_best)}"
        )
    cfg = power_curves.config(task, U, N, int(o.n_best))
    rollouts = power_rollouts(S, T, U, N)
    key = power_key(task, o)
    want = [float(t) for t in taus]
    hit = None if cache is None else cache.get(key, want)
    if hit is not None:
        return hit, rollouts
    keys = seed_keys(int(o.seed), S)
    gidx = jnp.asarray(grid_index(task, taus))
    item_keys = jax.vmap(lambda k: jax.vmap(lambda i: jax.random.fold_in(k, i))(gidx))(
        keys
    ).reshape(S * T, -1)
    item_taus = jnp.tile(jnp.asarray(taus, jnp.float32), S)
    run = power_curves.make_power_curves(task, cfg)
    cur = run(power_curves.fold_in_keys(item_keys, U), item_taus)
    cur = jax.block_until_ready(cur)
    cur = jax.tree.map(
        lambda x: np.asarray(x).reshape(x.shape[0], S, T, *x.shape[2:]), cur
    )
    _warn_divergence(task, cur, N, taus)
    if cache is not None:
        cache.put(key, want, cur)
    return cur, rollouts


def _warn_divergence(task, cur, n_rollouts: int, taus) -> None:
    """One line on stderr where any of the runs' rollouts diverged."""
    tot = analysis.power_divergence_totals(cur, n_rollouts, taus)
    if tot["diverged"]:
        at = ", ".join(f"{t:g}" for t in tot["taus"][:6])
        log.warning(
            f"warning: [{task.name}/PoWER runs] {tot['diverged']:,} of "
            f"{tot['rollouts']:,} rollouts diverged (PoWER {tot['diverged_power']:,}, "
            f"mean policies {tot['diverged_eval']:,}), first at update "
            f"{tot['first_update']}, at task parameter {at} {task.units}; a diverged "
            "rollout (NaN or exploding physics) is scored as the worst result",
        )
