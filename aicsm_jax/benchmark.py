"""The model side of the benchmarks: our jitted pieces against a reference.

``scripts/bench.py`` times the simulation and whole studies through the public
API; what it times inside the learner (the reward GP, EISP, the CSM) lives here,
so the script needs none of the math modules. Each function returns the figures
it measured as a plain dict (JSON-ready). A benchmark is not a test: nothing
here asserts a speed.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import acquisition, csm, gp, learning_rate
from aicsm_jax.learners import Learner, LearnerConfig
from aicsm_jax.tasks.protocol import Task


def timed(fn, *args, repeat: int = 3):
    """Returns (first call incl. compile s, median of later calls s, output)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return first, float(np.median(times)), out


def _synthetic_rewards(key, n_seeds, taus):
    k1, k2 = jax.random.split(key)
    centre = jax.random.uniform(k1, (n_seeds, 1), minval=30.0, maxval=42.0)
    noise = 0.05 * jax.random.normal(k2, (n_seeds, taus.size))
    return -1.5 + 1.2 * jnp.exp(-0.02 * (taus[None] - centre) ** 2) + noise


def model_side(n_seeds: int, gp_steps: int, restarts: int) -> dict:
    """Reward-GP fit + learning-rate EISP + argmax for ``n_seeds`` seeds at once.

    Synthetic rewards on ball-in-a-cup's grid (29..43 cm); the reference is
    scikit-learn's GaussianProcessRegressor (same kernel family, its L-BFGS with
    the same number of restarts) plus the same EISP in numpy, one seed after
    another. Needs scikit-learn (the ``test`` extra).

    Returns:
      ``seeds``, ``jax_s`` (median of the jitted call), ``jax_compile_s``,
      ``sklearn_numpy_s``, ``speedup`` and ``argmax_agreement`` (the fraction of
      seeds where both chose the same task parameter).
    """
    taus = jnp.arange(29.0, 44.0)
    u = (2 * (taus - 29.0) / 14.0 - 1.0)[:, None]
    r = _synthetic_rewards(jax.random.PRNGKey(0), n_seeds, taus)
    gcfg = gp.GPConfig(
        kind="rbf", noise=True, center_y=True, n_steps=gp_steps, n_restarts=restarts
    )
    lcfg = learning_rate.LRConfig(model="exponential")
    lr_params = learning_rate.LRParams(
        a=jnp.float32(0.5), b=jnp.float32(-2.0), c=jnp.float32(0.0), d=jnp.float32(0.0)
    )
    ecfg = acquisition.EISPConfig()
    mask = jnp.ones(taus.size, bool)

    def one(key, y):
        params = gp.fit(key, gcfg, u, y[:, None], mask)
        post = gp.posterior(gcfg, params, u, y[:, None], mask)
        mu, _ = gp.predict_batch(gcfg, post, u)
        e = acquisition.eisp_learning_rate(
            ecfg, lcfg, lr_params, taus[:, None], mu[:, 0], 29.0, 43.0
        )
        return acquisition.select(e), e

    keys = jax.random.split(jax.random.PRNGKey(1), n_seeds)
    fn = jax.jit(jax.vmap(one))
    first, med, (idx, _) = timed(fn, keys, r)

    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    rn = np.asarray(r, np.float64)
    tn = np.asarray(taus, np.float64)
    un = np.asarray(u, np.float64)
    a, b, c = 0.5, -2.0, 0.0
    t0 = time.perf_counter()
    idx_ref = []
    for s in range(n_seeds):
        k = ConstantKernel() * RBF() + WhiteKernel()
        g = GaussianProcessRegressor(
            k, normalize_y=False, n_restarts_optimizer=restarts - 1, random_state=s
        )
        y = rn[s]
        g.fit(un, y - y.mean())
        mu = g.predict(un) + y.mean()
        # eqs. (36)-(39), candidate variant, clipped improvement
        rr = np.minimum(mu, c - 1e-6)
        tc = b - np.log(c - rr) / a
        dr = np.maximum(-np.exp(-a * (tc + 2.0 - b)) + c - mu, 0.0)
        w = np.exp(-0.1 * (tn[:, None] - tn[None, :]) ** 2)  # (tau, tau_c)
        eisp = (dr[None, :] * w).sum(axis=0) / (tn[-1] - tn[0])
        idx_ref.append(int(np.argmax(eisp)))
    sk_time = time.perf_counter() - t0
    agree = float(np.mean(np.asarray(idx) == np.asarray(idx_ref)))
    return {
        "seeds": n_seeds,
        "jax_s": med,
        "jax_compile_s": first - med,
        "sklearn_numpy_s": sk_time,
        "speedup": sk_time / med,
        "argmax_agreement": agree,
    }


