"""Contextual skill model: GPDMP vs RBF, region selection, database, transforms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import csm, gp

LOW, HIGH = 29.0, 43.0  # ball-in-a-cup string length, cm
GRID = np.linspace(LOW, HIGH, 57)


def truth(t):
    """(..., 4) exactly quadratic policy parameters of tau (cm)."""
    t = np.asarray(t, float)
    return np.stack(
        [
            0.02 * (t - 35) ** 2 - 0.5 * (t - 35) + 3,
            -0.05 * t**2 + 3 * t,
            0.1 * (t - 40) ** 2,
            0 * t + 7,
        ],
        -1,
    )


def make(taus, thetas=None, **kw):
    kw.setdefault("capacity", 8)
    cfg = csm.CSMConfig(tau_low=LOW, tau_high=HIGH, **kw)
    db = csm.empty_database(cfg, 4)
    thetas = truth(taus) if thetas is None else thetas
    for t, th in zip(taus, thetas, strict=True):
        db = csm.add(db, jnp.array([t]), th, cfg)
    return cfg, db


def rel_err(pred, ref):
    """(n, P) error relative to each output's range over the grid (at least 1)."""
    return np.abs(np.asarray(pred) - ref) / np.maximum(np.ptp(truth(GRID), axis=0), 1.0)


def test_gpdmp_reproduces_a_quadratic_from_three_samples_rbf_does_not():
    # Section 5.1.1: 3 policies at {30, 35, 41} cm.
    ref = truth(GRID)
    errs = {}
    for kernel in ("gpdmp", "rbf"):
        cfg, db = make([30.0, 35.0, 41.0], kernel=kernel)
        model = csm.fit(jax.random.key(0), cfg, db)
        errs[kernel] = rel_err(csm.predict_batch(cfg, model, GRID), ref)
    assert errs["gpdmp"].max() < 1e-3  # everywhere, edges included
    edges = np.r_[errs["rbf"][:3], errs["rbf"][-3:]]
    assert edges.max() > 0.1  # RBF's edge effect (Figs. 12-13)


def test_gpdmp_with_all_samples_and_duplicates_stays_quadratic():
    # 7 samples (one tau twice) > 3 quadratic features: the noise ridge keeps it posed.
    taus = [30.0, 32.0, 35.0, 37.0, 39.0, 41.0, 35.0]
    cfg, db = make(taus, selection="all")
    model = csm.fit(jax.random.key(0), cfg, db)
    assert int(model.mask.sum()) == 7
    assert rel_err(csm.predict_batch(cfg, model, GRID), truth(GRID)).max() < 1e-3


def test_rbf_from_six_samples_beats_three():
    # Section 5.1.1: RBF from 6 policies is closer to the quadratic than from 3.
    e = {}
    for taus in ([30.0, 35.0, 41.0], [30.0, 32.0, 35.0, 37.0, 39.0, 41.0]):
        cfg, db = make(taus, kernel="rbf", selection="all")
        model = csm.fit(jax.random.key(0), cfg, db)
        e[len(taus)] = rel_err(csm.predict_batch(cfg, model, GRID), truth(GRID)).mean()
    assert e[6] < 0.5 * e[3]


def test_regions_pick_the_most_recent_sample_of_each_region():
    # Regions of [29, 43]: [29, 33.67), [33.67, 38.33), [38.33, 43].
    taus = [30.0, 31.0, 36.0, 42.0, 32.0, 37.0, 29.0, 33.0]
    cfg, db = make(taus, selection="regions")
    mask = np.asarray(csm.selection_mask(cfg, db))
    chosen = sorted(np.asarray(db.taus)[mask, 0].tolist())
    assert chosen == [33.0, 37.0, 42.0]
    cfg_all = csm.CSMConfig(tau_low=LOW, tau_high=HIGH, selection="all", capacity=8)
    assert np.asarray(csm.selection_mask(cfg_all, db)).sum() == 8
    # boundaries: tau_high is in the last region, an inner edge in the upper one
    edge = LOW + (HIGH - LOW) / 3
    assert int(csm.region_index(cfg, jnp.array([HIGH]))) == 2
    assert int(csm.region_index(cfg, jnp.array([LOW]))) == 0
    assert int(csm.region_index(cfg, jnp.array([edge + 1e-3]))) == 1
    # an empty region contributes nothing
    cfg, db = make([30.0, 31.0])
    assert (
        np.asarray(csm.selection_mask(cfg, db)).tolist() == [False, True] + [False] * 6
    )


def test_regions_are_a_grid_in_two_dimensions():
    cfg = csm.CSMConfig(
        tau_low=(0.0, 0.0), tau_high=(1.0, 1.0), n_regions=2, capacity=6
    )
    db = csm.empty_database(cfg, 2)
    pts = [(0.1, 0.1), (0.2, 0.2), (0.9, 0.1), (0.1, 0.9), (0.8, 0.8), (0.6, 0.7)]
    for i, p in enumerate(pts):
        db = csm.add(db, jnp.array(p), jnp.full(2, float(i)), cfg)
    mask = np.asarray(csm.selection_mask(cfg, db))
    # newest per cell: (0.2,0.2) in (0,0), (0.9,0.1), (0.1,0.9), (0.6,0.7) in (1,1)
    assert mask.tolist() == [False, True, True, True, False, True]
    model = csm.fit(jax.random.key(0), cfg, db)
    assert csm.predict(cfg, model, jnp.array([0.5, 0.5])).shape == (2,)


