"""The schedule core of every learner: the initial PoWER run on tau0, then
blocks of updates on the tasks a chooser picks, with the fused physics calls.

``Learner`` composes, once at construction, the pieces its config selects: the
chooser of the next task (``active``, ``random``, ``dasilva``; a joint learner
switches over one per config), how a block practises (``blocks.SingleTask``
or ``blocks.ParallelTasks``) and whether the improvements for the online
refit of J(t) are recorded (``refit``). Its step function only calls them.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from aicsm_jax import csm, learning_rate, policy_search, power
from aicsm_jax._types import Array
from aicsm_jax.learners import active, blocks, dasilva, refit
from aicsm_jax.learners import random as random_chooser
from aicsm_jax.learners.config import JOINT_FIELDS, LearnerConfig
from aicsm_jax.learners.context import Context, make_context
from aicsm_jax.learners.state import (
    OPTIONAL,
    History,
    LearnerState,
    carried,
    keep_only,
)
from aicsm_jax.learners.task_grid import TaskGrid
from aicsm_jax.tasks.protocol import Task

# The chooser module of each ``LearnerConfig.learner``.
CHOOSERS = {"active": active, "random": random_chooser, "dasilva": dasilva}


def _chooser(ctx: Context):
    """``choose(key, s, mu) -> (task index, EISP, lr)`` of ``ctx``'s config."""
    mod = CHOOSERS[ctx.cfg.learner]

    def choose(key: Array, s: LearnerState, mu=None):
        return mod.choose(key, ctx, mod.view(ctx, s), mu)

    return choose


def _check_joint(cfg: LearnerConfig, joint) -> None:
    """Raises ValueError for a joint config that differs from ``cfg`` outside
    ``JOINT_FIELDS`` or in its block schedule."""
    for c in joint:
        c.validate()
        diff = [
            f.name
            for f in dataclasses.fields(cfg)
            if f.name not in JOINT_FIELDS and getattr(c, f.name) != getattr(cfg, f.name)
        ]
        if diff or c.block_updates != cfg.block_updates or c.selection != cfg.selection:
            raise ValueError(
                f"a joint learner's configs may differ only in {JOINT_FIELDS} "
                f"and keep one block schedule; {c.learner!r} differs from "
                f"{cfg.learner!r} in {diff or ['the block schedule']}"
            )


