"""GP regression against scikit-learn's GaussianProcessRegressor (float64).

x64 is switched on per test through the ``x64`` fixture (a ``jax.enable_x64``
context), so it never leaks into other test files; ``test_x64_does_not_leak``
checks that.
"""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, DotProduct, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from aicsm_jax import gp
from aicsm_jax.learners import LearnerConfig, reward_gp_config

RTOL = 1e-6
ALPHA = 1e-10  # scikit-learn's alpha == our jitter


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield


def _data(seed=0, n=12, d=1, k=2, quad=False):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2.0, 2.0, (n, d))
    s = X.sum(1, keepdims=True)
    if quad:
        f = np.concatenate([0.5 * s**2 - s, -0.3 * s**2 + 0.2], 1)
    else:
        f = np.concatenate([np.sin(2.0 * s), np.cos(s)], 1)
    Y = f[:, :k] + 0.1 * rng.normal(size=(n, k))
    return X, Y


def _models(kind, d=1):
    """(our config, our params, the equivalent scikit-learn kernel)."""
    cfg = gp.GPConfig(kind=kind, jitter=ALPHA)
    if kind == "rbf":
        p = gp.default_params(cfg, amplitude=1.3, lengthscale=0.7, noise=0.05)
        k = C(1.3) * RBF(0.7) + WhiteKernel(0.05)
    elif kind == "dot":
        p = gp.default_params(cfg, amplitude=1.3, sigma0=0.8, noise=0.05)
        k = C(1.3) * DotProduct(0.8) ** 2 + WhiteKernel(0.05)
    else:  # product of RBFs == one RBF with per-column lengthscales
        p = gp.default_params(cfg, amplitude=1.3, lengthscale=0.7, noise=0.05)
        p = p._replace(log_time_lengthscale=jnp.log(2.5))
        k = C(1.3) * RBF([0.7] * (d - 1) + [2.5]) + WhiteKernel(0.05)
    return cfg, p, k


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def test_kernel_formulas(x64):
    cfg_r, p_r, _ = _models("rbf")
    cfg_d, p_d, _ = _models("dot")
    cfg_s, p_s, _ = _models("spatiotemporal", d=3)
    x1, x2 = jnp.array([0.3, -1.2, 0.5]), jnp.array([1.1, 0.4, -0.7])
    r2 = np.sum((np.asarray(x1) - np.asarray(x2)) ** 2)
    # eq. (25)
    np.testing.assert_allclose(
        gp.kernel(cfg_r, p_r, x1, x2), 1.3 * np.exp(-0.5 * r2 / 0.49), rtol=1e-12
    )
    # eqs. (26)-(27), D = 2
    dot = float(np.dot(x1, x2))
    np.testing.assert_allclose(
        gp.kernel(cfg_d, p_d, x1, x2), 1.3 * (0.64 + dot) ** 2, rtol=1e-12
    )
    cfg_d3 = gp.GPConfig(kind="dot", exponent=3)
    np.testing.assert_allclose(
        gp.kernel(cfg_d3, p_d, x1, x2), 1.3 * (0.64 + dot) ** 3, rtol=1e-12
    )
    # spatiotemporal: last column is time
    rs2 = np.sum((np.asarray(x1[:2]) - np.asarray(x2[:2])) ** 2) / 0.49
    rt2 = float(x1[2] - x2[2]) ** 2 / 2.5**2
    np.testing.assert_allclose(
        gp.kernel(cfg_s, p_s, x1, x2), 1.3 * np.exp(-0.5 * (rs2 + rt2)), rtol=1e-12
    )


@pytest.mark.parametrize("kind", ["rbf", "dot", "spatiotemporal"])
def test_gram_matches_sklearn(x64, kind):
    d = 2 if kind == "spatiotemporal" else 1
    X, _ = _data(d=d)
    cfg, p, k = _models(kind, d)
    K = gp.gram(cfg, p, jnp.asarray(X), jnp.asarray(X[:5]))
    assert K.shape == (12, 5)
    assert _rel(K, k.k1(X, X[:5])) < RTOL  # k1: the kernel without WhiteKernel


