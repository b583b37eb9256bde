"""Tests for aicsm_jax.dmp: reproduction, goal and duration scaling, transforms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import dmp

T_DEMO = 101
DT_DEMO = 0.01  # 1 s demonstration


def _s():
    return np.linspace(0.0, 1.0, T_DEMO)


def _reach_demo() -> np.ndarray:
    """(T, 2): minimum-jerk reaches plus sinusoidal bumps, at rest at both ends."""
    s = _s()
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    bump = np.sin(np.pi * s) ** 2
    y = np.stack(
        [
            0.2 + 0.8 * mj + 0.3 * bump * np.sin(2 * np.pi * s),
            -0.5 + 1.0 * mj - 0.2 * bump,
        ],
        axis=1,
    )
    return y.astype(np.float32)


def _loop_demo() -> np.ndarray:
    """(T, 2): both DoF start and end at the same point (g == y0)."""
    s = _s()
    bump = np.sin(np.pi * s) ** 2
    y = np.stack([0.3 + 0.5 * bump, 0.1 + 0.4 * bump * np.sin(np.pi * s)], axis=1)
    return y.astype(np.float32)


def _cfg(n_steps=T_DEMO, dt=DT_DEMO, **kw) -> dmp.DMPConfig:
    return dmp.DMPConfig(n_dof=2, n_basis=20, n_steps=n_steps, dt=dt, **kw)


def _rel_rms(y, demo):
    """Per-DoF RMS error relative to the demo's range."""
    return np.sqrt(np.mean((np.asarray(y) - demo) ** 2, axis=0)) / np.ptp(demo, axis=0)


def test_basis_centres_even_in_time_and_widths():
    cfg = _cfg()
    c, h = dmp.basis_centres_widths(cfg)
    assert c[0] == pytest.approx(1.0)
    assert c[-1] == pytest.approx(dmp.PHASE_AT_DURATION, rel=1e-6)
    t = -np.log(c) / cfg.alpha_x  # times in units of the duration
    np.testing.assert_allclose(np.diff(t), 1.0 / (cfg.n_basis - 1), rtol=1e-9)
    # Each kernel falls to basis_overlap halfway to its right neighbour.
    mid = 0.5 * (c[:-1] + c[1:])
    np.testing.assert_allclose(
        np.exp(-h[:-1] * (mid - c[:-1]) ** 2), cfg.basis_overlap, rtol=1e-9
    )
    psi = np.asarray(dmp.basis_activations(cfg, jnp.asarray(mid, jnp.float32)))
    np.testing.assert_allclose(psi[np.arange(19), np.arange(19)], 0.2, rtol=1e-4)


def test_zero_weights_is_critically_damped_spring():
    # Reference: y(t) = g + (y0 - g)(1 + w t) exp(-w t), w = alpha_y / (2 tau).
    cfg = dmp.DMPConfig(n_dof=2, n_steps=200, dt=0.01)
    params = dmp.DMPParams(
        weights=jnp.zeros((2, 20)),
        y0=jnp.array([0.0, 1.0]),
        goal=jnp.array([1.0, -0.5]),
        duration=jnp.array(1.5),
    )
    tr = dmp.rollout(cfg, params)
    t = np.arange(200) * 0.01
    w = cfg.alpha_y / (2 * 1.5)
    g, y0 = np.array([1.0, -0.5]), np.array([0.0, 1.0])
    e = np.exp(-w * t)[:, None]
    y_ref = g + (y0 - g) * (1 + w * t[:, None]) * e
    yd_ref = -(y0 - g) * w**2 * t[:, None] * e
    ydd_ref = -(y0 - g) * w**2 * (1 - w * t[:, None]) * e
    np.testing.assert_allclose(tr.y, y_ref, atol=2e-6)
    np.testing.assert_allclose(tr.yd, yd_ref, atol=2e-5)
    np.testing.assert_allclose(tr.ydd, ydd_ref, atol=2e-4)


