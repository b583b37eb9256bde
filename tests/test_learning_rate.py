"""Tests of aicsm_jax.learning_rate: parity with scipy's curve_fit, inverse,
jit/vmap."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import curve_fit

from aicsm_jax import learning_rate as lr


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield


def _exp(t, a, b, c):
    return -np.exp(-a * (t - b)) + c


def _logistic(t, a, b, c, d):
    return d / (c + np.exp(-a * (t - b)))


def _data(kind, seed, n=16):
    """Noisy synthetic learning curves like the thesis's Figs. 18-19."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    if kind == "exponential":
        J = _exp(t, 0.35, 3.0, -0.4) + 0.03 * rng.standard_normal(n)
    else:
        J = _logistic(t, 0.8, 5.0, 1.0, 0.66) + 0.01 * rng.standard_normal(n)
    return t, J


def _params(p, names):
    return np.array([float(getattr(p, k)) for k in names])


# (config, scipy model of the free parameters, names of the free parameters)
CASES = {
    "eq34": (lr.eq34(), lambda t, a, b, c: _exp(t, a, b, c), ("a", "b", "c")),
    "eq45": (lr.eq45(), lambda t, a, b: _exp(t, a, b, 0.0), ("a", "b")),
    "eq34_fixed_c": (
        lr.LRConfig("exponential", fixed_c=-0.3),
        lambda t, a, b: _exp(t, a, b, -0.3),
        ("a", "b"),
    ),
    "eq42_c1": (
        lr.eq42(),
        lambda t, a, b, d: _logistic(t, a, b, 1.0, d),
        ("a", "b", "d"),
    ),
    "eq43_066": (
        lr.eq43(0.66),
        lambda t, a, b: _logistic(t, a, b, 1.0, 0.66),
        ("a", "b"),
    ),
    "eq42_c2": (
        lr.LRConfig("logistic", fixed_c=2.0),
        lambda t, a, b, d: _logistic(t, a, b, 2.0, d),
        ("a", "b", "d"),
    ),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", list(CASES))
def test_fit_matches_curve_fit(x64, name, seed):
    cfg, f, names = CASES[name]
    t, J = _data(cfg.model, seed)
    if name == "eq45":
        J = J - J.max() - 0.02  # eq. (44)-style rewards: all below 0
    p = lr.fit(cfg, t, J, np.ones_like(t, bool))
    ref, _ = curve_fit(f, t, J, p0=np.ones(len(names)), maxfev=20000)
    np.testing.assert_allclose(_params(p, names), ref, rtol=1e-3)


def test_fit_eq43_best_uses_best_reward(x64):
    t, J = _data("logistic", 3)
    p = lr.fit(lr.eq43("best"), t, J, np.ones_like(t, bool))
    d = J.max()
    ref, _ = curve_fit(lambda t, a, b: _logistic(t, a, b, 1.0, d), t, J, p0=[1, 1])
    assert float(p.d) == pytest.approx(d)
    np.testing.assert_allclose(_params(p, ("a", "b")), ref, rtol=1e-3)


def test_fit_logistic_all_free_matches_identifiable_part(x64):
    # With c and d free only a, d/c and b - ln(c)/a are determined.
    t, J = _data("logistic", 4)
    p = lr.fit(lr.eq42(fixed_c=None), t, J, np.ones_like(t, bool))
    # curve_fit's default start (all ones) diverges here (a < 0); start it nearby.
    ref, _ = curve_fit(_logistic, t, J, p0=[0.5, 4.0, 1.0, 0.6], maxfev=20000)
    a, b, c, d = ref
    got = [float(p.a), float(p.d / p.c), float(p.b - jnp.log(p.c) / p.a)]
    np.testing.assert_allclose(got, [a, d / c, b - np.log(c) / a], rtol=1e-3)
    np.testing.assert_allclose(
        lr.evaluate(lr.eq42(None), p, t), _logistic(t, *ref), atol=1e-6
    )


@pytest.mark.parametrize("name", ["eq34", "eq42_c1"])
def test_fit_float32_close_to_curve_fit(name):
    cfg, f, names = CASES[name]
    t, J = _data(cfg.model, 5)
    p = lr.fit(cfg, t.astype(np.float32), J.astype(np.float32), np.ones(t.size, bool))
    assert p.a.dtype == jnp.float32
    ref, _ = curve_fit(f, t, J, p0=np.ones(len(names)))
    np.testing.assert_allclose(_params(p, names), ref, rtol=1e-2)


@pytest.mark.parametrize("name", ["eq34", "eq42_c1"])
def test_masked_points_are_ignored(x64, name):
    cfg, _, names = CASES[name]
    t, J = _data(cfg.model, 6, n=12)
    p_ref = lr.fit(cfg, t, J, np.ones_like(t, bool))
    # Same data spread over 20 slots, the padding full of garbage.
    idx = np.array([0, 2, 3, 5, 6, 9, 10, 11, 14, 15, 17, 19])
    tt = np.full(20, 1e3)
    JJ = np.full(20, np.nan)
    JJ[1::3] = 1e6
    mask = np.zeros(20, bool)
    tt[idx], JJ[idx], mask[idx] = t, J, True
    p = lr.fit(cfg, tt, JJ, mask)
    np.testing.assert_allclose(_params(p, names), _params(p_ref, names), rtol=1e-8)


@pytest.mark.parametrize("name", ["eq34", "eq43_066"])
def test_fit_eager_jit_vmap_agree(name):
    cfg, _, names = CASES[name]
    cfg = dataclasses.replace(cfg, n_iter=5)  # op-by-op eager runs are slow
    data = [_data(cfg.model, s) for s in range(4)]
    t = np.stack([d[0] for d in data]).astype(np.float32)
    J = np.stack([d[1] for d in data]).astype(np.float32)
    m = np.ones_like(t, bool)
    m[1, -3:] = False
    with jax.disable_jit():
        eager = [lr.fit(cfg, t[i], J[i], m[i]) for i in range(2)]
    jitted = jax.jit(lr.fit, static_argnums=0)
    batched = jax.jit(jax.vmap(lr.fit, in_axes=(None, 0, 0, 0)), static_argnums=0)
    pb = batched(cfg, t, J, m)
    for i in range(2):
        pj = jitted(cfg, t[i], J[i], m[i])
        pv = jax.tree.map(lambda x, i=i: x[i], pb)
        for k in names:
            np.testing.assert_allclose(getattr(pj, k), getattr(eager[i], k), rtol=1e-4)
            np.testing.assert_allclose(getattr(pv, k), getattr(eager[i], k), rtol=1e-4)


def test_fit_does_not_recompile():
    cfg = lr.eq45()
    t, J = _data("exponential", 0)
    t, J = t.astype(np.float32), (J - J.max() - 0.1).astype(np.float32)
    f = jax.jit(lr.fit, static_argnums=0)
    m = np.ones_like(t, bool)
    f(cfg, t, J, m)
    n = f._cache_size()
    f(cfg, t, J * 1.1, m)
    assert f._cache_size() == n


# ----------------------------------------------------------------------- inverse

P_EXP = lr.LRParams(*map(jnp.float32, (0.4, 2.0, -0.3, 0.0)))
P_LOG = lr.LRParams(*map(jnp.float32, (0.8, 5.0, 1.0, 0.66)))
P_LOG_C = lr.LRParams(*map(jnp.float32, (0.8, 5.0, 2.5, 1.5)))


@pytest.mark.parametrize(
    "cfg,p", [(lr.eq34(), P_EXP), (lr.eq43(0.66), P_LOG), (lr.eq42(2.5), P_LOG_C)]
)
def test_inverse_round_trip(cfg, p):
    t = jnp.linspace(-2.0, 14.0, 33)
    np.testing.assert_allclose(lr.inverse(cfg, p, lr.evaluate(cfg, p, t)), t, atol=2e-3)


def test_inverse_closed_form_exponential():
    # t = b - ln(c - J) / a
    J = jnp.array([-5.0, -1.0, -0.5, -0.31])
    a, b, c, _ = P_EXP
    np.testing.assert_allclose(
        lr.inverse(lr.eq34(), P_EXP, J), b - np.log(c - np.asarray(J)) / a, rtol=1e-5
    )


def test_inverse_clamps_exponential():
    cfg = lr.eq34()
    a, b, c, _ = map(float, P_EXP)
    t_max = -np.log(cfg.inverse_eps) / a
    J = jnp.array([c, c + 1e-9, c + 1.0, 1e30, np.finfo(np.float32).max])
    t = lr.inverse(cfg, P_EXP, J)
    assert np.all(np.isfinite(t))
    np.testing.assert_allclose(t, t_max, rtol=1e-5)
    # and the clamp is continuous: just below it the exact inverse takes over
    gap = cfg.inverse_eps * np.exp(a * b)
    np.testing.assert_allclose(
        lr.inverse(cfg, P_EXP, c - 2 * gap), t_max - np.log(2) / a, rtol=1e-3
    )
    # far below the curve: finite, earlier times, still exact
    t_low = lr.inverse(cfg, P_EXP, jnp.array([-1e30]))
    assert np.isfinite(t_low).all() and t_low[0] < -100


@pytest.mark.parametrize("p", [P_LOG, P_LOG_C])
def test_inverse_clamps_logistic(p):
    cfg = lr.LRConfig("logistic", fixed_c=float(p.c))
    a, b, c, d = map(float, p)
    e = cfg.inverse_eps
    lo = b - (np.log(c) + np.log((1 - e) / e)) / a
    hi = b - (np.log(c) + np.log(e / (1 - e))) / a
    J = jnp.array([-1e30, -1.0, 0.0, d / c, d / c + 1.0, 1e30])
    t = lr.inverse(cfg, p, J)
    assert np.all(np.isfinite(t))
    # float32 rounds 1 - eps, hence the tolerance
    np.testing.assert_allclose(t, [lo, lo, lo, hi, hi, hi], rtol=2e-3)


@pytest.mark.parametrize("cfg,p", [(lr.eq34(), P_EXP), (lr.eq43(0.66), P_LOG)])
def test_inverse_monotone_and_finite_on_wide_range(cfg, p):
    J = jnp.concatenate([-jnp.logspace(-8, 30, 200)[::-1], jnp.linspace(-1, 1, 401)])
    J = jnp.sort(J)
    t = lr.inverse(cfg, p, J)
    assert np.all(np.isfinite(t))
    assert np.all(np.diff(np.asarray(t)) >= 0)
    assert np.all(np.isfinite(lr.evaluate(cfg, p, t)))


def test_inverse_tiny_rate_is_finite():
    p = P_EXP._replace(a=jnp.float32(0.0))
    assert np.isfinite(lr.inverse(lr.eq34(), p, jnp.float32(-1.0)))


def test_inverse_eager_jit_vmap_agree():
    cfg = lr.eq34()
    J = jnp.linspace(-2.0, 0.5, 7)
    eager = lr.inverse(cfg, P_EXP, J)
    np.testing.assert_allclose(
        jax.jit(lr.inverse, static_argnums=0)(cfg, P_EXP, J), eager
    )
    ps = jax.tree.map(lambda x: jnp.stack([x, x]), P_EXP)
    vm = jax.vmap(lr.inverse, in_axes=(None, 0, None))(cfg, ps, J)
    np.testing.assert_allclose(vm, jnp.stack([eager, eager]), rtol=1e-6)


# ------------------------------------------------------------------------ checks


def test_config_validation():
    with pytest.raises(ValueError, match="model"):
        lr.LRConfig("linear")
    with pytest.raises(ValueError, match="fixed_d"):
        lr.LRConfig("exponential", fixed_d=0.66)
    with pytest.raises(ValueError, match="fixed_c must be > 0"):
        lr.LRConfig("logistic", fixed_c=0.0)
    with pytest.raises(ValueError, match="fixed_d"):
        lr.LRConfig("logistic", fixed_d="max")
    with pytest.raises(ValueError, match="inverse_eps"):
        lr.LRConfig(inverse_eps=0.0)
    assert lr.eq34().n_free == 3 and lr.eq45().n_free == 2
    assert lr.eq42().n_free == 3 and lr.eq43().n_free == 2


def test_fit_shape_errors():
    with pytest.raises(ValueError, match=r"shape \(T,\)"):
        lr.fit(lr.eq34(), np.zeros((2, 3)), np.zeros((2, 3)), np.ones((2, 3), bool))
    with pytest.raises(ValueError, match="share shape"):
        lr.fit(lr.eq34(), np.zeros(4), np.zeros(5), np.ones(4, bool))
