"""How a task block practises: one task (the thesis) or p = ``n_parallel``
tasks side by side, each with N / p of the update's rollouts.

The learner picks one of the two once, at construction; both answer

    task_idx, eisp, pw, par, lr = blocks.start(k_choose, k_csm, s, start, choose)
    up = blocks.update(s, pw, par, tau, task_idx, u, start, k_sample, k_next)
    par = blocks.empty(theta_demo)          # LearnerState.par (None: one task)

``update`` is one policy update of the block's search(es): its rollouts are run
here at a block's first update and were run by the previous update's physics
call otherwise (they depend only on the policy before). It returns the CSM's
provisional database, holding each practised task's current policy as its
newest sample, and ``sample_next``, the next update's rollouts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from aicsm_jax import csm, policy_search
from aicsm_jax._types import Array
from aicsm_jax.learners.state import ParallelState
from aicsm_jax.learners.task_grid import TaskGrid


class Practice(NamedTuple):
    """The outcome of one policy update of a block."""

    power: policy_search.PolicySearchState  # the single search (tau0's with p > 1)
    par: ParallelState | None  # the parallel searches
    db_prov: csm.Database  # D with the current policies as newest samples
    diverged: Array  # (N,) bool which of this update's rollouts diverged
    roll_idx: Array  # (N,) int32 the task index of each rollout
    roll_taus: Array  # (N,) or (N, k) the task parameter of each rollout
    sample_next: Callable[[], Array]  # (N, P) the next update's rollouts


def _carried(s):
    """The rollouts the previous update's physics call ran for this one."""
    return s.next_thetas, s.next_reward, s.next_diverged


class SingleTask:
    """The thesis: a block practises one task with all N rollouts."""

    def __init__(self, task, grid: TaskGrid, cfg, csm_cfg, search_cfg, sigma0):
        self.task, self.grid, self.N = task, grid, cfg.n_rollouts
        self.csm_cfg, self.search_cfg, self.sigma0 = csm_cfg, search_cfg, sigma0

    def empty(self, theta_demo: Array) -> None:
        return None

    def task_indices(self, task_idx: Array, par) -> Array:
        """(1,) the block's task (the slots of ``refit.record``)."""
        return task_idx[None]

    def start(self, k_choose, k_csm, s, start: Array, choose):
        """Lines 7-13 of Algorithm 2 where ``start``: the next task, its EISP,
        a search on it from the CSM's policy S(tau*), the model in force."""

        def new_block(st):
            idx_new, eisp_new, lr = choose(k_choose, st)
            theta_start = csm.predict(
                self.csm_cfg,
                csm.fit(k_csm, self.csm_cfg, st.db),
                self.grid.tau_vector(self.grid.tau_eval[idx_new]),
            )
            pw = policy_search.init(self.search_cfg, theta_start, self.sigma0)
            return idx_new, eisp_new, pw, lr

        def same(st):
            return st.task_idx, st.eisp, st.power, st.lr

        task_idx, eisp, pw, lr = jax.lax.cond(start, new_block, same, s)
        return task_idx, eisp, pw, s.par, lr

    def fresh(self, key: Array, pw, tau: Array):
        """The rollouts of an update run here: (thetas, rewards, diverged)."""

        def run(_):
            thetas = policy_search.sample(key, self.search_cfg, pw)
            res = self.task.evaluate(thetas, self.grid.repeat(tau, self.N))
            return thetas, res.reward_exp, res.diverged

        return run

    def update(self, s, pw, par, tau, task_idx, u, start, k_sample, k_next):
        """Line 14 (line 2 in the initial run) and lines 15-16 of Algorithm 2."""
        thetas, reward, div = jax.lax.cond(
            start | (u == 0),
            self.fresh(k_sample, pw, tau),
            lambda _: _carried(s),
            None,
        )
        roll_idx = jnp.broadcast_to(task_idx, (self.N,))
        pw = policy_search.update(self.search_cfg, pw, thetas, reward)
        db_prov = csm.add(s.db, self.grid.tau_vector(tau), policy_search.mean(pw))
        roll_taus = self.grid.repeat(tau, self.N)

        def sample_next():
            return policy_search.sample(k_next, self.search_cfg, pw)

        return Practice(pw, par, db_prov, div, roll_idx, roll_taus, sample_next)