@pytest.mark.parametrize("rollout_dt", [DT_DEMO, 0.002])
def test_reproduces_demo(rollout_dt):
    demo = _reach_demo()
    params = dmp.fit(_cfg(), demo, DT_DEMO)
    np.testing.assert_allclose(params.y0, demo[0])
    np.testing.assert_allclose(params.goal, demo[-1])
    assert float(params.duration) == pytest.approx(1.0)
    k = round(DT_DEMO / rollout_dt)
    cfg = _cfg(n_steps=(T_DEMO - 1) * k + 1, dt=rollout_dt)
    tr = dmp.rollout(cfg, params)
    err = _rel_rms(tr.y[::k], demo)
    assert np.all(err < 0.01), err
    # The demo's velocities too, within 2 % of their peak.
    vel = np.gradient(demo, DT_DEMO, axis=0)
    vel_err = np.sqrt(np.mean((np.asarray(tr.yd[::k]) - vel) ** 2, 0))
    assert np.all(vel_err < 0.02 * np.abs(vel).max(0)), vel_err


def test_converges_to_goal():
    demo = _reach_demo()
    params = dmp.fit(_cfg(), demo, DT_DEMO)
    tr = dmp.rollout(_cfg(n_steps=3 * T_DEMO), params)
    np.testing.assert_allclose(tr.y[-1], demo[-1], atol=2e-3)
    np.testing.assert_allclose(tr.yd[-1], 0.0, atol=2e-2)
    assert float(dmp.phase(_cfg(), params.duration, params.duration)) == (
        pytest.approx(0.01)
    )


def test_goal_scaling():
    demo = _reach_demo()
    cfg = _cfg()
    params = dmp.fit(cfg, demo, DT_DEMO)
    y = np.asarray(dmp.rollout(cfg, params).y)
    new_goal = jnp.array([1.6, -1.5])  # (g' - y0) / (g - y0) = 1.75, -1.0
    y_new = np.asarray(dmp.rollout(cfg, params._replace(goal=new_goal)).y)
    y0, g = np.asarray(params.y0), np.asarray(params.goal)
    ratio = (np.asarray(new_goal) - y0) / (g - y0)
    np.testing.assert_allclose(y_new, y0 + (y - y0) * ratio, atol=1e-4)
    # Without goal scaling the shape is not rescaled: the prediction fails.
    cfg_ns = _cfg(goal_scaling=False)
    p_ns = dmp.fit(cfg_ns, demo, DT_DEMO)
    y_ns = np.asarray(dmp.rollout(cfg_ns, p_ns._replace(goal=new_goal)).y)
    assert np.abs(y_ns - (y0 + (y - y0) * ratio)).max() > 0.05


def test_duration_stretches_time():
    # Exact in continuous time; the per-step forcing hold adds O(dt^2) error.
    params = dmp.fit(_cfg(), _reach_demo(), DT_DEMO)
    tr = dmp.rollout(_cfg(n_steps=300, dt=0.005), params)
    slow = dmp.rollout(_cfg(n_steps=600, dt=0.005), params._replace(duration=2.0))
    np.testing.assert_allclose(slow.y[::2], tr.y, atol=2e-4)
    # Within 0.2 % of the fast motion's peak velocity and acceleration.
    np.testing.assert_allclose(slow.yd[::2], tr.yd / 2, atol=4e-3)
    np.testing.assert_allclose(slow.ydd[::2], tr.ydd / 4, atol=4e-2)
    assert np.abs(tr.yd).max() > 2.0 and np.abs(tr.ydd).max() > 19.0


@pytest.mark.parametrize("goal_scaling", [True, False])
def test_goal_equals_start(goal_scaling):
    demo = _loop_demo()
    assert np.all(demo[0] == demo[-1])
    cfg = _cfg(goal_scaling=goal_scaling)
    params = dmp.fit(cfg, demo, DT_DEMO)
    assert np.all(np.isfinite(params.weights))
    np.testing.assert_array_equal(
        dmp.forcing_scale(cfg, params.y0, params.goal), [1.0, 1.0]
    )
    tr = dmp.rollout(_cfg(n_steps=3 * T_DEMO, goal_scaling=goal_scaling), params)
    assert all(np.all(np.isfinite(a)) for a in tr)
    err = _rel_rms(tr.y[:T_DEMO], demo)
    assert np.all(err < 0.01), err
    np.testing.assert_allclose(tr.y[-1], demo[0], atol=2e-3)


