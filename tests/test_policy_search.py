"""The policy-search interface: PoWER through it is PoWER, the evolution
strategies converge, transforms, and the learner and power curves with an ES."""

import dataclasses
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import policy_search as ps
from aicsm_jax import power, power_curves
from aicsm_jax.learners import Learner, LearnerConfig, make_run
from aicsm_jax.tasks import make_task


def _es(name, p=3, n=4, **kw):
    return ps.config(name, power.PowerConfig(n_params=p, n_rollouts=n), **kw)


def test_power_through_the_interface_is_power_bit_for_bit():
    cfg = power.PowerConfig(n_params=3, n_rollouts=4, n_best=5, memory=7)
    assert ps.config("power", cfg) is cfg
    rng = np.random.default_rng(0)
    theta0 = rng.normal(size=3).astype(np.float32)
    sigma0 = np.array([0.5, 0.2, 1.0], np.float32)
    a, b = power.init(cfg, theta0, sigma0), ps.init(cfg, theta0, sigma0)
    upd = jax.jit(ps.update)
    for k in range(4):
        key = jax.random.PRNGKey(k)
        th_a, th_b = power.sample(key, cfg, a), ps.sample(key, cfg, b)
        np.testing.assert_array_equal(th_a, th_b)
        r = jnp.asarray(rng.uniform(size=4), jnp.float32)
        a = power.update(cfg, a, th_a, r)
        b = ps.update(cfg, b, th_b, r) if k % 2 else upd(cfg, b, th_b, r)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(ps.mean(b), a.theta)


def _run_quadratic(name, key, n_iters=100):
    """The ES on R = exp(-|theta - theta*|^2 / (2 s^2)), 40-D, under lax.scan
    (the problem of test_power.py::test_converges_on_known_optimum)."""
    p, s = 40, 2.0
    theta_star = jax.random.normal(jax.random.key(1), (p,))
    cfg = _es(name, p=p, n=10)

    def reward(thetas):
        return jnp.exp(-jnp.sum((thetas - theta_star) ** 2, -1) / (2 * s**2))

    def body(state, k):
        thetas = ps.sample(k, cfg, state)
        r = reward(thetas)
        state = ps.update(cfg, state, thetas, r)
        return state, (r, jnp.linalg.norm(ps.mean(state) - theta_star))

    state = ps.init(cfg, jnp.zeros(p), 0.4)
    keys = jax.random.split(key, n_iters)
    final, (r, dist) = jax.jit(lambda st, ks: jax.lax.scan(body, st, ks))(state, keys)
    d0 = float(jnp.linalg.norm(theta_star))
    return final, r, dist, d0, float(reward(ps.mean(final)))


@pytest.mark.parametrize("name", ps.ES_NAMES)
def test_es_converges_on_known_optimum(name):
    final, r, dist, d0, r_mean = _run_quadratic(name, jax.random.key(0))
    assert d0 > 6.0  # starts far: initial reward exp(-d0^2 / 8) < 0.01
    assert float(r[0].mean()) < 0.01
    assert float(dist[-1]) < d0 / 10, (name, d0, dist[-1])
    assert r_mean > 0.9, (name, r_mean)
    assert int(final.es.generation_counter) == 100


@pytest.mark.parametrize("name", ps.ES_NAMES)
def test_es_starts_at_theta0_with_sigma0(name):
    theta0 = np.array([1.0, -2.0, 0.5], np.float32)
    sigma0 = np.array([0.1, 1.0, 3.0], np.float32)
    cfg = _es(name, p=3, n=4000)
    st = ps.init(cfg, theta0, sigma0)
    np.testing.assert_allclose(ps.mean(st), theta0, atol=1e-6)
    thetas = np.asarray(ps.sample(jax.random.PRNGKey(0), cfg, st))
    assert thetas.shape == (4000, 3)
    assert np.all(np.abs(thetas.mean(0) - theta0) < 4 * sigma0 / np.sqrt(4000))
    np.testing.assert_allclose(thetas.std(0), sigma0, rtol=0.05)
    # a scalar sigma0 is every parameter's
    st1 = ps.init(cfg, theta0, 0.3)
    np.testing.assert_allclose(st1.scale, [0.3] * 3)


