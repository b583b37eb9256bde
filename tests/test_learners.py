"""Learners on the analytic toy task: behaviour, determinism, transforms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax.learners import Learner, LearnerConfig, make_run, updates_to_success
from aicsm_jax.tasks.toy import ToyTask

TASK = ToyTask(n_params=6, tau_values=np.arange(29.0, 44.0, 2.0), tau0=35.0)
SMALL = LearnerConfig(
    n_updates=10, n_init_updates=4, n_rollouts=8, n_best=8, gp_steps=30, gp_restarts=1
)


@pytest.fixture(scope="module", params=["active", "random", "dasilva"])
def history(request):
    cfg = SMALL.replace(learner=request.param, dasilva_task_updates=3)
    run = jax.jit(make_run(TASK, cfg))
    return request.param, cfg, run(jax.random.PRNGKey(0))


def test_history_shapes_and_finite(history):
    name, cfg, h = history
    U, K = cfg.n_updates, TASK.tau_values.size
    assert h.sp_exp.shape == (U,)
    assert h.reward_exp.shape == (U, K)
    assert h.eisp.shape == (U, K)
    for leaf in jax.tree.leaves(h):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64))), name
    # every PoWER update spends N rollouts and one evaluation of the grid
    np.testing.assert_array_equal(np.diff(np.asarray(h.rollouts)), cfg.n_rollouts + K)


def test_initial_phase_practises_tau0(history):
    _, cfg, h = history
    np.testing.assert_allclose(np.asarray(h.task[: cfg.n_init_updates]), TASK.tau0)


def test_skill_improves(history):
    name, _cfg, h = history
    sp = np.asarray(h.sp_exp)
    assert sp[-1] > sp[0], f"{name}: skill performance did not improve: {sp}"


def test_active_chooses_by_eisp(history):
    name, cfg, h = history
    if name != "active":
        pytest.skip("EISP choice only for the active learner")
    u = cfg.n_init_updates  # first block start
    eisp = np.asarray(h.eisp[u])
    assert np.any(eisp != 0)
    chosen = float(h.task[u])
    assert chosen == pytest.approx(TASK.tau_values[int(np.argmax(eisp))])
    # the learning-rate model is fitted after the initial run (a > 0)
    assert float(h.lr_params[u, 0]) > 0


def test_same_key_same_result_and_vmap_matches():
    cfg = SMALL.replace(learner="active", n_updates=6)
    run = make_run(TASK, cfg)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    a = jax.jit(run)(keys[0])
    b = jax.jit(run)(keys[0])
    np.testing.assert_array_equal(np.asarray(a.sp_exp), np.asarray(b.sp_exp))
    batched = jax.jit(jax.vmap(run))(keys)
    np.testing.assert_allclose(
        np.asarray(batched.sp_exp[0]), np.asarray(a.sp_exp), rtol=1e-4, atol=1e-5
    )


def test_advance_in_chunks_equals_one_run():
    cfg = SMALL.replace(learner="random", n_updates=6)
    lrn = Learner(TASK, cfg)
    key = jax.random.PRNGKey(1)
    whole = jax.jit(lrn.run)(key)
    adv = jax.jit(lrn.advance, static_argnums=1)
    s = jax.jit(lrn.init)(key)
    s, h1 = adv(s, 4)
    s, h2 = adv(s, 2)
    np.testing.assert_allclose(
        np.concatenate([h1.sp_exp, h2.sp_exp]), np.asarray(whole.sp_exp), rtol=1e-5
    )


def test_bad_config_raises():
    with pytest.raises(ValueError, match="learner"):
        Learner(TASK, SMALL.replace(learner="greedy"))
    with pytest.raises(ValueError, match="n_updates"):
        Learner(TASK, SMALL.replace(n_updates=2))
    with pytest.raises(ValueError, match="tau0"):
        Learner(ToyTask(tau_values=np.arange(29.0, 44.0), tau0=35.5), SMALL)


def test_updates_to_success():
    sr = np.array([[0.2, 1.0, 1.0], [0.1, 0.5, 0.9]])
    first = updates_to_success(sr)
    assert first[0] == 2 and np.isinf(first[1])
    assert jnp.asarray(first).shape == (2,)


def test_learning_rate_model_options():
    for lr_model in ("exponential_c0", "logistic"):
        cfg = SMALL.replace(learner="active", n_updates=6, lr_model=lr_model)
        h = jax.jit(make_run(TASK, cfg))(jax.random.PRNGKey(0))
        assert np.all(np.isfinite(np.asarray(h.eisp)))
        if lr_model == "exponential_c0":  # eq. (45): the asymptote stays at 0
            np.testing.assert_allclose(
                np.asarray(h.lr_params[cfg.n_init_updates :, 2]), 0.0
            )
    with pytest.raises(ValueError, match="lr_model"):
        Learner(TASK, SMALL.replace(lr_model="linear"))


@pytest.mark.parametrize("name", ["active", "dasilva"])
def test_known_update_count_gives_the_same_run_in_chunks(name):
    """advance(state, n, first_update) (fits only at block starts, under a real
    cond) gives the run of the where-selected path, in chunks and vmapped.
    (The random learner's schedule is the active one's: delta per block.)"""
    cfg = SMALL.replace(learner=name, dasilva_task_updates=3, delta=2)
    lrn = Learner(TASK, cfg)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    init = jax.vmap(lrn.init)(keys)
    _, ref = jax.jit(jax.vmap(lambda s: lrn.advance(s, cfg.n_updates)))(init)

    def chunk(s, n, u0):
        return jax.vmap(lambda x: lrn.advance(x, n, u0), in_axes=0)(s)

    run = jax.jit(chunk, static_argnums=1)
    s, h1 = run(init, 3, jnp.int32(0))
    s, h2 = run(s, 7, jnp.int32(3))
    got = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=1), h1, h2)
    for a, b, f in zip(got, ref, ref._fields):
        np.testing.assert_allclose(
            np.asarray(a, np.float64),
            np.asarray(b, np.float64),
            rtol=1e-5,
            atol=1e-6,
            err_msg=f"{name}: {f}",
        )