class ParallelTasks(SingleTask):
    """``n_parallel`` = p > 1: a block after the initial run practises p tasks
    (the chooser's picks), each search on N / p rollouts; the initial run is
    the thesis's one search on tau0 (``SingleTask``'s)."""

    def __init__(self, task, grid, cfg, csm_cfg, search_cfg, sigma0, par_search_cfg):
        super().__init__(task, grid, cfg, csm_cfg, search_cfg, sigma0)
        self.par_search_cfg = par_search_cfg
        self.p, self.n_init, self.idx0 = cfg.n_parallel, cfg.n_init_updates, grid.idx0

    def empty(self, theta_demo: Array) -> ParallelState:
        thetas = jnp.broadcast_to(theta_demo, (self.p, theta_demo.shape[-1]))
        return ParallelState(
            task_idx=jnp.full(self.p, self.idx0, jnp.int32),
            power=jax.vmap(
                lambda th: policy_search.init(self.par_search_cfg, th, self.sigma0)
            )(thetas),
        )

    def task_indices(self, task_idx: Array, par: ParallelState) -> Array:
        return par.task_idx

    def start(self, k_choose, k_csm, s, start: Array, choose):
        """The block's p tasks (the chooser's picks) and their searches, each
        from the CSM's policy on its task; the task index is the first pick."""

        def new_block(st):
            picks, eisp_new, lr = choose(k_choose, st)
            model = csm.fit(k_csm, self.csm_cfg, st.db)
            thetas = jax.vmap(
                lambda t: csm.predict(self.csm_cfg, model, self.grid.tau_vector(t))
            )(self.grid.tau_eval[picks])
            pws = jax.vmap(
                lambda th: policy_search.init(self.par_search_cfg, th, self.sigma0)
            )(thetas)
            return picks[0], eisp_new, ParallelState(task_idx=picks, power=pws), lr

        def same(st):
            return st.task_idx, st.eisp, st.par, st.lr

        task_idx, eisp, par, lr = jax.lax.cond(start, new_block, same, s)
        return task_idx, eisp, s.power, par, lr

    def _taus(self, par: ParallelState) -> Array:
        """(N,) or (N, k) task parameters of the parallel rollouts, task by task."""
        return jnp.repeat(self.grid.tau_eval[par.task_idx], self.N // self.p, axis=0)

    def _sample(self, key: Array, par: ParallelState) -> Array:
        """(N, P) rollouts of the parallel searches, task by task."""
        keys = jax.random.split(key, self.p)
        th = jax.vmap(lambda k, st: policy_search.sample(k, self.par_search_cfg, st))(
            keys, par.power
        )
        return th.reshape(self.N, -1)

    def update(self, s, pw, par, tau, task_idx, u, start, k_sample, k_next):
        n0, N, p = self.n_init, self.N, self.p
        pw, par, db_prov, th_par, div = jax.lax.cond(
            u < n0,
            lambda _: self._update_single(s, pw, par, tau, u, k_sample, k_next),
            lambda _: self._update_par(s, pw, par, start, k_sample, k_next),
            None,
        )
        roll_idx = jnp.where(
            u < n0,
            jnp.full(N, self.idx0, jnp.int32),
            jnp.repeat(par.task_idx, N // p),
        )
        roll_taus = jnp.where(
            u < n0, self.grid.repeat(self.grid.tau_eval[self.idx0], N), self._taus(par)
        )
        return Practice(pw, par, db_prov, div, roll_idx, roll_taus, lambda: th_par)

    def _update_single(self, s, pw, par, tau, u, k_sample, k_next):
        """The initial run: the thesis's one search on tau0. Returns (its
        state, ParallelState, provisional D, next rollouts, which of this
        update's rollouts diverged)."""
        thetas, reward, div = jax.lax.cond(
            u == 0, self.fresh(k_sample, pw, tau), lambda _: _carried(s), None
        )
        pw = policy_search.update(self.search_cfg, pw, thetas, reward)
        db_prov = csm.add(s.db, self.grid.tau_vector(tau), policy_search.mean(pw))
        nxt = policy_search.sample(k_next, self.search_cfg, pw)
        return pw, par, db_prov, nxt, div

    def _update_par(self, s, pw, par, start, k_sample, k_next):
        """A block: one update of each task's search on its N / p rollouts.
        Returns (the tau0 search, ParallelState, provisional D holding every
        task's current policy, next rollouts, which of this update's rollouts
        diverged)."""
        p, n = self.p, self.N // self.p

        def fresh(_):
            th = self._sample(k_sample, par)
            res = self.task.evaluate(th, self._taus(par))
            return th, res.reward_exp, res.diverged

        thetas, reward, div = jax.lax.cond(start, fresh, lambda _: _carried(s), None)
        pws = jax.vmap(
            lambda st, th, r: policy_search.update(self.par_search_cfg, st, th, r)
        )(par.power, thetas.reshape(p, n, -1), reward.reshape(p, n))
        par = par._replace(power=pws)
        means = jax.vmap(policy_search.mean)(pws)  # (p, P)
        db_prov = s.db
        for j in range(p):
            tau_j = self.grid.tau_eval[par.task_idx[j]]
            db_prov = csm.add(db_prov, self.grid.tau_vector(tau_j), means[j])
        return pw, par, db_prov, self._sample(k_next, par), div