@pytest.mark.parametrize("kind", ["rbf", "dot", "spatiotemporal"])
def test_posterior_and_evidence_match_sklearn(x64, kind):
    d = 2 if kind == "spatiotemporal" else 1
    X, Y = _data(d=d)
    Xs = np.random.default_rng(5).uniform(-3.0, 3.0, (9, d))
    cfg, p, k = _models(kind, d)
    ref = GaussianProcessRegressor(k, alpha=ALPHA, optimizer=None).fit(X, Y)
    m_ref, s_ref = ref.predict(Xs, return_std=True)  # s_ref: (9, 2), columns equal

    mask = jnp.ones(12, bool)
    post = gp.posterior(cfg, p, jnp.asarray(X), jnp.asarray(Y), mask)
    mean, var_n = gp.predict_batch(cfg, post, jnp.asarray(Xs), include_noise=True)
    _, var_f = gp.predict_batch(cfg, post, jnp.asarray(Xs))
    assert mean.shape == (9, 2) and var_n.shape == (9,)
    assert _rel(mean, m_ref) < RTOL
    # scikit-learn's std includes the WhiteKernel term; the latent one does not.
    assert _rel(np.sqrt(var_n), s_ref[:, 0]) < RTOL
    assert _rel(var_f, s_ref[:, 0] ** 2 - 0.05) < RTOL
    lml = gp.log_marginal_likelihood(cfg, p, jnp.asarray(X), jnp.asarray(Y), mask)
    assert _rel(lml, ref.log_marginal_likelihood_value_) < RTOL


@pytest.mark.parametrize("kind", ["rbf", "dot"])
def test_padding_rows_change_nothing(x64, kind):
    X, Y = _data(seed=3)
    Xs = np.linspace(-3.0, 3.0, 7)[:, None]
    cfg, p, k = _models(kind)
    ref = GaussianProcessRegressor(k, alpha=ALPHA, optimizer=None).fit(X, Y)
    m_ref, s_ref = ref.predict(Xs, return_std=True)

    # 12 real rows scattered among 20 slots; the padding holds garbage and NaN.
    rng = np.random.default_rng(4)
    idx = np.sort(rng.choice(20, 12, replace=False))
    Xp = rng.normal(size=(20, 1)) * 100.0
    Yp = rng.normal(size=(20, 2)) * 100.0
    Xp[np.setdiff1d(np.arange(20), idx)[0]] = np.nan
    Yp[np.setdiff1d(np.arange(20), idx)[1]] = np.nan
    Xp[idx], Yp[idx] = X, Y
    mask = np.zeros(20, bool)
    mask[idx] = True

    args = jnp.asarray(Xp), jnp.asarray(Yp), jnp.asarray(mask)
    post = gp.posterior(cfg, p, *args)
    mean, var = gp.predict_batch(cfg, post, jnp.asarray(Xs), include_noise=True)
    assert _rel(mean, m_ref) < RTOL
    assert _rel(np.sqrt(var), s_ref[:, 0]) < RTOL
    lml = gp.log_marginal_likelihood(cfg, p, *args)
    assert _rel(lml, ref.log_marginal_likelihood_value_) < RTOL
    g = jax.grad(gp.log_marginal_likelihood, argnums=1)(cfg, p, *args)
    assert all(np.all(np.isfinite(x)) for x in g)


def test_center_y_matches_sklearn_on_centred_targets(x64):
    X, Y = _data(seed=6)
    Y = Y + np.array([5.0, -3.0])
    Xs = np.linspace(-4.0, 4.0, 9)[:, None]
    cfg, p, k = _models("rbf")
    cfg = gp.GPConfig(kind="rbf", jitter=ALPHA, center_y=True)
    mu = Y.mean(0)
    ref = GaussianProcessRegressor(k, alpha=ALPHA, optimizer=None).fit(X, Y - mu)
    mask = jnp.ones(12, bool)
    post = gp.posterior(cfg, p, jnp.asarray(X), jnp.asarray(Y), mask)
    mean, _ = gp.predict_batch(cfg, post, jnp.asarray(Xs))
    assert _rel(mean, ref.predict(Xs) + mu) < RTOL
    lml = gp.log_marginal_likelihood(cfg, p, jnp.asarray(X), jnp.asarray(Y), mask)
    assert _rel(lml, ref.log_marginal_likelihood_value_) < RTOL