def test_full_database_overwrites_the_oldest():
    cfg = csm.CSMConfig(tau_low=LOW, tau_high=HIGH, capacity=3, selection="all")
    db = csm.empty_database(cfg, 4)
    for t in [30.0, 31.0, 32.0, 33.0, 34.0]:
        db = csm.add(db, t, truth(t))
    assert int(db.count) == 5
    assert sorted(np.asarray(db.stamp).tolist()) == [2, 3, 4]
    assert sorted(np.asarray(db.taus)[:, 0].tolist()) == [32.0, 33.0, 34.0]
    np.testing.assert_allclose(db.thetas, truth(np.asarray(db.taus)[:, 0]), rtol=1e-6)


@pytest.mark.parametrize("kernel", ["gpdmp", "rbf"])
def test_one_sample_predicts_that_sample_everywhere(kernel):
    theta = np.array([1.5, -20.0, 300.0, 0.25])
    cfg, db = make([36.0], thetas=[theta], kernel=kernel)
    model = csm.fit(jax.random.key(0), cfg, db)
    pred = csm.predict_batch(cfg, model, GRID)
    np.testing.assert_allclose(pred, np.tile(theta, (57, 1)), rtol=1e-5)


def test_empty_database_predicts_zeros_without_nan():
    cfg = csm.CSMConfig(tau_low=LOW, tau_high=HIGH, capacity=4)
    model = csm.fit(jax.random.key(0), cfg, csm.empty_database(cfg, 3))
    np.testing.assert_array_equal(csm.predict(cfg, model, 35.0), np.zeros(3))


@pytest.mark.parametrize("selection", ["regions", "all"])
def test_capacity_padding_does_not_change_the_answer(selection):
    taus = [30.0, 35.0, 41.0]
    cfg_s, db_s = make(taus, selection=selection, capacity=3)
    cfg_l = csm.CSMConfig(tau_low=LOW, tau_high=HIGH, selection=selection, capacity=12)
    db_l = csm.empty_database(cfg_l, 4)
    # garbage in the spare slots: written, then overwritten by nothing (masked out)
    db_l = db_l._replace(
        taus=db_l.taus.at[5:].set(1e4), thetas=db_l.thetas.at[5:].set(jnp.nan)
    )
    for t in taus:
        db_l = csm.add(db_l, t, truth(t), cfg_l)
    p_s = csm.predict_batch(cfg_s, csm.fit(jax.random.key(0), cfg_s, db_s), GRID)
    p_l = csm.predict_batch(cfg_l, csm.fit(jax.random.key(0), cfg_l, db_l), GRID)
    np.testing.assert_allclose(p_l, p_s, rtol=1e-5, atol=1e-5)


def test_fit_hyper_improves_the_evidence():
    rng = np.random.default_rng(0)
    taus = rng.uniform(LOW, HIGH, 8)
    thetas = truth(taus) + rng.normal(scale=0.5, size=(8, 4))
    gcfg = gp.GPConfig(kind="rbf", center_y=True, n_steps=80, n_restarts=2)
    kw = {"kernel": "rbf", "selection": "all", "gp": gcfg}
    cfg0, db = make(taus, thetas, **kw)
    cfg1 = csm.CSMConfig(tau_low=LOW, tau_high=HIGH, capacity=8, fit_hyper=True, **kw)
    args = csm.normalise(cfg0, db.taus), db.thetas, db.valid
    m0 = csm.fit(jax.random.key(0), cfg0, db)
    m1 = csm.fit(jax.random.key(0), cfg1, db)
    lml0 = gp.log_marginal_likelihood(gcfg, m0.params, *args)
    lml1 = gp.log_marginal_likelihood(gcfg, m1.params, *args)
    assert float(lml1) > float(lml0) + 1.0


