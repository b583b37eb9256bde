"""Tests of aicsm_jax.acquisition: both EISP sweeps against independent references."""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from aicsm_jax import acquisition as acq
from aicsm_jax import gp
from aicsm_jax import learning_rate as lr


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield


# ------------------------------------------------------- learning-rate EISP


def _np_eisp(taus, R, a, b, c, delta, c_d, variant, lo, hi):
    """Eqs. (36)-(39) for the exponential model, one candidate at a time."""
    taus = np.asarray(taus, float).reshape(len(R), -1)
    t = b - np.log(c - R) / a  # eq. (36), every R below the asymptote
    dR = (-np.exp(-a * (t + delta - b)) + c) - R  # eq. (37)
    out = []
    for k in range(len(R)):
        total = 0.0
        for i in range(len(R)):
            w = np.exp(c_d * np.sum((taus[i] - taus[k]) ** 2))
            inc = dR[i] if variant == "as_written" else dR[k]
            r_next = R[i] + inc * w  # eq. (38)
            total += r_next - R[i]
        out.append(total / np.prod(np.asarray(hi) - np.asarray(lo)))  # eq. (39)
    return np.array(out)


TAUS = np.array([29.0, 31.0, 32.0, 35.0, 38.0, 43.0])  # cm
R = np.array([-3.0, -1.5, -0.8, -0.1, -1.0, -4.0])  # eq. (44)-style rewards
P45 = lr.LRParams(*map(jnp.float32, (0.5, 1.0, 0.0, 0.0)))  # eq. (45): c = 0


@pytest.mark.parametrize("variant", ["as_written", "candidate"])
def test_eisp_matches_numpy_reference(variant):
    cfg = acq.EISPConfig(variant=variant)
    got = acq.eisp_learning_rate(cfg, lr.eq45(), P45, TAUS, R, 29.0, 43.0)
    ref = _np_eisp(TAUS, R, 0.5, 1.0, 0.0, 2.0, -0.1, variant, 29.0, 43.0)
    np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_predicted_improvement_by_hand():
    # eq. (45): J = -exp(-a (t - b)), so Delta R = -R (1 - exp(-a Delta)), for any b.
    dr = acq.predicted_improvement(acq.EISPConfig(), lr.eq45(), P45, jnp.asarray(R))
    np.testing.assert_allclose(dr, -R * (1 - np.exp(-0.5 * 2.0)), rtol=1e-5)


def test_eisp_by_hand_two_tasks():
    # Two tasks 1 cm apart, c_d = -0.1: w = [[1, e^-0.1], [e^-0.1, 1]].
    taus, r = np.array([30.0, 31.0]), np.array([-1.0, -2.0])
    g = 1 - np.exp(-1.0)
    dr = -r * g  # [g, 2 g]
    w = np.exp(-0.1)
    cand = acq.eisp_learning_rate(
        acq.EISPConfig(variant="candidate"), lr.eq45(), P45, taus, r, 30.0, 31.0
    )
    np.testing.assert_allclose(cand, [dr[0] * (1 + w), dr[1] * (1 + w)], rtol=1e-5)
    cfg = acq.EISPConfig(variant="as_written")
    wrt = acq.eisp_learning_rate(cfg, lr.eq45(), P45, taus, r, 30.0, 31.0)
    np.testing.assert_allclose(wrt, [dr[0] + w * dr[1], dr[1] + w * dr[0]], rtol=1e-5)


def test_variants_agree_on_flat_reward_and_differ_otherwise():
    flat = np.full(6, -1.0)
    e = [
        acq.eisp_learning_rate(
            acq.EISPConfig(variant=v), lr.eq45(), P45, TAUS, r, 29, 43
        )
        for r in (flat, R)
        for v in ("as_written", "candidate")
    ]
    np.testing.assert_allclose(e[0], e[1], rtol=1e-6)
    assert np.max(np.abs(np.asarray(e[2]) - np.asarray(e[3]))) > 1e-2
    # "candidate" bounds every task's gain by the candidate's own improvement.
    dr = np.asarray(acq.predicted_improvement(acq.EISPConfig(), lr.eq45(), P45, R))
    w = np.exp(-0.1 * (TAUS[:, None] - TAUS[None]) ** 2)
    np.testing.assert_allclose(np.asarray(e[3]) * 14.0, dr * w.sum(1), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(e[2]) * 14.0, w @ dr, rtol=1e-5)