def test_scale_y_matches_sklearns_normalize_y_with_padding(x64):
    """scale_y is scikit-learn's normalize_y: mean, std (noise included) and
    evidence agree, and padded rows do not enter the mean or the std."""
    X, Y = _data(seed=7)
    y = 40.0 * Y[:, :1] - 300.0  # a reward-like scale
    Xs = np.linspace(-4.0, 4.0, 9)[:, None]
    _, p, k = _models("rbf")
    cfg = gp.GPConfig(kind="rbf", jitter=ALPHA, center_y=True, scale_y=True)
    ref = GaussianProcessRegressor(
        k, alpha=ALPHA, optimizer=None, normalize_y=True
    ).fit(X, y[:, 0])
    m_ref, s_ref = ref.predict(Xs, return_std=True)
    Xp = np.concatenate([X, np.full((3, 1), np.nan)])
    yp = np.concatenate([y, np.full((3, 1), 1e6)])
    mask = jnp.arange(15) < 12
    args = jnp.asarray(Xp), jnp.asarray(yp), mask
    post = gp.posterior(cfg, p, *args)
    mean, var = gp.predict_batch(cfg, post, jnp.asarray(Xs), include_noise=True)
    assert _rel(mean[:, 0], m_ref) < RTOL
    assert _rel(np.sqrt(var), s_ref) < RTOL
    lml = gp.log_marginal_likelihood(cfg, p, *args)
    assert _rel(lml, ref.log_marginal_likelihood_value_) < RTOL
    with pytest.raises(ValueError, match="center_y"):
        gp.GPConfig(scale_y=True)
    with pytest.raises(ValueError, match="one target column"):
        gp.posterior(cfg, p, jnp.asarray(X), jnp.asarray(Y), jnp.ones(12, bool))


@pytest.mark.parametrize("kind", ["rbf", "dot"])
def test_one_centred_sample_is_predicted_everywhere(kind):
    cfg = gp.GPConfig(kind=kind, center_y=True)
    X = jnp.zeros((4, 1)).at[2, 0].set(0.4)
    Y = jnp.zeros((4, 3)).at[2].set(jnp.array([1.5, -2.0, 7.0]))
    mask = jnp.array([False, False, True, False])
    post = gp.posterior(cfg, gp.default_params(cfg), X, Y, mask)
    mean, _ = gp.predict_batch(cfg, post, jnp.linspace(-3.0, 3.0, 11)[:, None])
    np.testing.assert_allclose(mean, np.tile([1.5, -2.0, 7.0], (11, 1)), rtol=1e-6)


