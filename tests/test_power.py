"""Tests for aicsm_jax.power: Algorithm 1 against a numpy reference, convergence."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import power


def _cfg(**kw) -> power.PowerConfig:
    base = {"n_params": 3, "n_rollouts": 4, "n_best": 5, "memory": 7}
    base.update(kw)
    return power.PowerConfig(**base)


def _reference_run(theta0, batches, n_best, memory, reuse=True):
    """Algorithm 1, lines 4-5, written out: rank all rollouts so far (or, without
    reuse, this iteration's), best first."""
    theta = np.asarray(theta0, np.float64)
    seen = []  # (return, -order, theta): newer wins ties
    thetas_out = []
    for k, (thetas, returns) in enumerate(batches):
        if not reuse:
            seen = []
        for i, (th, r) in enumerate(zip(thetas, returns, strict=True)):
            seen.append((float(r), k * len(returns) - i, np.asarray(th)))
        seen.sort(key=lambda e: (-e[0], -e[1]))
        best = seen[:n_best]
        total = sum(r for r, _, _ in best)
        if total > 0:
            theta = theta + sum(r * (th - theta) for r, _, th in best) / total
        thetas_out.append(theta.copy())
    kept = [r for r, _, _ in seen[:memory]]
    return thetas_out, kept


def test_update_matches_reference():
    cfg = _cfg()
    rng = np.random.default_rng(0)
    theta0 = rng.normal(size=3).astype(np.float32)
    state = power.init(cfg, theta0, 0.5)
    batches = [
        (
            rng.normal(size=(4, 3)).astype(np.float32),
            rng.uniform(size=4).astype(np.float32),
        )
        for _ in range(4)
    ]
    ref_thetas, ref_kept = _reference_run(theta0, batches, cfg.n_best, cfg.memory)
    for (thetas, returns), ref in zip(batches, ref_thetas, strict=True):
        state = power.update(cfg, state, jnp.asarray(thetas), jnp.asarray(returns))
        np.testing.assert_allclose(state.theta, ref, rtol=1e-5, atol=1e-6)
    # 16 rollouts seen, memory keeps the best 7, sorted.
    assert bool(state.mem_valid.all())
    np.testing.assert_allclose(state.mem_return, ref_kept, rtol=1e-6)
    assert int(state.iteration) == 4


def test_update_without_reuse_ranks_only_this_iterations_rollouts():
    cfg = _cfg(n_best=2, reuse=False)
    rng = np.random.default_rng(1)
    theta0 = rng.normal(size=3).astype(np.float32)
    state = power.init(cfg, theta0, 0.5)
    # Returns fall over the iterations: with reuse the first batch's rollouts
    # would stay the best ones; without it each update uses its own batch.
    batches = [
        (
            rng.normal(size=(4, 3)).astype(np.float32),
            (rng.uniform(size=4) / (1 + 10 * k)).astype(np.float32),
        )
        for k in range(4)
    ]
    ref, _ = _reference_run(theta0, batches, 2, cfg.memory, reuse=False)
    ref_reuse, _ = _reference_run(theta0, batches, 2, cfg.memory, reuse=True)
    assert not np.allclose(ref[-1], ref_reuse[-1], atol=1e-3)
    for (thetas, returns), want in zip(batches, ref, strict=True):
        state = power.update(cfg, state, jnp.asarray(thetas), jnp.asarray(returns))
        np.testing.assert_allclose(state.theta, want, rtol=1e-5, atol=1e-6)
    assert int(state.mem_valid.sum()) == 4  # only the last iteration's rollouts
    with pytest.raises(ValueError, match="without reuse n_best must be <= n_rollouts"):
        _cfg(n_best=5, reuse=False)


def test_first_update_with_fewer_rollouts_than_n_best():
    cfg = _cfg(n_rollouts=2, n_best=5)
    state = power.init(cfg, jnp.zeros(3), 1.0)
    thetas = jnp.array([[1.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    state = power.update(cfg, state, thetas, jnp.array([1.0, 3.0]))
    # Weighted mean of the two valid rollouts only: (1*[1,0,0] + 3*[0,3,0]) / 4.
    np.testing.assert_allclose(state.theta, [0.25, 2.25, 0.0], rtol=1e-6)
    assert int(state.mem_valid.sum()) == 2


def test_zero_returns_keep_theta_and_sigma_decays():
    cfg = _cfg(sigma_decay=0.5, min_sigma=0.3)
    state = power.init(cfg, jnp.array([1.0, 2.0, 3.0]), jnp.array([1.0, 0.4, 2.0]))
    thetas = power.sample(jax.random.key(0), cfg, state)
    new = power.update(cfg, state, thetas, jnp.zeros(4))
    np.testing.assert_array_equal(new.theta, state.theta)
    np.testing.assert_allclose(new.sigma, [0.5, 0.3, 1.0])
    assert bool(jnp.all(jnp.isfinite(new.theta)))


def test_sample_statistics_and_determinism():
    cfg = _cfg(n_rollouts=4000, memory=4000)
    state = power.init(cfg, jnp.array([1.0, -2.0, 0.0]), jnp.array([0.1, 1.0, 3.0]))
    a = power.sample(jax.random.key(3), cfg, state)
    b = power.sample(jax.random.key(3), cfg, state)
    c = power.sample(jax.random.key(4), cfg, state)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert a.shape == (4000, 3)
    np.testing.assert_allclose(a.mean(0), [1.0, -2.0, 0.0], atol=0.15)
    np.testing.assert_allclose(a.std(0), [0.1, 1.0, 3.0], rtol=0.05)


def test_returns_checked_eagerly_and_clipped_under_jit():
    cfg = _cfg()
    state = power.init(cfg, jnp.zeros(3), 1.0)
    thetas = power.sample(jax.random.key(0), cfg, state)
    with pytest.raises(ValueError, match="non-negative"):
        power.update(cfg, state, thetas, jnp.array([0.5, -0.1, 0.2, 0.3]))
    with pytest.raises(ValueError, match="finite"):
        power.update(cfg, state, thetas, jnp.array([0.5, jnp.nan, 0.2, 0.3]))
    with pytest.raises(ValueError, match="non-negative"):
        power.check_returns(np.array([-1.0]))
    # Under jit the check cannot run: negative and NaN returns weigh 0.
    jitted = jax.jit(power.update)
    bad = jitted(cfg, state, thetas, jnp.array([0.5, -0.1, jnp.nan, 0.3]))
    good = power.update(cfg, state, thetas, jnp.array([0.5, 0.0, 0.0, 0.3]))
    np.testing.assert_allclose(bad.theta, good.theta, rtol=1e-6)
    np.testing.assert_allclose(bad.mem_return, good.mem_return)


def test_vmapped_update_equals_loop():
    cfg = _cfg()
    n_problems = 3
    key_t, key_s, key_r = jax.random.split(jax.random.key(7), 3)
    theta0s = jax.random.normal(key_t, (n_problems, 3))
    states = jax.vmap(lambda th: power.init(cfg, th, 0.5))(theta0s)
    thetas = jax.vmap(lambda k, s: power.sample(k, cfg, s))(
        jax.random.split(key_s, n_problems), states
    )
    returns = jax.random.uniform(key_r, (n_problems, 4))
    batched = jax.vmap(power.update, in_axes=(None, 0, 0, 0))(
        cfg, states, thetas, returns
    )
    jitted = jax.jit(power.update)
    for b in range(n_problems):
        one = jax.tree.map(lambda x, b=b: x[b], states)
        eager = power.update(cfg, one, thetas[b], returns[b])
        jit_one = jitted(cfg, one, thetas[b], returns[b])
        for e, j, v in zip(eager, jit_one, batched, strict=True):
            np.testing.assert_allclose(j, e, rtol=1e-6)
            np.testing.assert_allclose(v[b], e, rtol=1e-6)
    assert jitted._cache_size() == 1  # no recompilation across calls


def _run_quadratic(key, n_iters=100):
    """PoWER on R = exp(-|theta - theta*|^2 / (2 s^2)), 40-D, under lax.scan."""
    p, s = 40, 2.0
    theta_star = jax.random.normal(jax.random.key(1), (p,))
    cfg = power.PowerConfig(
        n_params=p, n_rollouts=10, n_best=10, memory=50, sigma_decay=0.98
    )

    def return_fn(thetas):
        return jnp.exp(-jnp.sum((thetas - theta_star) ** 2, -1) / (2 * s**2))

    def body(state, k):
        state, r = power.iterate(k, cfg, state, return_fn)
        return state, (r, jnp.linalg.norm(state.theta - theta_star))

    state = power.init(cfg, jnp.zeros(p), 0.4)
    keys = jax.random.split(key, n_iters)
    run = jax.jit(lambda st, ks: jax.lax.scan(body, st, ks))
    final, (returns, dist) = run(state, keys)
    return final, returns, dist, float(jnp.linalg.norm(theta_star))


def test_converges_on_known_optimum():
    final, returns, dist, d0 = _run_quadratic(jax.random.key(0))
    assert d0 > 6.0  # starts far: initial return exp(-d0^2 / 8) < 0.01
    assert float(dist[-1]) < d0 / 10, (d0, dist[-1])
    assert float(returns[0].mean()) < 0.01
    assert float(returns[-1].mean()) > 0.9
    # sigma decayed by 0.98 per iteration.
    np.testing.assert_allclose(final.sigma, 0.4 * 0.98**100, rtol=1e-4)
    assert int(final.iteration) == 100
    # Memory stays sorted, best first.
    assert bool(jnp.all(jnp.diff(final.mem_return) <= 0))


def test_scan_deterministic_for_same_key():
    a = _run_quadratic(jax.random.key(5), n_iters=10)
    b = _run_quadratic(jax.random.key(5), n_iters=10)
    c = _run_quadratic(jax.random.key(6), n_iters=10)
    for x, y in zip(a[0], b[0], strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a[0].theta, c[0].theta)


def test_validation():
    with pytest.raises(ValueError, match="n_best must be <= memory"):
        power.PowerConfig(n_params=3, n_best=20, memory=10)
    with pytest.raises(ValueError, match="n_rollouts"):
        power.PowerConfig(n_params=3, n_rollouts=0)
    with pytest.raises(ValueError, match="sigma_decay"):
        power.PowerConfig(n_params=3, sigma_decay=0.0)
    with pytest.raises(ValueError, match="min_sigma"):
        power.PowerConfig(n_params=3, min_sigma=-1.0)
    with pytest.raises(TypeError, match="n_params"):
        power.PowerConfig(n_params=3.0)
    cfg = _cfg()
    with pytest.raises(ValueError, match=r"theta0 must have shape \(3,\)"):
        power.init(cfg, jnp.zeros(4), 1.0)
    with pytest.raises(ValueError, match="sigma0 must be a scalar or have shape"):
        power.init(cfg, jnp.zeros(3), jnp.ones(2))
    with pytest.raises(ValueError, match="sigma0 must be finite and > 0"):
        power.init(cfg, jnp.zeros(3), 0.0)
    state = power.init(cfg, jnp.zeros(3), 1.0)
    with pytest.raises(ValueError, match=r"thetas must have shape \(4, 3\)"):
        power.update(cfg, state, jnp.zeros((5, 3)), jnp.ones(4))
    with pytest.raises(ValueError, match=r"returns must have shape \(4,\)"):
        power.update(cfg, state, jnp.zeros((4, 3)), jnp.ones(5))
    with pytest.raises(ValueError, match=r"state.mem_theta must have shape \(7, 3\)"):
        power.update(
            _cfg(n_params=3),
            state._replace(mem_theta=jnp.zeros((6, 3))),
            jnp.zeros((4, 3)),
            jnp.ones(4),
        )
    cleared = power.clear_memory(
        power.update(cfg, state, jnp.zeros((4, 3)), jnp.ones(4))
    )
    assert not bool(cleared.mem_valid.any())