@pytest.mark.parametrize("variant", ["as_written", "candidate"])
def test_low_reward_high_improvement_candidate_wins(variant):
    taus = np.arange(29.0, 44.0)
    r = np.full(15, -0.2)
    r[9] = -3.0  # 38 cm: far from the asymptote, so J predicts the largest gain
    eisp = acq.eisp_learning_rate(
        acq.EISPConfig(variant=variant), lr.eq45(), P45, taus, r, 29, 43
    )
    assert int(acq.select(eisp)) == 9


def test_reward_at_or_above_asymptote_is_finite_and_gains_nothing():
    r = np.array([-1.0, 0.0, 0.3, 1e30])  # asymptote c = 0
    dr = acq.predicted_improvement(acq.EISPConfig(), lr.eq45(), P45, r)
    assert np.all(np.isfinite(dr))
    np.testing.assert_allclose(dr[1:], 0.0, atol=1e-6)
    raw = acq.predicted_improvement(
        acq.EISPConfig(nonnegative=False), lr.eq45(), P45, r
    )
    assert np.all(np.isfinite(raw)) and raw[2] < 0
    eisp = acq.eisp_learning_rate(
        acq.EISPConfig(), lr.eq45(), P45, [30, 31, 32, 33], r, 29, 43
    )
    assert np.all(np.isfinite(eisp)) and int(acq.select(eisp)) == 0


def test_logistic_zero_rewards_are_finite():
    # eq. (43) with eq. (41) rewards: untouched tasks score exactly 0.
    p = lr.LRParams(*map(jnp.float32, (0.8, 5.0, 1.0, 0.66)))
    r = np.array([0.0, 0.0, 0.3, 0.66, 0.7])
    eisp = acq.eisp_learning_rate(
        acq.EISPConfig(), lr.eq43(0.66), p, TAUS[:5], r, 29, 43
    )
    assert np.all(np.isfinite(eisp)) and np.all(np.asarray(eisp) >= 0)
    assert int(acq.select(eisp)) == 2  # the middle of the logistic curve learns fastest


def test_eisp_two_dimensional_taus():
    taus = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    r = np.array([-1.0, -2.0, -0.5])
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 2.0])
    for v in ("as_written", "candidate"):
        got = acq.eisp_learning_rate(
            acq.EISPConfig(variant=v), lr.eq45(), P45, taus, r, lo, hi
        )
        ref = _np_eisp(taus, r, 0.5, 1.0, 0.0, 2.0, -0.1, v, lo, hi)
        np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_select_ties_take_the_first():
    assert int(acq.select(jnp.array([0.1, 0.5, 0.5, 0.2]))) == 1


def test_eisp_eager_jit_vmap_agree():
    cfg, lcfg = acq.EISPConfig(), lr.eq34()
    ps = lr.LRParams(
        jnp.array([0.3, 0.5, 0.9]),
        jnp.array([0.0, 1.0, 2.0]),
        jnp.array([0.0, 0.1, -0.2]),
        jnp.zeros(3),
    )
    rs = jnp.stack([jnp.asarray(R), jnp.asarray(R) * 0.5, jnp.asarray(R) - 0.3])
    eager = [
        acq.eisp_learning_rate(
            cfg, lcfg, jax.tree.map(lambda x, i=i: x[i], ps), TAUS, rs[i], 29, 43
        )
        for i in range(3)
    ]
    f = jax.jit(acq.eisp_learning_rate, static_argnums=(0, 1))
    batched = jax.jit(
        jax.vmap(acq.eisp_learning_rate, in_axes=(None, None, 0, None, 0, None, None)),
        static_argnums=(0, 1),
    )
    vb = batched(cfg, lcfg, ps, TAUS, rs, 29.0, 43.0)
    for i in range(3):
        pi = jax.tree.map(lambda x, i=i: x[i], ps)
        np.testing.assert_allclose(
            f(cfg, lcfg, pi, TAUS, rs[i], 29.0, 43.0), eager[i], rtol=1e-6
        )
        np.testing.assert_allclose(vb[i], eager[i], rtol=1e-6)