def test_eager_jit_vmap_agree():
    cfg, db = make([30.0, 35.0, 41.0, 33.0])
    key = jax.random.key(0)
    taus = jnp.asarray(GRID[::8, None], jnp.float32)
    model = csm.fit(key, cfg, db)
    eager = np.stack([csm.predict(cfg, model, t) for t in taus])
    fit_j = jax.jit(csm.fit, static_argnums=1)
    pred_j = jax.jit(csm.predict, static_argnums=0)
    model_j = fit_j(key, cfg, db)
    jitted = np.stack([pred_j(cfg, model_j, t) for t in taus])
    vmapped = jax.vmap(csm.predict, in_axes=(None, None, 0))(cfg, model, taus)
    np.testing.assert_allclose(jitted, eager, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(vmapped, eager, rtol=1e-5, atol=1e-4)

    # a batch of databases (seeds), built and fitted under vmap
    def build(tau_seq):
        d = csm.empty_database(cfg, 4)
        for t in tau_seq:
            d = csm.add(d, t[None], jnp.asarray(truth_jnp(t)))
        return d

    seqs = jnp.array([[30.0, 35.0, 41.0], [31.0, 36.0, 42.0], [29.0, 40.0, 34.0]])
    dbs = jax.vmap(build)(seqs)
    models = jax.jit(jax.vmap(csm.fit, in_axes=(None, None, 0)), static_argnums=1)(
        key, cfg, dbs
    )
    out = jax.vmap(csm.predict, in_axes=(None, 0, None))(cfg, models, taus[3])
    for i in range(3):
        single = csm.fit(key, cfg, build(seqs[i]))
        np.testing.assert_allclose(
            out[i], csm.predict(cfg, single, taus[3]), rtol=1e-5, atol=1e-4
        )


def truth_jnp(t):
    return jnp.stack(
        [
            0.02 * (t - 35) ** 2 - 0.5 * (t - 35) + 3,
            -0.05 * t**2 + 3 * t,
            0.1 * (t - 40) ** 2,
            0 * t + 7,
        ]
    )


def test_front_doors_raise_clear_errors():
    cfg, db = make([30.0, 35.0])
    model = csm.fit(jax.random.key(0), cfg, db)
    with pytest.raises(ValueError, match=r"tau must lie in \[\[29.0\], \[43.0\]\]"):
        csm.predict(cfg, model, jnp.array([44.0]))
    with pytest.raises(ValueError, match="tau must lie in"):
        csm.predict_batch(cfg, model, jnp.array([30.0, 28.0]))
    with pytest.raises(ValueError, match="tau must lie in"):
        csm.add(db, jnp.array([50.0]), jnp.zeros(4), cfg)
    with pytest.raises(ValueError, match=r"tau must have shape \(1,\)"):
        csm.predict(cfg, model, jnp.array([30.0, 31.0]))
    with pytest.raises(ValueError, match=r"theta must have shape \(4,\)"):
        csm.add(db, 30.0, jnp.zeros(5))
    with pytest.raises(ValueError, match=r"taus must have shape \(n, 1\)"):
        csm.predict_batch(cfg, model, jnp.zeros((2, 2)))
    with pytest.raises(ValueError, match="expected tau_low < tau_high"):
        csm.CSMConfig(tau_low=43.0, tau_high=29.0)
    with pytest.raises(ValueError, match="kernel must be"):
        csm.CSMConfig(tau_low=LOW, tau_high=HIGH, kernel="matern")
    with pytest.raises(ValueError, match="gp.kind must be 'dot'"):
        csm.CSMConfig(tau_low=LOW, tau_high=HIGH, gp=gp.GPConfig(kind="rbf"))
    # under jit the shape is still checked; the range cannot be
    with pytest.raises(ValueError, match="tau must have shape"):
        jax.jit(csm.predict, static_argnums=0)(cfg, model, jnp.zeros(2))
    assert jax.jit(csm.predict, static_argnums=0)(
        cfg, model, jnp.array([44.0])
    ).shape == (4,)


# ------------------------------------------------- task parameters in 2-D


def truth2(t):
    """(..., 3) policy parameters, exactly quadratic in tau = (x, y) (cm)."""
    t = np.asarray(t, float)
    x, y = (t[..., 0] - 180.0) / 60.0, (t[..., 1] - 145.0) / 10.0
    return np.stack([1 + x - 0.5 * y + 0.3 * x * y, x**2 - y**2, 2 * y**2 + 0.2], -1)


def test_gpdmp_in_two_dimensions_reproduces_a_quadratic_from_a_3x3_grid():
    """(sigma0^2 + x . x')^2 on 2-D inputs spans the 6 quadratic monomials, so
    the regions of a 3 x 3 grid (one sample each) determine a 2-D quadratic:
    off-grid predictions match it; with the RBF kernel they do not."""
    from aicsm_jax.tasks.grid import product_grid

    grid = product_grid([120.0, 180.0, 240.0], [135.0, 145.0, 155.0])
    # an old, wrong sample in the first cell is superseded by the newer one
    samples = [(grid[0], truth2(grid[0]) + 5.0)] + [(g, truth2(g)) for g in grid]
    test = np.random.default_rng(0).uniform([120, 135], [240, 155], (20, 2))
    errs = {}
    for kernel in ("gpdmp", "rbf"):
        cfg = csm.CSMConfig(
            tau_low=(120.0, 135.0), tau_high=(240.0, 155.0), capacity=12, kernel=kernel
        )
        db = csm.empty_database(cfg, 3)
        for t, th in samples:
            db = csm.add(db, t, th, cfg)
        mask = np.asarray(csm.selection_mask(cfg, db))
        assert mask.sum() == 9 and not mask[0]  # one per cell, the newest
        model = csm.fit(jax.random.key(0), cfg, db)
        pred = csm.predict_batch(cfg, model, test)
        assert pred.shape == (20, 3)
        errs[kernel] = np.max(np.abs(np.asarray(pred) - truth2(test)))
    assert errs["gpdmp"] < 2e-3, errs
    assert errs["rbf"] > 10 * errs["gpdmp"], errs