@pytest.mark.parametrize("name", ps.ES_NAMES)
def test_es_jit_and_vmap_match_eager(name):
    cfg = _es(name, p=3, n=4)
    theta0s = jnp.asarray(np.random.default_rng(1).normal(size=(2, 3)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(2), 2)
    states = jax.vmap(lambda th: ps.init(cfg, th, 0.5))(theta0s)
    thetas = jax.vmap(lambda k, s: ps.sample(k, cfg, s))(keys, states)
    rewards = jnp.exp(-jnp.sum(thetas**2, -1))
    batched = jax.vmap(ps.update, in_axes=(None, 0, 0, 0))(cfg, states, thetas, rewards)
    # a function of its own: jit's cache is per function, which other tests share
    jitted = jax.jit(lambda c, s, t, r: ps.update(c, s, t, r))
    for b in range(2):
        one = ps.init(cfg, theta0s[b], 0.5)
        th = ps.sample(keys[b], cfg, one)
        np.testing.assert_allclose(th, thetas[b], rtol=1e-6, atol=1e-6)
        eager = ps.update(cfg, one, th, rewards[b])
        jit_b = jitted(cfg, one, th, rewards[b])
        np.testing.assert_allclose(ps.mean(jit_b), ps.mean(eager), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            ps.mean(batched)[b], ps.mean(eager), rtol=1e-5, atol=1e-6
        )
        assert not np.allclose(ps.mean(eager), theta0s[b])  # it moved
    assert jitted._cache_size() == 1  # no recompilation across calls


def test_es_reward_checks_and_sanitising():
    cfg = _es("sep_cma_es", p=3, n=4)
    st = ps.init(cfg, jnp.zeros(3), 1.0)
    thetas = ps.sample(jax.random.PRNGKey(0), cfg, st)
    with pytest.raises(ValueError, match="finite"):
        ps.update(cfg, st, thetas, jnp.array([0.5, jnp.nan, 0.2, 0.3]))
    with pytest.raises(ValueError, match="shape"):
        ps.update(cfg, st, thetas[:3], jnp.ones(3))
    # traced: a NaN ranks last, as a zero reward would (ranks only)
    jitted = jax.jit(ps.update)
    bad = jitted(cfg, st, thetas, jnp.array([0.5, jnp.nan, 0.2, 0.3]))
    zero = jitted(cfg, st, thetas, jnp.array([0.5, 0.0, 0.2, 0.3]))
    np.testing.assert_allclose(ps.mean(bad), ps.mean(zero), rtol=1e-6)
    with pytest.raises(ValueError, match="sigma0"):
        ps.init(cfg, jnp.zeros(3), 0.0)
    with pytest.raises(ValueError, match="theta0"):
        ps.init(cfg, jnp.zeros(4), 1.0)


def test_bad_names_give_clear_errors():
    with pytest.raises(ValueError, match="policy_search must be one of"):
        LearnerConfig(policy_search="cmaes").validate()
    with pytest.raises(ValueError, match="policy_search must be one of"):
        Learner(make_task("toy"), LearnerConfig(policy_search="cmaes"))
    with pytest.raises(ValueError, match="policy_search must be one of"):
        ps.config("nope", power.PowerConfig(n_params=3))
    with pytest.raises(ValueError, match="even"):
        LearnerConfig(policy_search="pgpe", n_rollouts=5).validate()
    # the names the CLI offers are the interface's
    import typing

    hints = typing.get_type_hints(LearnerConfig)
    assert typing.get_args(hints["policy_search"]) == ps.NAMES


def test_missing_evosax_names_the_extra(monkeypatch):
    ps._algorithm.cache_clear()
    monkeypatch.setitem(sys.modules, "evosax.algorithms", None)
    try:
        with pytest.raises(ImportError, match=r"needs evosax.*aicsm-jax\[es\]"):
            _es("sep_cma_es")
        pc = power.PowerConfig(n_params=3)
        assert ps.config("power", pc) is pc  # PoWER needs nothing of it
    finally:
        ps._algorithm.cache_clear()


TOY = make_task("toy", n_params=6, tau_values=np.arange(29.0, 44.0, 2.0), tau0=35.0)
SMALL = LearnerConfig(
    n_updates=10, n_init_updates=4, n_rollouts=8, n_best=8, gp_steps=30, gp_restarts=1
)


@pytest.mark.parametrize("name", ["sep_cma_es", "pgpe"])
def test_learner_with_es_runs_deterministic_and_improves(name):
    cfg = SMALL.replace(learner="random", policy_search=name)
    run = jax.jit(make_run(TOY, cfg))
    a = run(jax.random.PRNGKey(0))
    b = run(jax.random.PRNGKey(0))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = run(jax.random.PRNGKey(1))
    assert not np.array_equal(np.asarray(a.sp_exp), np.asarray(c.sp_exp))
    sp = np.asarray(a.sp_exp)
    assert np.all(np.isfinite(sp))
    assert sp[-1] > sp[0], (name, sp)
    if name == "sep_cma_es":  # not PoWER's run (checked once: a compile each)
        cfg_p = SMALL.replace(learner="random")
        p = jax.jit(make_run(TOY, cfg_p))(jax.random.PRNGKey(0))
        assert not np.allclose(np.asarray(p.sp_exp), sp)


def test_active_learner_with_es():
    cfg = SMALL.replace(learner="active", policy_search="cma_es", n_updates=8)
    h = jax.jit(make_run(TOY, cfg))(jax.random.PRNGKey(0))
    sp = np.asarray(h.sp_exp)
    assert np.all(np.isfinite(sp)) and sp[-1] > sp[0], sp
    assert np.any(np.asarray(h.eisp[cfg.n_init_updates]) != 0)


def test_power_curves_take_an_es():
    cfg = power_curves.config(TOY, 8, 8, 8, search="sep_cma_es")
    assert isinstance(cfg, ps.ESConfig) and cfg.n_rollouts == 8
    assert isinstance(power_curves.config(TOY, 8, 8, 8), power.PowerConfig)
    run = power_curves.make_power_curves(TOY, cfg)
    keys = power_curves.fold_in_keys(jax.random.split(jax.random.PRNGKey(0), 2), 8)
    cur = run(keys, jnp.asarray([31.0, 39.0]))
    assert cur.theta.shape == (9, 2, TOY.n_params)
    r = np.asarray(cur.reward_exp)
    assert np.all(r[-1] > r[0]), r


def test_ablation_variants_pair_each_es_with_its_power_counterpart():
    from aicsm_jax.experiments import ablation

    o = ablation.PRESETS["small"]
    for es in ps.ES_NAMES:
        assert ablation.counterpart(f"search={es}") == ablation.BASELINE
        assert ablation.counterpart(f"random+search={es}") == "random"
    assert ablation.counterpart("delta=1") is None
    o = dataclasses.replace(o, variants=("random+search=pgpe", "search=pgpe"))
    assert ablation.variants(o) == [
        "baseline",
        "random",
        "random+search=pgpe",
        "search=pgpe",
    ]
    assert len(ablation.plan(TOY, o)) == 4 * 3


def test_ablation_runs_power_vs_es_at_toy_size(tmp_path):
    from aicsm_jax.experiments import command as xcli
    from aicsm_jax.study import load_config

    argv = ["ablation", "--task", "toy", "--scale", "small", "--seeds", "2"]
    argv += ["--variants", "random+search=sep_cma_es", "--out", str(tmp_path)]
    args = xcli.build_parser().parse_args(argv)
    args.argv, args.no_compile_cache = argv, True
    assert xcli.main(args) == 0
    out = tmp_path / "ablation" / "toy"
    res = json.loads((out / "result.json").read_text())
    rows = res["numbers"]["variants"]
    assert list(rows) == ["baseline", "random", "random+search=sep_cma_es"]
    es = rows["random+search=sep_cma_es"]
    assert es["vs_power"]["variant"] == "random"
    assert 0 <= es["vs_power"]["permutation_final_sp"]["p"] <= 1
    assert "vs_power" not in rows["random"]
    learner = load_config(out / "random+search_sep_cma_es")["spec"]["learner"]
    assert learner["policy_search"] == "sep_cma_es"
    assert learner["learner"] == "random"
    # PoWER is the field's old value: a spec at it is written without the field
    # (spec.ADDED_FIELDS), and reads back as PoWER.
    from aicsm_jax.spec import StudySpec

    spec = load_config(out / "random")["spec"]
    assert "policy_search" not in spec["learner"]
    assert StudySpec.from_json(spec).learner.policy_search == "power"
    # the ES's study is not PoWER's
    assert es["final_sp_mean"] != rows["random"]["final_sp_mean"]