def test_fit_then_eisp_vmapped_over_seeds():
    # Line 3 then lines 9-13 of Algorithm 2, for 8 seeds in one call.
    rng = np.random.default_rng(0)
    t = np.arange(10.0, dtype=np.float32)
    J = -np.exp(-0.4 * (t - 1.0)) + 0.05 * rng.standard_normal((8, 10))
    r_model = -rng.uniform(0.1, 3.0, (8, 6))

    def one(J, r):
        p = lr.fit(lr.eq45(), t, J, jnp.ones(10, bool))
        e = acq.eisp_learning_rate(acq.EISPConfig(), lr.eq45(), p, TAUS, r, 29.0, 43.0)
        return acq.select(e), e

    idx, e = jax.jit(jax.vmap(one))(J.astype(np.float32), r_model.astype(np.float32))
    for s in (0, 5):
        i1, e1 = one(J[s].astype(np.float32), r_model[s].astype(np.float32))
        assert int(i1) == int(idx[s])
        np.testing.assert_allclose(e1, e[s], rtol=1e-4)


def test_eisp_input_checks():
    with pytest.raises(ValueError, match="r_model must have shape"):
        acq.eisp_learning_rate(acq.EISPConfig(), lr.eq45(), P45, TAUS, R[:3], 29, 43)
    with pytest.raises(ValueError, match="tau_high > tau_low"):
        acq.eisp_learning_rate(acq.EISPConfig(), lr.eq45(), P45, TAUS, R, 43, 29)
    with pytest.raises(ValueError, match="taus must have shape"):
        acq.eisp_learning_rate(
            acq.EISPConfig(), lr.eq45(), P45, np.zeros((2, 3, 1)), R, 0, 1
        )
    with pytest.raises(ValueError, match="variant"):
        acq.EISPConfig(variant="both")
    with pytest.raises(ValueError, match="c_d"):
        acq.EISPConfig(c_d=0.1)
    with pytest.raises(ValueError, match="delta"):
        acq.EISPConfig(delta=0)


# ---------------------------------------------------------------- da Silva EISP

NOISE = 0.01
JITTER = 1e-10


def _gp(kind):
    cfg = gp.GPConfig(kind=kind, jitter=JITTER)
    p = gp.default_params(
        cfg, amplitude=0.8, lengthscale=2.5, noise=NOISE, time_lengthscale=4.0
    )
    ls = [2.5] if kind == "rbf" else [2.5, 4.0]
    return cfg, p, C(0.8) * RBF(ls) + WhiteKernel(NOISE)


def _sk_eisp(kernel, X, y, cands, evals, st, t_now):
    """Eqs. (2)-(3) with scikit-learn, refit-free (optimizer=None)."""
    add_t = (
        (lambda x, t: np.column_stack([x, np.full(len(x), t)]))
        if st
        else (lambda x, t: x)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = GaussianProcessRegressor(kernel, alpha=JITTER, optimizer=None).fit(X, y)
        mu_t = g.predict(add_t(evals, t_now))
        out = []
        for c in cands:
            m, s = g.predict(add_t(c[None], t_now), return_std=True)
            s_latent = np.sqrt(
                max(s[0] ** 2 - NOISE, 0.0)
            )  # sklearn adds the white noise
            j = m[0] + 1.96 * s_latent  # eq. (3)
            Xu = np.vstack([X, add_t(c[None], t_now + 1)])
            gu = GaussianProcessRegressor(kernel, alpha=JITTER, optimizer=None)
            gu.fit(Xu, np.append(y, j))
            out.append(np.mean(gu.predict(add_t(evals, t_now + 1)) - mu_t))  # eq. (2)
    return np.array(out)


def _reward_data(st, n=7, seed=0):
    rng = np.random.default_rng(seed)
    tau = rng.choice(np.arange(29.0, 44.0), n, replace=False)
    y = -0.5 * ((tau - 36.0) / 5.0) ** 2 + 0.05 * rng.standard_normal(n)
    if st:
        return np.column_stack([tau, np.arange(n, dtype=float)]), y
    return tau[:, None], y


@pytest.mark.parametrize("kind", ["rbf", "spatiotemporal"])
def test_dasilva_matches_sklearn(x64, kind):
    cfg, p, kernel = _gp(kind)
    st = kind == "spatiotemporal"
    X, y = _reward_data(st)
    cands = np.arange(29.0, 44.0)[:, None]
    evals = np.linspace(29.0, 43.0, 8)[:, None]
    t_now = 6.0
    got = acq.eisp_dasilva(cfg, p, X, y, np.ones(len(y), bool), cands, evals, t_now)
    ref = _sk_eisp(kernel, X, y, cands, evals, st, t_now)
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9)