class Learner:
    """A learner bound to one task: ``init``, ``advance(state, n, u0)``, ``run``.

    The methods are pure functions of their arguments; jit and vmap them (the
    study does) to run many seeds at once.

    Args:
      task: the task (``aicsm_jax.tasks``), or its name.
      cfg: the learner's settings.
      fuse_physics: run the CSM's evaluation and the next update's rollouts as
        one physics call (False: two calls; the same run, for tests).
      joint: further configs run by the same program (a *joint* learner):
        ``init(key, i)`` starts a run of ``(cfg, *joint)[i]``. They may differ
        from ``cfg`` only in ``JOINT_FIELDS`` and must keep its block schedule
        (active and random, or eq. 38's variants), so that a batch of
        (config, seed) pairs runs as one program with the sequential physics
        calls of one run; each run equals the run of its config alone.
    """

    def __init__(
        self, task: Task, cfg: LearnerConfig, joint=(), fuse_physics: bool = True
    ):
        if not isinstance(cfg, LearnerConfig):
            raise TypeError(  # one line, naming the argument
                f"Learner: cfg must be a LearnerConfig, got {type(cfg).__name__} "
                f"{cfg!r:.60}"
            )
        cfg.validate()
        if isinstance(task, str):  # a task name, as run_study takes one
            from aicsm_jax.tasks import load_task

            task = load_task(task)
        self.task, self.cfg, self.fuse_physics = task, cfg, fuse_physics
        self.configs = (cfg, *joint)
        _check_joint(cfg, joint)
        self.grid = grid = TaskGrid(task)
        self.vector_tau, self.tau_dim = grid.vector_tau, grid.tau_dim
        self.tau_eval, self.n_tasks, self.idx0 = grid.tau_eval, grid.n_tasks, grid.idx0
        self.n_par = cfg.n_parallel
        if self.n_par > self.n_tasks:
            raise ValueError(
                f"n_parallel must be <= the {self.n_tasks} task parameters, got "
                f"{self.n_par}"
            )
        self._sizes(cfg)
        self._searches(task, cfg)
        self.ctx = make_context(cfg, grid, self.csm_cfg)
        self.contexts = (self.ctx,) + tuple(
            make_context(c, grid, self.csm_cfg, self.ctx.cand_region) for c in joint
        )
        ctx = self.ctx
        self.lr_cfg, self.eisp_cfg = ctx.lr_cfg, ctx.eisp_cfg
        self.reward_gp, self.dasilva_gp = ctx.reward_gp, ctx.dasilva_gp
        self._model_reward = ctx.model_reward
        self._choosers = [_chooser(c) for c in self.contexts]
        # The optional state fields a piece of any config reads (a joint
        # learner's state is one pytree for all); the others are None.
        self.carried = carried(self.configs)
        self._keep_refit = "refit" in self.carried
        if self.n_par > 1:
            self.blocks = blocks.ParallelTasks(
                task,
                grid,
                cfg,
                self.csm_cfg,
                self.search_cfg,
                self.sigma0,
                self.par_search_cfg,
            )
        else:
            self.blocks = blocks.SingleTask(
                task, grid, cfg, self.csm_cfg, self.search_cfg, self.sigma0
            )

    def _sizes(self, cfg: LearnerConfig) -> None:
        """The slots of the carried arrays, and the CSM's config."""
        # Finished blocks after the initial run, at most (slots of RefitState).
        self.n_block_slots = (cfg.n_updates - cfg.n_init_updates) // max(
            cfg.block_updates, 1
        ) + 1
        self.capacity = cfg.n_updates + 2
        if self.n_par > 1:
            self.capacity = max(
                self.capacity, self.n_par * (self.n_block_slots + 1) + 1
            )
        bounds = self.grid.csm_bounds()
        self.csm_cfg = csm.CSMConfig(
            kernel=cfg.csm_kernel,
            selection=cfg.selection,
            n_regions=cfg.n_regions,
            tau_low=bounds[0],
            tau_high=bounds[1],
            capacity=self.capacity,
            fit_hyper=cfg.fit_csm_hyper,
        )

    def _searches(self, task: Task, cfg: LearnerConfig) -> None:
        """The policy search of every update (PoWER's config itself, or an
        ES's), each parallel task's on N / p rollouts, and their start."""
        self.power_cfg = power.PowerConfig(
            n_params=task.n_params,
            n_rollouts=cfg.n_rollouts,
            n_best=cfg.n_best,
            memory=max(
                cfg.n_best, cfg.n_rollouts * max(cfg.block_updates, cfg.n_init_updates)
            ),
            sigma_decay=cfg.sigma_decay,
            reuse=cfg.power_reuse,
        )
        self.search_cfg = policy_search.config(cfg.policy_search, self.power_cfg)
        if self.n_par > 1:
            n = cfg.n_rollouts // self.n_par
            self.par_search_cfg = policy_search.config(
                cfg.policy_search,
                dataclasses.replace(
                    self.power_cfg,
                    n_rollouts=n,
                    memory=max(cfg.n_best, n * cfg.block_updates),
                ),
            )
        self.sigma0 = jnp.asarray(task.exploration_std(), jnp.float32) * cfg.sigma_scale
        self.theta_demo = jnp.asarray(task.demo_theta(), jnp.float32)

    # -- helpers ---------------------------------------------------------------
    def tau_vector(self, tau: Array) -> Array:
        """One task parameter, () or (k,), as the (k,) vector the CSM takes."""
        return self.grid.tau_vector(tau)

    def _scaled(self, tau: Array) -> Array:
        """Task parameter scaled to [-1, 1] (``TaskGrid.scaled``)."""
        return self.grid.scaled(tau)

    def csm_thetas(self, key: Array, db: csm.Database) -> Array:
        """(K, P) policies of the CSM fitted on ``db`` for every task of tau_eval."""
        model = csm.fit(key, self.csm_cfg, db)
        return jax.vmap(lambda t: csm.predict(self.csm_cfg, model, self.tau_vector(t)))(
            self.tau_eval
        )

    def _block_start(self, u: Array) -> Array:
        """Whether update ``u`` starts a task block after the initial run."""
        n0, bu = self.cfg.n_init_updates, self.cfg.block_updates
        return (u >= n0) & ((u - n0) % bu == 0)

    def _block_end(self, u: Array) -> Array:
        """The update index at which the block holding update ``u`` ends."""
        n0, bu = self.cfg.n_init_updates, self.cfg.block_updates
        return jnp.where(u < n0, n0, n0 + bu * ((u - n0) // bu + 1))

    # -- the run ---------------------------------------------------------------
    def init(self, key: Array, learner_idx: int | Array = 0) -> LearnerState:
        """The state before the first policy update (PoWER on tau0 from the demo).

        Args:
          key: the run's PRNG key.
          learner_idx: with a joint learner, the index of the run's config.
        """
        K = self.n_tasks
        N, P = self.cfg.n_rollouts, self.task.n_params
        key, _ = jax.random.split(key)  # the second key is unused; kept so that
        # every seed's run stays what it was
        res = self.task.evaluate(
            jnp.broadcast_to(self.theta_demo, (K, self.task.n_params)), self.tau_eval
        )
        init_rewards = (
            jnp.zeros(self.cfg.n_init_updates + 1).at[0].set(res.reward_lin[self.idx0])
        )
        obs_x, obs_y, obs_mask = dasilva.empty(self.capacity, self.tau_dim)
        state = LearnerState(
            key=key,
            update=jnp.int32(0),
            block_end=jnp.int32(self.cfg.n_init_updates),
            task_idx=jnp.int32(self.idx0),
            n_blocks=jnp.int32(0),
            power=policy_search.init(self.search_cfg, self.theta_demo, self.sigma0),
            db=csm.empty_database(self.csm_cfg, self.task.n_params),
            lr=learning_rate.LRParams(
                a=jnp.float32(1.0),
                b=jnp.float32(0.0),
                c=jnp.float32(0.0),
                d=jnp.float32(0.0),
            ),
            init_rewards=init_rewards,
            r_exp=res.reward_exp,
            r_lin=res.reward_lin,
            eisp=jnp.zeros(K),
            obs_x=obs_x,
            obs_y=obs_y,
            obs_mask=obs_mask,
            rollouts=jnp.int32(K),
            next_thetas=jnp.zeros((N, P)),
            next_reward=jnp.zeros(N),
            learner_idx=jnp.int32(learner_idx),
            refit=(
                refit.empty(self.n_block_slots, self.n_par)
                if self._keep_refit
                else None
            ),
            par=self.blocks.empty(self.theta_demo),
            next_diverged=jnp.zeros(N, bool),
        )
        return self._carry(state)

    def _carry(self, s: LearnerState) -> LearnerState:
        """``s`` with None in the optional fields this learner does not carry."""
        return keep_only(s, self.carried)

    def part_state(self, state: LearnerState, i: int) -> LearnerState:
        """A state of config i's runs (leading axes kept) as the learner of
        config i alone carries it: what a joint study saves in its folder."""
        return keep_only(state, carried(self.configs[i : i + 1]))

    def joint_state(self, state: LearnerState, i: int) -> LearnerState:
        """``part_state``'s inverse: a state of config i's runs (leading axes
        kept) in this learner's layout, config index i; a field that only the
        other configs read starts as zeros (no piece of config i reads it)."""
        lead = state.update.shape
        key = jax.ShapeDtypeStruct(state.key.shape[len(lead) :], state.key.dtype)
        shapes = jax.eval_shape(self.init, key)
        fill = {
            f: jax.tree.map(
                lambda t: jnp.zeros(lead + t.shape, t.dtype), getattr(shapes, f)
            )
            for f in OPTIONAL
            if getattr(state, f) is None and getattr(shapes, f) is not None
        }
        if "learner_idx" in fill:
            fill["learner_idx"] = jnp.full(lead, i, jnp.int32)
        return state._replace(**fill)

    def _choose(self, key: Array, s: LearnerState) -> tuple[Array, Array, Array]:
        """Returns (task index () or (n_parallel,), EISP values (K,), the
        learning-rate model in force) for the next block."""
        if len(self._choosers) == 1:
            return self._choosers[0](key, s)
        # Under vmap a switch runs every branch: the reward GP, the same for
        # every active config (its settings are not JOINT_FIELDS), is fitted
        # once for all of them, outside the switch.
        mu = None
        if any(c.learner == "active" for c in self.configs):
            mu = active.reward_model(key, self.ctx, active.view(self.ctx, s).rewards)
        return jax.lax.switch(s.learner_idx, self._choosers, key, s, mu)

    def _fit_lr(self, s: LearnerState) -> learning_rate.LRParams:
        """Line 3 of Algorithm 2: J(t) fitted to the initial run's rewards."""
        t_init = jnp.arange(self.cfg.n_init_updates + 1, dtype=jnp.float32)
        return learning_rate.fit(
            self.lr_cfg, t_init, s.init_rewards, jnp.ones_like(t_init, bool)
        )

    def _step(self, s: LearnerState, u: Array) -> tuple[LearnerState, History]:
        """One policy update; ``u`` is its index, the same for every seed.

        Because ``u`` is known outside the seed batch, the schedule (block
        starts and ends) is too: the block-start fits and the two kinds of
        physics call run under real, unbatched ``lax.cond``s.
        """
        n0 = self.cfg.n_init_updates
        key, k_choose, k_sample, k_csm = jax.random.split(s.key, 4)

        # Lines 3 and 7-13 of Algorithm 2: at the start of a block, fit J(t) (once,
        # after the initial run) and choose the next task.
        lr = jax.lax.cond(u == n0, self._fit_lr, lambda st: st.lr, s)
        s = s._replace(lr=lr)
        start = self._block_start(u)
        k_sample_next = jax.random.split(key, 4)[2]
        task_idx, eisp, pw, par, lr = self.blocks.start(
            k_choose, k_csm, s, start, self._choose
        )
        block_end = self._block_end(u)
        tau = self.tau_eval[task_idx]

        # Line 14 (and line 2 during the initial run): one PoWER update on tau;
        # lines 15-16: the current policy of tau is the CSM's newest sample; it
        # is committed to D when the block ends.
        up = self.blocks.update(
            s, pw, par, tau, task_idx, u, start, k_sample, k_sample_next
        )
        end = u + 1 == block_end
        db = jax.tree.map(lambda a, b: jnp.where(end, a, b), up.db_prov, s.db)
        theta_csm = self.csm_thetas(k_csm, up.db_prov)
        ev, nxt = self._physics(s, theta_csm, end, up)
        new = self._next_state(
            s, key, u, block_end, end, task_idx, tau, up, db, lr, eisp, ev, nxt, start
        )
        return new, self._record(ev, tau, eisp, lr, new.rollouts, up)

    def _physics(self, s: LearnerState, theta_csm: Array, end: Array, up):
        """One physics call: the CSM on every task parameter and, unless the
        block ends here, the next update's rollouts (sampled with the key that
        update would use, so the run is the same as with two calls). Returns
        (the CSM's result, (next thetas, their rewards, diverged))."""
        K = self.n_tasks

        def eval_only(_):
            ev = self.task.evaluate(theta_csm, self.tau_eval)
            return (
                ev,
                jnp.zeros_like(s.next_thetas),
                jnp.zeros_like(s.next_reward),
                jnp.zeros_like(s.next_diverged),
            )

        def eval_and_next(_):
            th_next = up.sample_next()
            if not self.fuse_physics:
                ev = self.task.evaluate(theta_csm, self.tau_eval)
                nxt = self.task.evaluate(th_next, up.roll_taus)
                return ev, th_next, nxt.reward_exp, nxt.diverged
            res = self.task.evaluate(
                jnp.concatenate([theta_csm, th_next]),
                jnp.concatenate([self.tau_eval, up.roll_taus]),
            )
            ev = jax.tree.map(lambda x: x[:K], res)
            return ev, th_next, res.reward_exp[K:], res.diverged[K:]

        ev, *nxt = jax.lax.cond(end, eval_only, eval_and_next, None)
        return ev, nxt

    def _next_state(
        self, s, key, u, block_end, end, task_idx, tau, up, db, lr, eisp, ev, nxt, start
    ) -> LearnerState:
        """The carry after update ``u``."""
        n0 = self.cfg.n_init_updates
        init_rewards = jnp.where(
            u < n0,
            s.init_rewards.at[jnp.minimum(u + 1, n0)].set(
                getattr(ev, self._model_reward)[self.idx0]
            ),
            s.init_rewards,
        )
        # da Silva's observations: the reward of each learned task, at its time.
        obs_x = obs_y = obs_mask = n_blocks = None
        if s.obs_x is not None:
            obs_x, obs_y, obs_mask = dasilva.observe(
                self.grid, s, tau, task_idx, ev, end
            )
        if s.n_blocks is not None:
            n_blocks = jnp.where(end, s.n_blocks + 1, s.n_blocks)
        next_thetas, next_reward, next_diverged = nxt
        state = LearnerState(
            key=key,
            update=s.update + 1,
            block_end=jnp.broadcast_to(block_end, s.block_end.shape),
            task_idx=task_idx,
            n_blocks=n_blocks,
            power=up.power,
            db=db,
            lr=lr,
            init_rewards=init_rewards,
            r_exp=ev.reward_exp,
            r_lin=ev.reward_lin,
            eisp=eisp,
            obs_x=obs_x,
            obs_y=obs_y,
            obs_mask=obs_mask,
            rollouts=s.rollouts + self.cfg.n_rollouts + self.n_tasks,
            next_thetas=next_thetas,
            next_reward=next_reward,
            learner_idx=s.learner_idx,
            refit=self._record_refit(s, ev, task_idx, up.par, start, end),
            par=up.par,
            next_diverged=next_diverged,
        )
        return self._carry(state)

    def _record_refit(self, s, ev, task_idx, par, start, end):
        """``refit.record`` where a config refits J(t), else None."""
        if not self._keep_refit:
            return None
        idx = self.blocks.task_indices(task_idx, par)
        return refit.record(self._model_reward, self.n_par, s, ev, idx, start, end)

    def _record(self, ev, tau, eisp, lr, rollouts, up) -> History:
        """The history's row of an update."""
        K = self.n_tasks
        return History(
            sp_exp=jnp.mean(ev.reward_exp),  # eq. (32), uniform P(tau) on tau_eval
            sp_lin=jnp.mean(ev.reward_lin),
            success_rate=jnp.mean(ev.success.astype(jnp.float32)),
            reward_exp=ev.reward_exp,
            reward_lin=ev.reward_lin,
            task=tau,
            eisp=eisp,
            lr_params=jnp.stack([lr.a, lr.b, lr.c]),
            rollouts=rollouts,
            diverged_power=jnp.zeros(K, jnp.int32)
            .at[up.roll_idx]
            .add(up.diverged.astype(jnp.int32)),
            diverged_eval=ev.diverged,
        )

    def advance(
        self, state: LearnerState, n: int, first_update: int | Array
    ) -> tuple[LearnerState, History]:
        """Runs ``n`` policy updates; returns the new state and their records.

        Args:
          state: the carried state (``init`` or an earlier ``advance``).
          n: updates to run (static).
          first_update: the number of updates ``state`` has done (an int, or an
            unbatched traced scalar under ``vmap``: it is the same for every
            seed). It must equal ``state.update``; a wrong value shifts every
            block start silently (``study.run_study`` checks it per chunk).
        """
        xs = jnp.asarray(first_update, jnp.int32) + jnp.arange(n, dtype=jnp.int32)
        return jax.lax.scan(self._step, state, xs)

    def run(self, key: Array, learner_idx: int | Array = 0) -> History:
        """Runs the whole budget of ``cfg.n_updates`` updates from a key."""
        _, hist = self.advance(self.init(key, learner_idx), self.cfg.n_updates, 0)
        return hist


def make_run(task: Task, cfg: LearnerConfig):
    """Returns ``run(key) -> History`` for ``jax.jit(jax.vmap(run))(keys)``."""
    return Learner(task, cfg).run