def profile_update(task: Task, n_seeds: int, backend: str = "mjx") -> dict:
    """Times a block of active-learner updates for n_seeds seeds, and its pieces.

    The pieces are timed one by one as the learner runs them: the two rollout
    calls of every update (PoWER's rollouts on the practised task, then the
    CSM's evaluation on every task parameter), the CSM fit + prediction of
    every update, and the reward-GP fit + EISP sweep of a block start (once per
    ``delta`` updates; per update it counts 1/delta).

    Args:
      task: the task, built with its backend (``backend`` only labels the row).
    """
    cfg = LearnerConfig(learner="active", n_updates=16)
    lrn = Learner(task, cfg)
    K, N, P = lrn.n_tasks, cfg.n_rollouts, task.n_params
    bu = cfg.block_updates
    keys = jax.random.split(jax.random.PRNGKey(0), n_seeds)
    state = jax.jit(jax.vmap(lrn.init))(keys)
    n0 = cfg.n_init_updates  # past the initial run on tau0: a block starts here
    state, _ = jax.jit(jax.vmap(lambda s: lrn.advance(s, n0, 0)))(state)
    jax.block_until_ready(state)
    rows = {"seeds": n_seeds, "backend": backend, "delta": bu}
    block = jax.jit(jax.vmap(lambda s: lrn.advance(s, bu, n0)))
    _, rows["block_s"], _ = timed(block, state)
    rows["whole_update_s"] = rows["block_s"] / bu
    # The physics calls of one block, as the learner makes them: the first
    # update's rollouts (N worlds a seed), delta - 1 fused calls (the CSM on the
    # grid and the next update's rollouts, K + N), the last evaluation (K).
    ev = jax.jit(task.evaluate)

    def physics(n_worlds, taus):
        th = jnp.broadcast_to(lrn.theta_demo, (n_seeds * n_worlds, P))
        return timed(ev, th, jnp.tile(taus, n_seeds))[1]

    tau_n = jnp.full((N,), task.tau0)
    t_n = physics(N, tau_n)
    t_k = physics(K, lrn.tau_eval)
    t_kn = physics(K + N, jnp.concatenate([lrn.tau_eval, tau_n])) if bu > 1 else 0.0
    rows["physics_calls_s"] = {"rollouts": t_n, "evaluation": t_k, "fused": t_kn}
    rows["rollouts_s"] = (t_n + (bu - 1) * t_kn + t_k) / bu

    def choose(s):
        return lrn._choose(jax.random.PRNGKey(0), s)

    _, t_choose, _ = timed(jax.jit(jax.vmap(choose)), state)
    rows["reward_gp_and_eisp_per_block_s"] = t_choose
    rows["reward_gp_and_eisp_s"] = t_choose / bu

    def csm_fit_predict(s):
        model = csm.fit(jax.random.PRNGKey(0), lrn.csm_cfg, s.db)
        return jax.vmap(lambda t: csm.predict(lrn.csm_cfg, model, t[None]))(
            lrn.tau_eval
        )

    _, rows["csm_fit_predict_s"], _ = timed(jax.jit(jax.vmap(csm_fit_predict)), state)
    accounted = (
        rows["rollouts_s"] + rows["reward_gp_and_eisp_s"] + rows["csm_fit_predict_s"]
    )
    rows["other_s"] = rows["whole_update_s"] - accounted
    # The share is taken of the pieces timed one by one, not of the whole update
    # timed separately: at small sizes the two timings are a few ms each and
    # their noise made "model / whole" exceed 1 (CI, 2 seeds of the toy task).
    rows["model_share"] = (
        rows["reward_gp_and_eisp_s"] + rows["csm_fit_predict_s"]
    ) / accounted
    rows["gp_eisp_share"] = rows["reward_gp_and_eisp_s"] / accounted
    rows["notes"] = (
        "shares are of the pieces timed one by one (rollouts + GP/EISP + CSM), not "
        "of whole_update_s; reward_gp_and_eisp_s is the block start's cost / delta; "
        "csm_fit_predict_s is the per-update CSM fit + prediction and leaves out "
        "the block start's extra CSM fit (another 1/delta of it per update)"
    )
    return rows