def test_dasilva_masked_rows_ignored_and_uncertain_candidate_wins(x64):
    cfg, p, _ = _gp("rbf")
    X = np.array([[30.0], [31.0], [32.0], [33.0]])
    y = np.array([0.1, 0.2, 0.15, 0.1])
    cands = np.array([30.5, 42.0])[:, None]
    evals = np.arange(29.0, 44.0)[:, None]
    e = acq.eisp_dasilva(cfg, p, X, y, np.ones(4, bool), cands, evals)
    assert int(acq.select(e)) == 1  # far from the data, sigma_t is large
    Xp = np.vstack([X[:2], [[1e3]], X[2:], [[-7.0]]])
    yp = np.concatenate([y[:2], [1e6], y[2:], [np.nan]])
    mp = np.array([True, True, False, True, True, False])
    ep = acq.eisp_dasilva(cfg, p, Xp, yp, mp, cands, evals)
    np.testing.assert_allclose(ep, e, rtol=1e-9)


def test_dasilva_call_jit_vmap_agree():
    cfg, p, _ = _gp("spatiotemporal")
    data = [_reward_data(True, seed=s) for s in range(3)]
    X = np.stack([d[0] for d in data]).astype(np.float32)
    y = np.stack([d[1] for d in data]).astype(np.float32)
    m = np.ones(y.shape, bool)
    cands = np.arange(29.0, 44.0, 2.0, dtype=np.float32)
    evals = np.arange(29.0, 44.0, dtype=np.float32)
    ts = np.array([6.0, 6.0, 7.0], np.float32)
    # eisp_dasilva is a jitted front door; op-by-op (disable_jit) takes ~15 s.
    eager = acq.eisp_dasilva(cfg, p, X[2], y[2], m[2], cands, evals, ts[2])
    f = jax.jit(acq.eisp_dasilva, static_argnums=0)
    vf = jax.jit(
        jax.vmap(acq.eisp_dasilva, in_axes=(None, None, 0, 0, 0, None, None, 0)),
        static_argnums=0,
    )
    vb = vf(cfg, p, X, y, m, cands, evals, ts)
    np.testing.assert_allclose(vb[2], eager, rtol=1e-4, atol=1e-6)
    for i in range(3):
        fi = f(cfg, p, X[i], y[i], m[i], cands, evals, ts[i])
        np.testing.assert_allclose(vb[i], fi, rtol=1e-4, atol=1e-6)


def test_dasilva_input_checks():
    cfg, p, _ = _gp("spatiotemporal")
    X, y = _reward_data(False)
    with pytest.raises(ValueError, match=r"X must have shape \(M, 2\)"):
        acq.eisp_dasilva(cfg, p, X, y, np.ones(7, bool), X[:, 0], X[:, 0], 1.0)
    X, y = _reward_data(True)
    with pytest.raises(ValueError, match="y and mask"):
        acq.eisp_dasilva(cfg, p, X, y[:3], np.ones(7, bool), X[:, 0], X[:, 0], 1.0)


def test_batch_of_64_gp_fits_and_sweeps_is_one_call():
    """64 independent (GP evidence fit + da Silva EISP sweep) problems, one jit."""
    cfg = gp.GPConfig(kind="spatiotemporal", n_steps=40, n_restarts=2)
    init = gp.default_params(
        cfg, amplitude=0.5, lengthscale=3.0, noise=1e-2, time_lengthscale=5.0
    )
    cands = jnp.arange(29.0, 44.0)
    cap = 12  # fixed capacity of the reward database

    def problem(key, X, y, mask, t_now):
        params = gp.fit(key, cfg, X, y[:, None], mask, init=init)
        eisp = acq.eisp_dasilva(cfg, params, X, y, mask, cands, cands, t_now)
        return acq.select(eisp), eisp

    def batch(seed):
        rng = np.random.default_rng(seed)
        n = rng.integers(4, cap + 1, 64)
        tau = rng.uniform(29.0, 43.0, (64, cap))
        X = np.stack([tau, np.broadcast_to(np.arange(cap, dtype=float), (64, cap))], -1)
        y = -0.5 * ((tau - 36.0) / 5.0) ** 2 + 0.05 * rng.standard_normal((64, cap))
        mask = np.arange(cap)[None] < n[:, None]
        keys = jax.random.split(jax.random.key(seed), 64)
        return (
            keys,
            X.astype(np.float32),
            y.astype(np.float32),
            mask,
            n.astype(np.float32),
        )

    run = jax.jit(jax.vmap(problem))
    idx, eisp = run(*batch(0))
    assert idx.shape == (64,) and eisp.shape == (64, 15)
    assert np.all(np.isfinite(eisp))
    n_compiled = run._cache_size()
    _, eisp2 = run(*batch(1))
    assert run._cache_size() == n_compiled == 1
    assert not np.allclose(eisp, eisp2)  # new data, new answer, same program
    # one problem of the batch, alone, gives the same answer
    keys, X, y, mask, t = batch(0)
    _, e3 = jax.jit(problem)(keys[3], X[3], y[3], mask[3], t[3])
    np.testing.assert_allclose(e3, eisp[3], rtol=1e-3, atol=1e-5)


