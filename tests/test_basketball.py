"""Tests of aicsm_jax.tasks.basketball: scene, rewards, batching, MJX vs MuJoCo C.

One compiled MJX call (``evaluate_record``: the info and the recorded
trajectory of 13 worlds over the default 2 s: the throw and the ball's flight
through the hoop plane, rim bounces included) is shared by the module; it runs
twice (the demo at every tau, then bad policies), so the file compiles MJX once
(about 15 s on a 2-core CPU).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from aicsm_jax.tasks import base, basketball, inspect
from aicsm_jax.tasks.basketball import Basketball

HORIZON = basketball.HORIZON  # s: the demo's ball crosses at about 1.37 s


@pytest.fixture(scope="module")
def task():
    return Basketball(horizon=HORIZON, batch_mode="map")


@pytest.fixture(scope="module")
def record(task):
    return jax.jit(task.evaluate_record)


@pytest.fixture(scope="module")
def demo_run(task, record):
    """MJX: the demo at all 13 task parameters in one call -> (info, qpos)."""
    taus = jnp.asarray(task.tau_values)
    thetas = jnp.tile(jnp.asarray(task.demo_theta()), (len(taus), 1))
    info, traj = record(thetas, taus)
    return jax.tree.map(np.asarray, info), np.asarray(traj.qpos)


# ------------------------------------------------------------------ the scene


def test_scene_has_only_ball_contact_pairs(task):
    m = task.mj_model
    ball = m.geom("ball").id
    holder = m.body("ball_holder").id
    hoop = m.body("hoop").id
    pairs = []
    for i in range(m.ngeom):
        for j in range(i + 1, m.ngeom):
            if m.geom_bodyid[i] == m.geom_bodyid[j]:
                continue
            a = m.geom_contype[i] & m.geom_conaffinity[j]
            b = m.geom_contype[j] & m.geom_conaffinity[i]
            if a or b:
                pairs.append((i, j))
    assert len(pairs) == 22  # 9 holder + 12 hoop + floor
    assert all(ball in p for p in pairs)
    others = [j if i == ball else i for i, j in pairs]
    bodies = {int(m.geom_bodyid[g]) for g in others}
    assert bodies == {0, holder, hoop}  # world (floor), holder, hoop
    allowed = {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CAPSULE)}
    for g in others:
        if m.geom_bodyid[g] != 0:
            assert int(m.geom_type[g]) in allowed
    for name in ("A1", "A2", "A3", "A4", "A5", "A6", "A7"):
        body = m.jnt_bodyid[m.joint(name).id]
        geoms = np.nonzero(m.geom_bodyid == body)[0]
        assert np.all(m.geom_contype[geoms] == 0)
        assert np.all(m.geom_conaffinity[geoms] == 0)
    assert m.geom("ball").size[0] == pytest.approx(basketball.BALL_RADIUS)


def test_task_constants(task):
    np.testing.assert_array_equal(task.tau_values, np.arange(120, 241, 10))
    assert (task.tau_low, task.tau_high, task.tau0) == (120.0, 240.0, 180.0)
    assert task.n_params == 60 and task.units == "cm"
    assert isinstance(task, base.Task)
    std = task.exploration_std()
    assert std.shape == (60,) and np.all(std > 0) and np.all(np.isfinite(std))
    # The hoop is above the highest point the arm can carry the ball to.
    m = task.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # zero pose: arm straight up
    top = d.site("holder_centre").xpos[2] + basketball.BALL_RADIUS
    assert top < basketball.HOOP_HEIGHT - 0.05


def test_ball_starts_at_rest_in_holder(task):
    m = task.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = task.initial_qpos(task.tau0)
    mujoco.mj_kinematics(m, d)
    site = d.site("holder_centre")
    offset = d.body("ball").xpos - site.xpos
    rel = site.xmat.reshape(3, 3).T @ offset
    # On the plate, against the back rim: the rim leaves 4.5 mm of play.
    np.testing.assert_allclose(rel, [0.0, 0.0, basketball.BALL_RADIUS], atol=5e-3)
    np.testing.assert_array_equal(task._qvel0, 0.0)
    # It had settled: one more second under the servos moves it by < 1 mm.
    d.ctrl[:] = task._ctrl_home
    for _ in range(500):
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(d.body("ball").xpos - site.xpos, offset, atol=1e-3)


# ------------------------------------------------------------ the front door


@pytest.mark.parametrize(
    "thetas, taus, match",
    [
        (np.zeros((2, 59)), [180.0, 180.0], "shape"),
        (np.zeros((2, 60)), [180.0, 250.0], "tau must lie"),
        (np.zeros((2, 60)), [110.0, 180.0], "tau must lie"),
        (np.zeros((2, 60)), [180.0, 180.0, 180.0], "3 task parameters"),
        (np.full((1, 60), np.nan), [180.0], "NaN"),
    ],
)
def test_rollout_rejects_bad_inputs_before_compiling(task, thetas, taus, match):
    before = task._info_jit._cache_size()
    with pytest.raises(ValueError, match=match):
        task.rollout(thetas, taus)
    assert task._info_jit._cache_size() == before


def test_constructor_rejects_bad_options():
    with pytest.raises(ValueError, match="batch mode"):
        Basketball(horizon=0.1, batch_mode="pmap")
    with pytest.raises(ValueError, match="horizon"):
        Basketball(horizon=0.0)


# ---------------------------------------------------- rewards, one compiled call


def test_all_task_parameters_in_one_call_give_finite_rewards(demo_run):
    info, qpos = demo_run
    r = info.result
    assert r.reward_exp.shape == (13,) and qpos.shape[0] == 13
    for x in (r.reward_exp, r.reward_lin, r.distance, info.sum_abs_vel):
        assert np.all(np.isfinite(x))
    assert not r.diverged.any()
    # float32 exp flushes subnormals (< 1.2e-38) to zero, hence atol.
    np.testing.assert_allclose(
        r.reward_exp, np.exp(r.reward_lin), rtol=1e-5, atol=1e-37
    )
    # Both forms from the same d and sum v (eqs. 41, 44).
    ref_exp, ref_lin = base.rewards_from(r.distance, info.sum_abs_vel)
    np.testing.assert_allclose(r.reward_lin, ref_lin, rtol=1e-6)
    np.testing.assert_allclose(r.reward_exp, ref_exp, rtol=1e-5, atol=1e-37)
    assert np.all((r.reward_exp >= 0) & (r.reward_exp <= 1) & (r.reward_lin <= 0))
    np.testing.assert_allclose(info.limit_excess, 0.0)  # the demo is in range
    np.testing.assert_allclose(r.distance, info.ball_distance)


def test_demo_is_close_but_fails_at_tau0(task, demo_run):
    info, _ = demo_run
    k = int(np.nonzero(task.tau_values == task.tau0)[0][0])
    assert info.crossed[k]
    assert not info.result.success[k]
    assert 0.12 < info.result.distance[k] < 0.35


def test_demo_reward_varies_smoothly_with_tau(task, demo_run):
    info, _ = demo_run
    tau_m = task.tau_values / 100.0
    assert info.crossed.all()
    # Where the ball passes the hoop plane > 0.2 m from the hoop, it never touched
    # the hoop: the flight is the same in every world and d = |x_cross - tau|.
    x = info.crossing[:, 0]
    free = np.abs(np.median(x) - tau_m) > 0.2
    assert free.sum() >= 9
    np.testing.assert_allclose(x[free], np.median(x[free]), atol=2e-3)
    np.testing.assert_allclose(
        info.ball_distance[free], np.abs(x - tau_m)[free], atol=2e-3
    )
    np.testing.assert_allclose(info.crossing[:, 2], basketball.HOOP_HEIGHT, atol=1e-5)
    # Everywhere d is 1-Lipschitz in tau up to a rim deflection (< 0.1 m).
    assert np.all(np.abs(np.diff(info.ball_distance)) <= 0.1 + 0.1 + 1e-3)
    # Success exactly where the ball passes down inside the hoop.
    np.testing.assert_array_equal(
        info.result.success, info.ball_distance < basketball.SUCCESS_RADIUS
    )


def test_diverged_worlds_are_flagged_and_never_nan(task, record):
    theta = task.demo_theta()
    thetas = np.tile(theta, (13, 1))
    thetas[0, 3] = np.nan
    thetas[1, 10] = np.inf
    thetas[2] = 1e6  # finite but far outside the joint range: clipped, penalised
    std = task.exploration_std()
    thetas[3, 40:] -= 30 * std[40:]  # A6 a little past its upper limit
    info, traj = record(jnp.asarray(thetas), jnp.asarray(task.tau_values))
    info, qpos = jax.tree.map(np.asarray, info), np.asarray(traj.qpos)
    r = info.result
    for leaf in jax.tree.leaves(info):
        assert np.all(np.isfinite(leaf.astype(float)))
    assert r.diverged[:2].all() and not r.diverged[2:].any()
    np.testing.assert_array_equal(r.reward_exp[:2], base.WORST_REWARD_EXP)
    np.testing.assert_array_equal(r.reward_lin[:2], base.WORST_REWARD_LIN)
    np.testing.assert_array_equal(r.distance[:2], basketball.WORST_DISTANCE)
    assert not r.success[:2].any()
    # Clipping keeps the physics sane; the excess is reported and penalised.
    assert np.all(np.isfinite(qpos[2]))
    assert info.limit_excess[2] > 1.0
    assert r.distance[2] == basketball.WORST_DISTANCE  # capped
    assert 0.0 < info.limit_excess[3] < 1.0
    np.testing.assert_allclose(
        r.distance[3],
        info.ball_distance[3] + basketball.LIMIT_PENALTY * info.limit_excess[3],
        rtol=1e-6,
    )
    np.testing.assert_allclose(info.limit_excess[3], task.limit_excess(thetas[3]))
    assert r.reward_lin[2] == pytest.approx(
        -150 * basketball.WORST_DISTANCE**2 - 0.0005 * info.sum_abs_vel[2]
    )


def _monitor_after(ball, ball_vel, qvel):
    hoop = jnp.array([1.8, 0.0, basketball.HOOP_HEIGHT])
    mon = basketball._monitor_init(jnp.array([0.0, 0.0, 1.0]), hoop)
    mon = basketball._monitor_step(mon, ball, ball_vel, qvel, hoop)
    return basketball._finish(mon, hoop, jnp.zeros(()), jnp.ones((), bool))


@pytest.mark.parametrize(
    "ball, ball_vel, qvel",
    [
        ([0.5, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0] * 6 + [150.0]),  # joint speed
        ([0.5, 0.0, 1.0], [150.0, 0.0, 0.0], [0.0] * 7),  # ball speed
        ([200.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0] * 7),  # ball far away
        ([np.nan, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0] * 7),
    ],
)
def test_exploding_state_is_flagged(ball, ball_vel, qvel):
    info = _monitor_after(jnp.array(ball), jnp.array(ball_vel), jnp.array(qvel))
    assert bool(info.result.diverged)
    assert float(info.result.reward_lin) == base.WORST_REWARD_LIN
    assert float(info.result.distance) == basketball.WORST_DISTANCE
    assert np.isfinite(float(info.ball_distance))


def test_monitor_crossing_and_closest_approach():
    hoop = jnp.array([1.8, 0.0, 1.35])
    pts = jnp.array(
        [[1.0, 0.0, 1.5], [1.7, 0.0, 1.45], [1.75, 0.0, 1.25], [1.8, 0.0, 1.0]]
    )
    mon = basketball._monitor_init(jnp.array([0.0, 0.0, 1.0]), hoop)
    for p in pts:
        mon = basketball._monitor_step(mon, p, jnp.ones(3), jnp.ones(7), hoop)
    info = basketball._finish(mon, hoop, jnp.zeros(()), jnp.ones((), bool))
    # Linear interpolation between (1.7, 1.45) and (1.75, 1.25) at z = 1.35.
    np.testing.assert_allclose(info.crossing, [1.725, 0.0, 1.35], atol=1e-6)
    assert float(info.ball_distance) == pytest.approx(0.075, abs=1e-6)
    assert bool(info.result.success) and bool(info.crossed)
    assert float(info.sum_abs_vel) == pytest.approx(4 * 7)
    # Never crossing: the closest approach before landing counts, not after.
    low = jnp.array([[1.0, 0.0, 1.2], [1.7, 0.0, 1.0], [1.8, 0.0, 0.03], [1.8, 0, 1.3]])
    mon = basketball._monitor_init(jnp.array([0.0, 0.0, 1.0]), hoop)
    for p in low:
        mon = basketball._monitor_step(mon, p, jnp.ones(3), jnp.zeros(7), hoop)
    info = basketball._finish(mon, hoop, jnp.zeros(()), jnp.ones((), bool))
    assert not bool(info.crossed) and not bool(info.result.success)
    assert float(info.ball_distance) == pytest.approx(np.hypot(0.1, 0.35), abs=1e-6)


# ------------------------------------------------------------ MJX vs MuJoCo C


def test_mjx_matches_mujoco_c_over_the_throw(task, demo_run):
    """Ball and holder paths of the demo at tau0, MJX (float32) vs C (float64).

    Over the first 1.0 s (the wind-up, the swing, the release at about 0.86 s and
    the start of the flight) they agree to 1 mm: 3 % of the ball's radius and
    1 % of the hoop's success radius (measured: 0.2 mm; float32 rounding).
    """
    info, qpos = demo_run
    k = int(np.nonzero(task.tau_values == task.tau0)[0][0])
    q_mjx = qpos[k]
    q_c = inspect.simulate_c(task, task.demo_theta(), task.tau0)["qpos"][0]
    n = round(1.0 / basketball.CONTROL_DT)
    m = task.mj_model
    d = mujoco.MjData(m)

    def paths(q):
        ball, holder = [], []
        for row in q[:n]:
            d.qpos[:] = row
            mujoco.mj_kinematics(m, d)
            ball.append(d.body("ball").xpos.copy())
            holder.append(d.site("holder_centre").xpos.copy())
        return np.array(ball), np.array(holder)

    ball_mjx, holder_mjx = paths(q_mjx)
    ball_c, holder_c = paths(q_c)
    np.testing.assert_allclose(holder_mjx, holder_c, atol=1e-3)
    np.testing.assert_allclose(ball_mjx, ball_c, atol=1e-3)
    # The ball has left the holder by then: the comparison covers the release.
    assert np.linalg.norm(ball_c[-1] - holder_c[-1]) > 0.1
    # And the scored results agree (crossing point to 5 mm).
    info_c = jax.tree.map(np.asarray, task.rollout_info_c(task.demo_theta(), task.tau0))
    np.testing.assert_allclose(info_c.crossing[0], info.crossing[k], atol=5e-3)
    np.testing.assert_allclose(info_c.sum_abs_vel[0], info.sum_abs_vel[k], rtol=1e-3)


# ------------------------------------------------------------- pure functions


def test_plan_functions_eager_jit_vmap_agree(task):
    rng = np.random.default_rng(0)
    thetas = task.demo_theta() + rng.normal(size=(3, 60)) * task.exploration_std() * 50
    thetas = jnp.asarray(thetas, jnp.float32)
    for fn in (task.limit_excess, task.joint_plan):
        eager = np.stack([np.asarray(fn(t)) for t in thetas])
        jitted = np.stack([np.asarray(jax.jit(fn)(t)) for t in thetas])
        vmapped = np.asarray(jax.vmap(fn)(thetas))
        np.testing.assert_allclose(jitted, eager, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(vmapped, eager, rtol=1e-5, atol=1e-6)
    assert np.asarray(jax.vmap(task.limit_excess)(thetas)).max() > 0


def test_exploration_std_moves_each_kernel_by_the_same_angle(task):
    std = task.exploration_std()
    theta = jnp.asarray(task.demo_theta())
    base_path = np.asarray(task.joint_plan(theta))
    for k in (0, 7, 19, 20, 45, 59):
        moved = np.asarray(task.joint_plan(theta.at[k].add(std[k])))
        dev = np.abs(moved - base_path).max()
        assert dev == pytest.approx(basketball.EXPLORATION_RAD, rel=1e-2)


def test_demo_trajectory_and_fit(task):
    demo = basketball.demo_trajectory()
    assert demo.shape == (round(basketball.DEMO_DURATION / 0.01) + 1, 3)
    np.testing.assert_allclose(demo[0], basketball.DEMO_START)
    np.testing.assert_allclose(demo[-1], basketball.DEMO_END)
    np.testing.assert_allclose(demo[1] - demo[0], 0.0, atol=1e-9)  # at rest
    plan = np.asarray(task.joint_plan(jnp.asarray(task.demo_theta())))
    # The fitted DMP reproduces the demonstration to 0.03 rad.
    np.testing.assert_allclose(plan[: len(demo)], demo, atol=0.03)
    lo, hi = task._q_low, task._q_high
    assert np.all(plan > lo + 0.1) and np.all(plan < hi - 0.1)


def test_qpos_trajectory_for_rendering(task):
    q = task.qpos_trajectory(task.demo_theta(), 200.0)
    assert q.shape == (task.n_control + 1, task.mj_model.nq)
    np.testing.assert_allclose(q[0], task.initial_qpos(200.0))
    m = task.c_model(200.0)
    np.testing.assert_allclose(m.body("hoop").pos, [2.0, 0.0, basketball.HOOP_HEIGHT])


# ------------------------------------------------------------------ slow checks


@pytest.mark.slow
def test_vmap_and_map_batching_agree():
    """The GPU path (vmap over the per-world hoop position) equals lax.map."""
    taus = jnp.array([120.0, 240.0])
    out = {}
    for mode in ("vmap", "map"):
        t = Basketball(horizon=0.3, batch_mode=mode)
        thetas = jnp.tile(jnp.asarray(t.demo_theta()), (2, 1))
        info, traj = jax.jit(t.evaluate_record)(thetas, taus)
        out[mode] = (jax.tree.map(np.asarray, info), np.asarray(traj.qpos))
    for a, b in zip(
        jax.tree.leaves(out["vmap"]), jax.tree.leaves(out["map"]), strict=True
    ):
        np.testing.assert_allclose(a.astype(float), b.astype(float), atol=1e-5)


@pytest.mark.slow
def test_power_learns_tau0_from_the_demo_with_mujoco_c():
    """PoWER (aicsm_jax.power, N = 10, best 10, the task's std) from the demo
    reaches success at tau0 within 5 updates and keeps it, for 3 seeds (MuJoCo C
    rollouts; measured: success after 1-2 updates)."""
    from aicsm_jax import power

    task = Basketball()
    cfg = power.PowerConfig(n_params=60, n_rollouts=10, n_best=10, memory=100)
    for seed in range(3):
        state = power.init(cfg, jnp.asarray(task.demo_theta()), task.exploration_std())
        key = jax.random.PRNGKey(seed)
        success = []
        for _ in range(8):
            key, sub = jax.random.split(key)
            thetas = power.sample(sub, cfg, state)
            res = task.rollout_c(np.asarray(thetas), task.tau0)
            state = power.update(cfg, state, thetas, res.reward_exp)
            success.append(
                bool(task.rollout_c(np.asarray(state.theta), task.tau0).success[0])
            )
        assert any(success[:5]), f"seed {seed}: {success}"
        assert all(success[success.index(True) :]), f"seed {seed}: {success}"