@pytest.mark.parametrize("kind", ["rbf", "dot"])
def test_fit_reaches_sklearn_optimised_evidence(x64, kind):
    X, Y = _data(seed=1, quad=True)
    cfg = gp.GPConfig(kind=kind, jitter=ALPHA)
    base = C(1.0) * (RBF(1.0) if kind == "rbf" else DotProduct(1.0) ** 2)
    ref = GaussianProcessRegressor(
        base + WhiteKernel(0.1), alpha=ALPHA, n_restarts_optimizer=3, random_state=0
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref.fit(X, Y)
    init = gp.default_params(cfg, noise=0.1)
    mask = jnp.ones(12, bool)
    args = jnp.asarray(X), jnp.asarray(Y), mask
    ours = gp.fit(jax.random.key(0), cfg, *args, init=init)
    lml = float(gp.log_marginal_likelihood(cfg, ours, *args))
    lml_ref = ref.log_marginal_likelihood_value_
    assert lml >= lml_ref - 1e-6 * abs(lml_ref)
    # and it moved: the start was worse
    assert lml > float(gp.log_marginal_likelihood(cfg, init, *args)) + 1.0


def test_fit_keeps_fixed_fields_and_bounds():
    X, Y = _data(seed=2)
    cfg = gp.GPConfig(
        kind="rbf", fixed=("log_noise",), lengthscale_bounds=(-0.5, 0.1), n_steps=60
    )
    init = gp.default_params(cfg, noise=0.3)
    p = gp.fit(
        jax.random.key(1), cfg, jnp.asarray(X), jnp.asarray(Y), jnp.ones(12, bool), init
    )
    assert float(p.log_noise) == pytest.approx(np.log(0.3), rel=1e-6)
    assert -0.5 - 1e-6 <= float(p.log_lengthscale) <= 0.1 + 1e-6
    assert float(p.log_sigma0) == 0.0  # unused by rbf: untouched
    assert float(p.log_amplitude) != 0.0


def test_64_fits_in_one_jitted_vmapped_call_compile_once():
    cfg = gp.GPConfig(kind="rbf", n_steps=40, n_restarts=2)
    traces = []

    def one(key, X, Y, mask):
        traces.append(1)  # runs only while tracing
        return gp.fit(key, cfg, X, Y, mask)

    batched = jax.jit(jax.vmap(one))

    def problems(seed):
        r = np.random.default_rng(seed)
        X = r.uniform(-2.0, 2.0, (64, 8, 1)).astype(np.float32)
        Y = (np.sin(3.0 * X) + 0.1 * r.normal(size=X.shape)).astype(np.float32)
        mask = r.uniform(size=(64, 8)) < 0.8
        keys = jax.random.split(jax.random.key(seed), 64)
        return keys, jnp.asarray(X), jnp.asarray(Y), jnp.asarray(mask)

    a = problems(0)
    pa = batched(*a)
    pb = batched(*problems(1))
    assert len(traces) == 1
    assert batched._cache_size() == 1
    assert pa.log_lengthscale.shape == (64,)
    assert not np.allclose(pa.log_lengthscale, pb.log_lengthscale)
    # The batched answer is the per-problem one (gp.fit is itself a jit wrapper,
    # so an eager call is the jitted call).
    i = 5
    single = gp.fit(a[0][i], cfg, a[1][i], a[2][i], a[3][i])
    for s, b in zip(single, pa, strict=True):
        np.testing.assert_allclose(s, b[i], rtol=1e-4, atol=1e-5)


def test_predict_eager_jit_vmap_agree():
    X, Y = _data(seed=7, d=2)
    cfg = gp.GPConfig(kind="spatiotemporal", center_y=True)
    p = gp.default_params(cfg, noise=0.05)
    args = jnp.asarray(X, jnp.float32), jnp.asarray(Y, jnp.float32)
    mask = jnp.arange(12) < 10
    post = gp.posterior(cfg, p, *args, mask)
    post_j = jax.jit(gp.posterior, static_argnums=0)(cfg, p, *args, mask)
    xs = jnp.asarray(np.random.default_rng(0).uniform(-2, 2, (5, 2)), jnp.float32)
    m_v, v_v = jax.vmap(gp.predict, in_axes=(None, None, 0))(cfg, post_j, xs)
    pj = jax.jit(gp.predict, static_argnums=0)
    for i in range(5):
        m_e, v_e = gp.predict(cfg, post, xs[i])
        m_j, v_j = pj(cfg, post, xs[i])
        np.testing.assert_allclose(m_e, m_v[i], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(m_j, m_v[i], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(v_e, v_v[i], rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(v_j, v_v[i], rtol=1e-4, atol=1e-6)


def test_bad_inputs_raise():
    cfg = gp.GPConfig()
    p = gp.default_params(cfg)
    X, Y, m = jnp.zeros((4, 1)), jnp.zeros((4, 2)), jnp.ones(4, bool)
    with pytest.raises(ValueError, match="Y must have shape"):
        gp.posterior(cfg, p, X, Y[:3], m)
    with pytest.raises(ValueError, match="mask must have shape"):
        gp.log_marginal_likelihood(cfg, p, X, Y, m[:3])
    with pytest.raises(ValueError, match="X must have shape"):
        gp.posterior(cfg, p, X[:, 0], Y, m)
    post = gp.posterior(cfg, p, X, Y, m)
    with pytest.raises(ValueError, match="x must have shape"):
        gp.predict(cfg, post, jnp.zeros(2))
    with pytest.raises(ValueError, match="kind must be"):
        gp.GPConfig(kind="matern")
    with pytest.raises(ValueError, match="fixed must name"):
        gp.GPConfig(fixed=("noise",))
    with pytest.raises(ValueError, match="spatiotemporal inputs"):
        gp.posterior(gp.GPConfig(kind="spatiotemporal"), p, X, Y, m)


def test_x64_does_not_leak():
    assert jnp.ones(1).dtype == jnp.float32


def test_cholesky_loop_matches_lapack_batched_and_differentiated(x64):
    """The CPU Cholesky (a loop of XLA ops, no LAPACK kernel) is LAPACK's."""
    from aicsm_jax._linalg import cholesky_loop as _cholesky_loop
    from aicsm_jax._linalg import spd_solve

    rng = np.random.default_rng(0)
    b = rng.normal(size=(5, 12, 12))
    a = jnp.asarray(b @ np.swapaxes(b, 1, 2) + 12 * np.eye(12), jnp.float64)
    got = jax.jit(jax.vmap(_cholesky_loop))(a)
    np.testing.assert_allclose(
        got, np.linalg.cholesky(np.asarray(a)), rtol=1e-12, atol=1e-12
    )
    assert np.all(np.triu(np.asarray(got), 1) == 0)

    # gradients through a symmetric parameterisation (as the GP's evidence is
    # differentiated) agree with LAPACK's
    sym = jnp.asarray(b[1] + b[1].T, jnp.float64)

    def logdet(f, t):
        return 2 * jnp.sum(jnp.log(jnp.diagonal(f(a[0] + t * sym))))

    g1 = jax.grad(lambda t: logdet(_cholesky_loop, t))(0.1)
    g2 = jax.grad(lambda t: logdet(jnp.linalg.cholesky, t))(0.1)
    np.testing.assert_allclose(g1, g2, rtol=1e-9)
    # not positive definite: NaN, never a silent wrong factor
    assert np.isnan(np.asarray(_cholesky_loop(-a[0]))).any()
    x = jax.vmap(spd_solve)(a, jnp.ones((5, 12)))
    np.testing.assert_allclose(np.einsum("bij,bj->bi", a, x), 1.0, rtol=1e-10)


# ------------------------------------------------------ inputs in two dimensions


@pytest.mark.parametrize("kind", ["rbf", "dot"])
def test_two_dimensional_inputs_match_sklearn(x64, kind):
    """Posterior mean, std and evidence with (M, 2) inputs, as a 2-D task
    parameter gives the reward GP and the CSM."""
    X, Y = _data(seed=11, n=15, d=2)
    Xs = np.random.default_rng(12).uniform(-3.0, 3.0, (10, 2))
    cfg, p, k = _models(kind, d=2)
    ref = GaussianProcessRegressor(k, alpha=ALPHA, optimizer=None).fit(X, Y)
    m_ref, s_ref = ref.predict(Xs, return_std=True)
    mask = jnp.ones(15, bool)
    post = gp.posterior(cfg, p, jnp.asarray(X), jnp.asarray(Y), mask)
    mean, var_n = gp.predict_batch(cfg, post, jnp.asarray(Xs), include_noise=True)
    assert mean.shape == (10, 2)
    assert _rel(mean, m_ref) < RTOL
    assert _rel(np.sqrt(var_n), s_ref[:, 0]) < RTOL
    lml = gp.log_marginal_likelihood(cfg, p, jnp.asarray(X), jnp.asarray(Y), mask)
    assert _rel(lml, ref.log_marginal_likelihood_value_) < RTOL


def test_two_dimensional_reward_gp_fit_reaches_sklearn(x64):
    """The learners' reward GP (normalised targets) on a 5 x 5 grid of scaled
    task parameters: our evidence fit reaches scikit-learn's optimum (to 0.01
    nats), and the
    fitted mean agrees with scikit-learn's at that optimum."""
    g = np.linspace(-1.0, 1.0, 5)
    X = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    rng = np.random.default_rng(4)
    y = -3.0 * (X[:, 0] - 0.2) ** 2 - X[:, 1] ** 2 + 0.05 * rng.normal(size=25)
    ref = GaussianProcessRegressor(
        C(1.0) * RBF(1.0) + WhiteKernel(0.01),
        alpha=ALPHA,
        normalize_y=True,
        n_restarts_optimizer=3,
        random_state=0,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref.fit(X, y)
    cfg = gp.GPConfig(kind="rbf", jitter=ALPHA, center_y=True, scale_y=True)
    args = jnp.asarray(X), jnp.asarray(y[:, None]), jnp.ones(25, bool)
    ours = gp.fit(jax.random.key(0), cfg, *args)
    lml = float(gp.log_marginal_likelihood(cfg, ours, *args))
    lml_ref = ref.log_marginal_likelihood_value_
    assert lml >= lml_ref - 0.01  # nats; Adam ends within 1e-3 of L-BFGS-B here
    # at scikit-learn's optimum the two posteriors are the same function
    th = np.exp(ref.kernel_.theta)  # amplitude, lengthscale, noise
    p = gp.default_params(cfg, amplitude=th[0], lengthscale=th[1], noise=th[2])
    post = gp.posterior(cfg, p, *args)
    Xs = np.random.default_rng(6).uniform(-1.0, 1.0, (8, 2))
    mean, _ = gp.predict_batch(cfg, post, jnp.asarray(Xs))
    assert _rel(mean[:, 0], ref.predict(Xs)) < RTOL


# An eq. (44) reward vector of a ball-in-a-cup study (the selection_all
# ablation of the seed-3000 run, seed index 26, update 22) on its 15-point
# task grid. scikit-learn's evidence optimum (normalize_y) has the noise at its
# bound, 1e-5, behind a dip at a noise of about 3e-3 from a second mode near
# 0.013, where every restart spread e^+-2 around the learners' noise of 0.1
# ends: 0.16 nats short (docs/design.md, reward GP, third pass).
_BOUND_NOISE_Y = np.array(
    [-6.66603374, -6.89019156, -7.44592381, -4.92136145, -1.85851657,
     -0.47169989, -0.37530836, -1.52850425, -2.69430923, -3.84702373,
     -4.89410734, -5.58352804, -5.77314758, -5.34237766, -4.42338181]
)  # fmt: skip
# The learners' reward GP, as the default learner fits it.
_REWARD_GP = reward_gp_config(LearnerConfig())


def test_low_noise_restarts_reach_an_optimum_at_the_noise_bound():
    """In float32, as the learners fit: the ordinary restarts miss the optimum
    of ``_BOUND_NOISE_Y`` by more than 0.1 nats; four low-noise restarts reach
    it within 0.1 nats, with the noise near its bound."""
    x = np.linspace(-1.0, 1.0, 15)[:, None]
    ref = GaussianProcessRegressor(
        C(1.0, (1e-5, 1e5)) * RBF(1.0, (1e-5, 1e5)) + WhiteKernel(1e-2, (1e-5, 1e5)),
        alpha=_REWARD_GP.jitter,
        normalize_y=True,
        n_restarts_optimizer=20,
        random_state=0,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref.fit(x, _BOUND_NOISE_Y)
    opt = ref.log_marginal_likelihood_value_
    args = (
        jnp.asarray(x, jnp.float32),
        jnp.asarray(_BOUND_NOISE_Y[:, None], jnp.float32),
        jnp.ones(15, bool),
    )
    key = jax.random.PRNGKey(0)
    low = dataclasses.replace(_REWARD_GP, low_noise_restarts=4)
    plain = gp.fit(key, _REWARD_GP, *args)
    found = gp.fit(key, low, *args)
    assert float(gp.log_marginal_likelihood(_REWARD_GP, plain, *args)) < opt - 0.1
    assert float(gp.log_marginal_likelihood(low, found, *args)) > opt - 0.1
    assert float(jnp.exp(found.log_noise)) < 1e-3


def test_low_noise_restarts_keep_a_fit_that_was_right_bit_for_bit():
    """Where the ordinary restarts already reach the optimum, the low-noise
    ones gain less than ``low_noise_gain`` and the fit returns the very same
    parameters (so the learners' histories do not move there)."""
    X, Y = _data(seed=3, n=15, k=1)
    args = jnp.asarray(X, jnp.float32), jnp.asarray(Y, jnp.float32), jnp.ones(15, bool)
    low = dataclasses.replace(_REWARD_GP, low_noise_restarts=4)
    for k in range(3):
        key = jax.random.PRNGKey(k)
        a, b = gp.fit(key, _REWARD_GP, *args), gp.fit(key, low, *args)
        for f, u, v in zip(gp.GPParams._fields, a, b, strict=True):
            assert np.asarray(u).tobytes() == np.asarray(v).tobytes(), f