def test_exponential_eisp_does_not_depend_on_b():
    # eqs. (36)-(37) with eq. (34): Delta R = (c - R)(1 - exp(-a Delta)), any b.
    cfg = acq.EISPConfig(variant="as_written")
    e = [
        acq.eisp_learning_rate(
            cfg, lr.eq34(), P45._replace(b=jnp.float32(b)), TAUS, R, 29, 43
        )
        for b in (-3.0, 1.0, 4.0)
    ]
    np.testing.assert_allclose(e[0], e[1], rtol=1e-4)
    np.testing.assert_allclose(e[2], e[1], rtol=1e-4)


# ------------------------------------------------- task parameters in 2-D


def _np_eisp_2d(grid, R, a, b, delta, c_d, variant, lo, hi):
    """Eqs. (36)-(39) for eq. (45) (c = 0) on a (K, 2) grid, written out per
    coordinate: the weight is exp(c1 dx^2 + c2 dy^2) with c_d = (c1, c2)."""
    t = b - np.log(-R) / a  # eq. (36)
    dR = -np.exp(-a * (t + delta - b)) - R  # eq. (37)
    c1, c2 = c_d
    vol = (hi[0] - lo[0]) * (hi[1] - lo[1])  # eq. (39)'s tau_max - tau_min in 2-D
    out = np.zeros(len(R))
    for kc in range(len(R)):
        for i in range(len(R)):
            dx, dy = grid[i, 0] - grid[kc, 0], grid[i, 1] - grid[kc, 1]
            w = math.exp(c1 * dx * dx + c2 * dy * dy)
            out[kc] += (dR[i] if variant == "as_written" else dR[kc]) * w
    return out / vol


@pytest.mark.parametrize("variant", ["as_written", "candidate"])
@pytest.mark.parametrize("c_d", [-0.1, (-0.05, -0.4)])
def test_eisp_on_a_product_grid_matches_numpy(variant, c_d):
    from aicsm_jax.tasks.grid import product_grid

    grid = product_grid([120.0, 122.0, 124.0, 126.0], [135.0, 136.0, 137.0])
    R = -(0.5 + 0.02 * (grid[:, 0] - 123.0) ** 2 + 0.3 * (grid[:, 1] - 135.0))
    lo, hi = grid.min(0), grid.max(0)
    cfg = acq.EISPConfig(variant=variant, c_d=c_d)
    got = acq.eisp_learning_rate(cfg, lr.eq45(), P45, grid, R, lo, hi)
    cc = (c_d, c_d) if np.isscalar(c_d) else c_d
    ref = _np_eisp_2d(
        grid.astype(float), R.astype(float), 0.5, 1.0, 2.0, cc, variant, lo, hi
    )
    assert got.shape == (12,)
    np.testing.assert_allclose(got, ref, rtol=1e-5)
    # neighbours share gains: the weights are not all ~0 or ~1 on this grid
    assert np.ptp(np.asarray(got)) > 0


def test_per_dimension_c_d_checks():
    with pytest.raises(ValueError, match="c_d must be <= 0"):
        acq.EISPConfig(c_d=(-0.1, 0.2))
    cfg = acq.EISPConfig(c_d=[-0.1, -0.2])
    assert cfg.c_d == (-0.1, -0.2)  # stored as a tuple: the config stays hashable
    hash(cfg)
    grid = np.zeros((3, 3))
    grid[:, 0] = [0.0, 1.0, 2.0]
    with pytest.raises(ValueError, match="2 entries but tau has 3"):
        acq.eisp_learning_rate(cfg, lr.eq45(), P45, grid, -np.ones(3), 0.0, 2.0)


# ------------------------------------------------ options beyond the thesis
def _toy_model():
    taus = jnp.arange(29.0, 44.0, 2.0)  # (8,)
    params = lr.LRParams(
        a=jnp.float32(0.5), b=jnp.float32(-2.0), c=jnp.float32(0.0), d=jnp.float32(0)
    )
    r = -jnp.linspace(3.0, 0.2, taus.size)  # the short strings are worst
    return taus, params, r


