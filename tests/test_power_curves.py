"""aicsm_jax.power_curves: many PoWER runs as one batch, each its own run.

(That an evolution strategy takes PoWER's place: tests/test_policy_search.py;
the diverged-rollout counts: tests/test_divergence.py.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import power_curves
from aicsm_jax.tasks import make_task

TOY = make_task("toy")
U, N = 3, 4


@pytest.fixture(scope="module")
def run():
    return power_curves.make_power_curves(TOY, power_curves.config(TOY, U, N, 2))


def test_the_memory_holds_every_rollout_of_the_run():
    cfg = power_curves.config(TOY, U, N, 2)
    assert (cfg.n_params, cfg.n_rollouts, cfg.n_best) == (TOY.n_params, N, 2)
    assert cfg.memory == U * N
    assert power_curves.config(TOY, 1, 2, 5).memory == 5  # never below n_best
    assert not power_curves.config(TOY, U, N, 2, reuse=False).reuse


def test_update_u_of_run_b_folds_u_into_the_runs_key():
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    folded = power_curves.fold_in_keys(keys, U)
    assert folded.shape == (U, 2, *keys.shape[1:])
    for u in range(U):
        for b in range(2):
            want = jax.random.fold_in(keys[b], u)
            np.testing.assert_array_equal(folded[u, b], want)


def test_index_0_is_the_start_and_a_run_does_not_depend_on_its_neighbours(run):
    keys = power_curves.fold_in_keys(jax.random.split(jax.random.PRNGKey(0), 2), U)
    taus = jnp.asarray([31.0, 39.0])
    both = run(keys, taus)
    assert both.theta.shape == (U + 1, 2, TOY.n_params)
    assert both.reward_exp.shape == both.diverged_rollouts.shape == (U + 1, 2)
    demo = np.broadcast_to(np.asarray(TOY.demo_theta(), np.float32), (2, TOY.n_params))
    np.testing.assert_array_equal(both.theta[0], demo)
    assert np.all(np.asarray(both.diverged_rollouts[0]) == 0)
    # run 1 alone (same key, same tau) gives the same curve as beside run 0
    alone = run(keys[:, 1:], taus[1:])
    np.testing.assert_allclose(alone.theta[:, 0], both.theta[:, 1], rtol=1e-5)
    np.testing.assert_allclose(alone.reward_exp[:, 0], both.reward_exp[:, 1], rtol=1e-5)
    assert not np.array_equal(both.theta[-1], both.theta[0])  # it learned


def test_own_start_policies_and_their_shape(run):
    keys = power_curves.fold_in_keys(jax.random.split(jax.random.PRNGKey(0), 2), U)
    start = np.asarray(TOY.demo_theta(), np.float32)[None] + np.array([[0.0], [0.1]])
    cur = run(keys, jnp.asarray([31.0, 39.0]), jnp.asarray(start, jnp.float32))
    np.testing.assert_allclose(cur.theta[0], start, rtol=1e-5)
    with pytest.raises(ValueError, match="thetas0 must have shape"):
        run(keys, jnp.asarray([31.0, 39.0]), jnp.zeros((3, TOY.n_params)))


def test_a_config_of_another_size_is_refused():
    cfg = power_curves.config(make_task("toy"), U, N, 2)
    other = type("T", (), {"n_params": TOY.n_params + 1})()
    with pytest.raises(ValueError, match="cfg.n_params must be"):
        power_curves.make_power_curves(other, cfg)