def test_mixed_scaling_per_dof():
    # DoF 0 moves (scaled by g - y0), DoF 1 loops (scale 1).
    demo = np.stack([_reach_demo()[:, 0], _loop_demo()[:, 1]], axis=1)
    cfg = _cfg()
    params = dmp.fit(cfg, demo, DT_DEMO)
    s = dmp.forcing_scale(cfg, params.y0, params.goal)
    np.testing.assert_allclose(s, [demo[-1, 0] - demo[0, 0], 1.0], rtol=1e-6)
    assert np.all(_rel_rms(dmp.rollout(cfg, params).y, demo) < 0.01)


def test_theta_roundtrip():
    params = dmp.fit(_cfg(), _reach_demo(), DT_DEMO)
    theta = dmp.theta_of(params)
    assert theta.shape == (40,)
    np.testing.assert_array_equal(theta[:20], params.weights[0])  # DoF-major
    back = dmp.with_theta(params, theta)
    for a, b in zip(back, params, strict=True):
        np.testing.assert_array_equal(a, b)


def test_eager_jit_vmap_agree():
    cfg = _cfg(n_steps=120)
    demo = _reach_demo()
    params = dmp.fit(cfg, demo, DT_DEMO)
    jit_params = jax.jit(dmp.fit, static_argnums=0)(cfg, demo, DT_DEMO)
    np.testing.assert_allclose(jit_params.weights, params.weights, rtol=1e-4)

    thetas = dmp.theta_of(params) + jax.random.normal(jax.random.key(0), (3, 40))

    def run(theta):
        return dmp.rollout(cfg, dmp.with_theta(params, theta))

    eager = [run(th) for th in thetas]
    jitted = jax.jit(run)
    batched = jax.vmap(run)(thetas)
    for i, th in enumerate(thetas):
        j = jitted(th)
        for a, b, c in zip(eager[i], j, batched, strict=True):
            tol = 1e-5 * float(np.abs(a).max())  # float32 op fusion differs
            np.testing.assert_allclose(b, a, rtol=1e-5, atol=tol)
            np.testing.assert_allclose(c[i], a, rtol=1e-5, atol=tol)
    assert jitted._cache_size() == 1  # no recompilation across calls
    # Batched durations and goals too.
    ps = jax.vmap(lambda d: params._replace(duration=d))(jnp.array([1.0, 1.5]))
    tr = jax.vmap(lambda p: dmp.rollout(cfg, p))(ps)
    np.testing.assert_allclose(
        tr.y[1], dmp.rollout(cfg, params._replace(duration=1.5)).y, rtol=1e-5, atol=1e-5
    )


def test_validation():
    cfg = _cfg()
    demo = _reach_demo()
    with pytest.raises(ValueError, match=r"shape \(T, 2\)"):
        dmp.fit(cfg, demo[:, :1], DT_DEMO)
    with pytest.raises(ValueError, match=r"shape \(T, 2\)"):
        dmp.fit(cfg, demo[:, 0], DT_DEMO)
    with pytest.raises(ValueError, match="at least 4"):
        dmp.fit(cfg, demo[:3], DT_DEMO)
    with pytest.raises(ValueError, match="dt must be > 0"):
        dmp.fit(cfg, demo, 0.0)
    bad = demo.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        dmp.fit(cfg, bad, DT_DEMO)
    params = dmp.fit(cfg, demo, DT_DEMO)
    with pytest.raises(ValueError, match=r"weights must have shape \(2, 20\)"):
        dmp.rollout(cfg, params._replace(weights=jnp.zeros((2, 19))))
    with pytest.raises(ValueError, match="duration"):
        dmp.rollout(cfg, params._replace(duration=jnp.array(-1.0)))
    with pytest.raises(ValueError, match=r"theta must have shape \(40,\)"):
        dmp.with_theta(params, jnp.zeros(39))
    with pytest.raises(ValueError, match="n_basis"):
        dmp.DMPConfig(n_dof=2, n_basis=1, n_steps=10, dt=0.01)
    with pytest.raises(ValueError, match="dt"):
        dmp.DMPConfig(n_dof=2, n_steps=10, dt=0.0)
    with pytest.raises(ValueError, match="n_dof"):
        dmp.DMPConfig(n_dof=0, n_steps=10, dt=0.01)
    with pytest.raises(ValueError, match="basis_overlap"):
        dmp.DMPConfig(n_dof=1, n_steps=10, dt=0.01, basis_overlap=1.0)
    with pytest.raises(TypeError, match="n_steps"):
        dmp.DMPConfig(n_dof=1, n_steps=10.0, dt=0.01)