def test_exploration_bonus_lifts_unpractised_candidates():
    eisp = jnp.array([1.5, 2.0, 0.5])
    counts = jnp.array([0, 8, 3])
    got = acq.exploration_bonus(eisp, counts, 0.5)
    np.testing.assert_allclose(got, eisp + 0.5 * 2.0 / np.sqrt(1 + np.array([0, 8, 3])))
    assert int(acq.select(got)) == 0  # the never-practised one overtakes
    np.testing.assert_allclose(acq.exploration_bonus(eisp, counts, 0.0), eisp)


def test_exclude_keeps_a_pick_when_everything_is_excluded():
    s = jnp.array([3.0, 1.0, 2.0])
    assert int(acq.select(acq.exclude(s, jnp.array([False, True, True])))) == 2
    np.testing.assert_array_equal(acq.exclude(s, jnp.zeros(3, bool)), s)


def test_select_batch_first_pick_is_eq40_and_picks_are_distinct():
    taus, params, r = _toy_model()
    cfg = acq.EISPConfig(delta=2.0, c_d=-0.1)
    eisp = acq.eisp_learning_rate(cfg, lr.eq34(), params, taus, r, 29.0, 43.0)
    picks, first = acq.select_batch(cfg, lr.eq34(), params, taus, r, 29.0, 43.0, 3)
    np.testing.assert_allclose(first, eisp, rtol=1e-6)
    assert int(picks[0]) == int(acq.select(eisp))
    assert len(set(np.asarray(picks).tolist())) == 3
    # the second pick sees eq. (38)'s predicted rewards after the first: the
    # region the first pick improves loses EISP, so the second lies away from it
    r1 = acq.predicted_rewards(cfg, lr.eq34(), params, taus, r, picks[0])
    assert np.all(np.asarray(r1) >= np.asarray(r))
    e1 = acq.eisp_learning_rate(cfg, lr.eq34(), params, taus, r1, 29.0, 43.0)
    assert int(picks[1]) == int(acq.select(e1.at[picks[0]].set(-jnp.inf)))
    # jit and vmap over seeds' reward models agree with the eager picks
    f = jax.jit(
        jax.vmap(
            lambda rr: acq.select_batch(
                cfg, lr.eq34(), params, taus, rr, 29.0, 43.0, 3
            )[0]
        )
    )
    np.testing.assert_array_equal(f(jnp.stack([r, r]))[1], picks)
    with pytest.raises(ValueError, match="n must lie"):
        acq.select_batch(cfg, lr.eq34(), params, taus, r, 29.0, 43.0, 9)


def test_refit_recovers_the_exponential_from_improvements():
    """Pairs (J(t), J(t + n)) of a known eq. (34) model give back its a and c
    from a wrong start; b keeps J(0)."""
    true = lr.LRParams(
        a=jnp.float32(0.4), b=jnp.float32(-3.0), c=jnp.float32(-0.5), d=jnp.float32(0)
    )
    t = jnp.array([0.0, 1.0, 2.0, 3.0, 5.0, 8.0])
    n = jnp.array([1.0, 1.0, 2.0, 2.0, 2.0, 2.0])
    before = lr.evaluate(lr.eq34(), true, t)
    after = lr.evaluate(lr.eq34(), true, t + n)
    start = lr.LRParams(
        a=jnp.float32(0.1), b=jnp.float32(-1.0), c=jnp.float32(-2.0), d=jnp.float32(0)
    )
    j0 = lr.evaluate(lr.eq34(), start, 0.0)
    mask = jnp.ones(t.size, bool).at[-1].set(False)  # a masked pair is ignored
    got = lr.refit_improvements(
        lr.eq34(), start, before, after.at[-1].set(99.0), n, mask, j0
    )
    np.testing.assert_allclose([got.a, got.c], [0.4, -0.5], rtol=1e-3)
    np.testing.assert_allclose(lr.evaluate(lr.eq34(), got, 0.0), j0, rtol=1e-5)
    # eq. (45): c stays 0, only a is refitted
    fixed = lr.refit_improvements(lr.eq45(), start, before, after, n, mask, j0)
    assert float(fixed.c) == 0.0
    with pytest.raises(ValueError, match="exponential"):
        lr.refit_improvements(lr.eq43(), start, before, after, n, mask, j0)
