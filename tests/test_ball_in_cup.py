"""Tests for the ball-in-a-cup task: batched MJX rollouts, rewards, IK, the demo.

MJX compiles once for the module (a 0.3 s horizon, 15 worlds, ``lax.map``);
everything that needs the full 2.5 s episode runs on MuJoCo C, which
tests/test_mjx_parity.py checks against MJX.
"""

import importlib.util
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import power
from aicsm_jax.tasks import ball_in_cup, base, inspect
from aicsm_jax.tasks.ball_in_cup import (
    CUP_DEPTH,
    MAX_JOINT_SPEED,
    WORST_DISTANCE,
    BallInCup,
)
from aicsm_jax.tasks.physics import Plan, Trajectory

HORIZON = 0.3  # s, MJX tests
N_WORLDS = 15  # every MJX call in this file has this batch size: one compile


@pytest.fixture(scope="module")
def task():
    return BallInCup(horizon=HORIZON, batch_mode="map")


@pytest.fixture(scope="module")
def full_task():
    return BallInCup()


@pytest.fixture(scope="module")
def demo_all(task):
    """One compiled MJX call: the demo on all 15 string lengths."""
    thetas = np.tile(task.demo_theta(), (N_WORLDS, 1))
    return task.rollout_info(thetas, task.tau_values)


def test_task_attributes(task):
    assert isinstance(task, base.Task)
    np.testing.assert_array_equal(task.tau_values, np.arange(29, 44))
    assert (task.tau_low, task.tau_high, task.tau0) == (29.0, 43.0, 35.0)
    assert task.n_params == 40 and task.units == "cm"
    theta, std = task.demo_theta(), task.exploration_std()
    assert theta.shape == std.shape == (40,)
    assert np.all(np.isfinite(theta)) and np.all(std > 0)
    # The std follows 1 / phase: later kernels need larger weights (eq. 11).
    assert np.all(np.diff(std[:20]) > 0) and np.all(np.diff(std[20:]) > 0)


def test_all_taus_one_call_finite_and_consistent(demo_all):
    r = demo_all.result
    for field in r:
        assert np.shape(field) == (N_WORLDS,)
    assert not np.any(np.asarray(r.diverged))
    for x in (r.reward_exp, r.reward_lin, r.distance, demo_all.sum_abs_vel):
        assert np.all(np.isfinite(np.asarray(x)))
    np.testing.assert_allclose(r.reward_exp, np.exp(r.reward_lin), rtol=1e-6)
    _r_exp, r_lin = base.rewards_from(r.distance, demo_all.sum_abs_vel)
    np.testing.assert_allclose(r.reward_lin, r_lin, rtol=1e-6)
    np.testing.assert_allclose(
        r.distance, demo_all.ball_distance + demo_all.ik_error, rtol=1e-6
    )
    # 0.3 s in, the ball still hangs: no crossing, closest approach ~ depth + tau.
    taus_m = np.arange(29, 44) / 100
    assert not np.any(np.asarray(demo_all.crossed))
    assert np.all(np.asarray(demo_all.ball_distance) < CUP_DEPTH + taus_m + 0.01)
    assert np.all(np.asarray(demo_all.ball_distance) > CUP_DEPTH + taus_m - 0.15)


def test_mjx_batch_matches_mujoco_c(task, demo_all):
    thetas = np.tile(task.demo_theta(), (N_WORLDS, 1))
    c = task.rollout_info_c(thetas, task.tau_values)
    np.testing.assert_allclose(demo_all.ball_distance, c.ball_distance, atol=1e-4)
    np.testing.assert_allclose(demo_all.sum_abs_vel, c.sum_abs_vel, rtol=1e-3)


def test_bad_inputs_raise_before_compiling():
    fresh = BallInCup(horizon=HORIZON, batch_mode="map")
    theta = fresh.demo_theta()
    bad = [
        (theta, 28.0),
        (theta, 43.5),
        (theta, np.nan),
        (theta[:39], 35.0),
        (np.zeros((2, 41)), [35.0, 36.0]),
        (np.zeros((3, 40)), [35.0, 36.0]),
        (np.full(40, np.nan), 35.0),
    ]
    for thetas, taus in bad:
        with pytest.raises(ValueError):
            fresh.rollout(thetas, taus)
        with pytest.raises(ValueError):
            fresh.rollout_c(thetas, taus)
    assert fresh._info_jit._cache_size() == 0
    with pytest.raises(ValueError):
        BallInCup(horizon=0.0)
    with pytest.raises(ValueError):
        BallInCup(batch_mode="pmap")


def test_diverged_and_unreachable_worlds(task):
    demo = task.demo_theta()
    thetas = np.tile(demo, (N_WORLDS, 1))
    thetas[0] = 1e30  # the DMP overflows: diverged
    thetas[1] = np.nan  # only reachable through the pure evaluate
    thetas[2] = demo + 3e3  # a plan far outside the workspace: clamped
    taus = task.tau_values
    info = task._info_jit(jnp.asarray(thetas, jnp.float32), jnp.asarray(taus))
    r = info.result
    for x in jax.tree_util.tree_leaves(info):
        assert not np.any(np.isnan(np.asarray(x, float)))
    div = np.asarray(r.diverged)
    assert div[0] and div[1] and not np.any(div[3:])
    assert np.all(np.asarray(r.reward_exp)[:2] == base.WORST_REWARD_EXP)
    assert np.all(np.asarray(r.reward_lin)[:2] == base.WORST_REWARD_LIN)
    assert np.all(np.asarray(r.distance)[:2] == WORST_DISTANCE)
    assert not np.any(np.asarray(r.success)[:2])
    # The clamped plan is executed, flagged by its clamp distance and penalised.
    assert not div[2]
    assert float(info.ik_error[2]) > 0.1
    assert float(r.distance[2]) >= float(info.ik_error[2])
    assert float(info.ik_error[3]) < 1e-3


def _synthetic(ball_xz, rim_xz=(0.4, 1.0)):
    """Sensordata rows (T, 9) for a ball path (T, 2) relative to a fixed rim."""
    ball_xz = np.asarray(ball_xz, np.float32)
    t = ball_xz.shape[0]
    sens = np.zeros((t, 9), np.float32)
    sens[:, 0] = rim_xz[0] + ball_xz[:, 0]
    sens[:, 2] = rim_xz[1] + ball_xz[:, 1]
    sens[:, 3] = rim_xz[0]
    sens[:, 5] = rim_xz[1]
    sens[:, 8] = 1.0  # upright cup
    return sens


def _recorded(task, sens, qvel_arm):
    """A Trajectory (B, T, ...) as a physics stage records it, from sensordata and
    the arm's joint velocities (the other coordinates zero)."""
    sens = np.asarray(sens, np.float32)
    qvel = np.zeros((*sens.shape[:2], task.mj_model.nv), np.float32)
    qvel[..., task._arm_vadr] = qvel_arm
    qpos = np.zeros((*sens.shape[:2], task.mj_model.nq), np.float32)
    return Trajectory(jnp.asarray(qpos), jnp.asarray(qvel), jnp.asarray(sens))


def _plans(n, ik_error=0.0):
    return Plan(jnp.zeros((n, 1, 1)), jnp.full(n, ik_error), jnp.ones(n, bool))


def _synthetic_paths():
    t = np.linspace(0.0, 1.0, 101)
    # Up beside the cup to 10 cm above the rim, then down at 3 cm from the axis
    # into the cup: the first downward crossing is at d = 3 cm.
    z = np.where(t < 0.5, -0.4 + 1.0 * t, 0.1 - 0.35 * (t - 0.5))
    x = np.where(t < 0.5, -0.2 + 0.46 * t, 0.03)
    into = _synthetic(np.stack([x, z], 1))
    # Rises to 5 cm below the rim and falls back: closest approach.
    short = _synthetic(np.stack([0.1 + 0 * t, -0.4 + 0.35 * np.sin(np.pi * t)], 1))
    qv = np.zeros((101, 7), np.float32)
    qv[:, 1] = 0.5
    return into, short, qv


@pytest.fixture(scope="module")
def first_crossing_task():
    return BallInCup(horizon=HORIZON, batch_mode="map", reward_form="first_crossing")


def test_reward_terms_on_synthetic_paths(first_crossing_task):
    task = first_crossing_task
    into, short, qv = _synthetic_paths()
    traj = _recorded(task, np.stack([into, short]), np.stack([qv, qv]))
    taus = jnp.asarray([35.0, 35.0])
    info = task._score_batch(traj, taus, _plans(2))
    np.testing.assert_allclose(
        info.ball_distance, [0.03, np.hypot(0.1, 0.05)], atol=1e-4
    )
    np.testing.assert_array_equal(info.crossed, [True, False])
    np.testing.assert_array_equal(info.result.success, [True, False])
    np.testing.assert_allclose(info.sum_abs_vel, [50.5, 50.5], rtol=1e-5)
    # Eager, jit and vmap agree.
    one = jax.tree.map(lambda x: x[0], (traj, _plans(2)))
    world = task.world(jnp.float32(35.0))
    eager = task.score(one[0], world, one[1])
    jit_one = jax.jit(task.score)(one[0], world, one[1])
    np.testing.assert_allclose(eager.ball_distance, info.ball_distance[0], rtol=1e-6)
    np.testing.assert_allclose(jit_one.ball_distance, info.ball_distance[0], rtol=1e-6)
    # The plan's IK error is added to d.
    pen = task._score_batch(traj, taus, _plans(2, ik_error=0.25))
    np.testing.assert_allclose(
        pen.result.distance, np.asarray(info.ball_distance) + 0.25, rtol=1e-6
    )
    # NaN and exploding joint speeds mark the world diverged, never NaN out.
    qv_fast = qv.copy()
    qv_fast[60, 3] = 2 * MAX_JOINT_SPEED
    sens_nan = into.copy()
    sens_nan[70, 0] = np.nan
    bad = task._score_batch(
        _recorded(task, np.stack([into, sens_nan]), np.stack([qv_fast, qv])),
        taus,
        _plans(2),
    )
    np.testing.assert_array_equal(bad.result.diverged, [True, True])
    assert np.all(np.asarray(bad.result.distance) == WORST_DISTANCE)


def _twice_down_path():
    """Up beside the cup, down through the rim plane 15 cm off the axis, up
    again and down 2 cm off the axis: first crossing 15 cm, last 2 cm."""
    t = np.linspace(0.0, 1.0, 201)
    z = 0.1 * np.sin(2 * np.pi * 2 * t - np.pi / 2) + 0.05  # two rises above 0
    x = np.where(t < 0.5, 0.15, 0.02)
    return _synthetic(np.stack([x, z], 1))


def test_reward_forms_score_the_same_recording_as_numpy_says():
    """Each reading of d (docs/thesis_ambiguities.md) on recorded paths whose
    answers are known: the closest approach, the first and the last downward
    crossing (interpolated), and the closest approach when it never crosses."""
    into, short, qv = _synthetic_paths()
    twice = _twice_down_path()
    qv2 = np.zeros((twice.shape[0], 7), np.float32)
    closest = [
        np.linalg.norm(p[:, 0:3] - p[:, 3:6], axis=1).min() for p in (into, short)
    ]
    want = {
        "first_crossing": ([0.03, np.hypot(0.1, 0.05)], 0.15),
        "closest": (
            closest,
            np.linalg.norm(twice[:, 0:3] - twice[:, 3:6], axis=1).min(),
        ),
        "kober_peters": ([0.03, np.hypot(0.1, 0.05)], 0.02),
    }
    assert set(ball_in_cup.REWARD_FORMS) == set(want)
    for form, (d_two, d_twice) in want.items():
        task = BallInCup(horizon=HORIZON, batch_mode="map", reward_form=form)
        traj = _recorded(task, np.stack([into, short]), np.stack([qv, qv]))
        info = task._score_batch(traj, jnp.asarray([35.0, 35.0]), _plans(2))
        np.testing.assert_allclose(info.ball_distance, d_two, atol=1e-4, err_msg=form)
        traj = _recorded(task, twice[None], qv2[None])
        info = task._score_batch(traj, jnp.asarray([35.0]), _plans(1))
        np.testing.assert_allclose(
            info.ball_distance, [d_twice], atol=2e-3, err_msg=form
        )
    assert BallInCup(horizon=HORIZON).reward_form == "closest"
    with pytest.raises(ValueError, match="reward_form must be one of"):
        BallInCup(horizon=HORIZON, reward_form="nope")


def test_capped_penalties_keep_finite_policies_above_diverged_ones(task):
    """With the caps (the default) a plan clamped by 5 m scores d = 2 m and an
    eq. (44) reward no lower than a diverged world's; without them it scored
    far below."""
    into, short, qv = _synthetic_paths()
    traj = _recorded(task, np.stack([into, short]), np.stack([qv, qv]))
    taus = jnp.asarray([35.0, 35.0])
    capped = task._score_batch(traj, taus, _plans(2, ik_error=5.0)).result
    assert task.cap_penalties
    np.testing.assert_allclose(capped.distance, [WORST_DISTANCE] * 2)
    assert np.all(np.asarray(capped.reward_lin) >= base.WORST_REWARD_LIN)
    assert not np.any(np.asarray(capped.diverged))
    raw = BallInCup(horizon=HORIZON, batch_mode="map", cap_penalties=False)
    r = raw._score_batch(traj, taus, _plans(2, ik_error=5.0)).result
    assert np.all(np.asarray(r.reward_lin) < base.WORST_REWARD_LIN)


def test_world_is_the_one_unit_conversion(task):
    """tau (cm) becomes metres once; MJX's (JAX, float32) and MuJoCo C's (numpy)
    model fields and initial state come from the same functions."""
    w_np = task.world(np.float32(37.0))
    w_jx = task.world(jnp.float32(37.0))
    assert float(w_np.string_length) == float(w_jx.string_length)
    assert float(w_np.string_length) == pytest.approx(0.37)
    q_np, _ = task.initial_state(w_np)
    q_jx, _ = task.initial_state(w_jx)
    np.testing.assert_array_equal(np.asarray(q_jx), q_np)
    assert task.c_model(37.0).tendon_range[0, 1] == 37.0 / 100.0
    np.testing.assert_array_equal(task.initial_qpos(37.0), np.asarray(q_np, float))
    # The ball hangs 1 cm lower on a 1 cm longer string.
    dz = task.initial_qpos(37.0) - task.initial_qpos(38.0)
    assert np.count_nonzero(dz) == 1 and np.max(dz) == pytest.approx(0.01, abs=1e-6)


def test_demo_catches_at_tau0_and_is_smooth_in_tau(full_task):
    """Full 2.5 s episodes on MuJoCo C (MJX agrees: tests/test_mjx_parity.py).
    The demonstration was recorded for tau0, as the thesis's was."""
    thetas = np.tile(full_task.demo_theta(), (N_WORLDS, 1))
    info = full_task.rollout_info_c(thetas, full_task.tau_values)
    d = np.asarray(info.result.distance)
    i0 = int(np.argmin(np.abs(full_task.tau_values - full_task.tau0)))
    assert bool(info.result.success[i0]) and d[i0] < 0.03
    assert int(np.sum(np.asarray(info.result.success))) == 1  # only at tau0
    assert np.all(np.asarray(info.ik_error) < 1e-3)
    # d (closest approach) falls towards tau0 from both ends: V-shaped, 3-5 cm
    # per cm on its flanks, so every string length has a slope to follow.
    assert np.all(np.diff(d[: i0 + 1]) < 0) and np.all(np.diff(d[i0:]) > 0)
    assert np.max(np.abs(np.diff(d))) < 0.06


def test_cup_follows_the_plan(full_task):
    theta = full_task.demo_theta()
    out = inspect.simulate_c(full_task, theta, 35.0)
    plan = np.asarray(full_task.cup_plan(jnp.asarray(theta)))
    rim = out["sensordata"][0, :, 3:6][:, [0, 2]]
    assert np.max(np.linalg.norm(rim - plan, axis=1)) < 0.03
    tilt = np.degrees(np.arccos(np.clip(out["sensordata"][0, :, 8], -1, 1)))
    assert tilt.max() < 5.0
    qpos = full_task.qpos_trajectory(theta, 35.0)
    assert qpos.shape == (full_task.n_control + 1, full_task.mj_model.nq)


def test_power_learns_a_string_length_the_demo_misses(full_task):
    """PoWER (MuJoCo C rollouts) from the demo, which misses at 33 cm by 9 cm,
    reaches success there within 10 updates (the demo catches at tau0 only;
    measured with 16 seeds: all succeed by update 10)."""
    tau = 33.0
    n_seeds, n_rollouts = 2, 12
    cfg = power.PowerConfig(n_params=40, n_rollouts=n_rollouts, n_best=10, memory=100)
    theta0 = jnp.asarray(full_task.demo_theta())
    sigma0 = jnp.asarray(full_task.exploration_std())
    states = [power.init(cfg, theta0, sigma0) for _ in range(n_seeds)]
    keys = list(jax.random.split(jax.random.PRNGKey(0), n_seeds))
    first = [None] * n_seeds
    for it in range(11):
        means = np.stack([np.asarray(s.theta) for s in states])
        ok = np.asarray(full_task.rollout_c(means, np.full(n_seeds, tau)).success)
        first = [
            f if f is not None or not o else it for f, o in zip(first, ok, strict=True)
        ]
        if all(f is not None for f in first):
            break
        samples = []
        for i in range(n_seeds):
            keys[i], k = jax.random.split(keys[i])
            samples.append(np.asarray(power.sample(k, cfg, states[i])))
        res = full_task.rollout_c(
            np.concatenate(samples), np.full(n_seeds * n_rollouts, tau)
        )
        ret = np.asarray(res.reward_exp).reshape(n_seeds, n_rollouts)
        states = [
            power.update(cfg, s, jnp.asarray(x), jnp.asarray(r))
            for s, x, r in zip(states, samples, ret, strict=True)
        ]
    assert first[0] is not None and first[1] is not None, first
    assert min(first) >= 1 and max(first) <= 10


def _load_script(name):
    path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_power_tau0_script_tiny(tmp_path):
    """The script at a tiny size with MuJoCo C rollouts; asserts on its JSON."""
    script = _load_script("power_tau0")
    out = tmp_path / "p.json"
    script.main(
        [
            "--backend",
            "c",
            "--seeds",
            "2",
            "--updates",
            "1",
            "--rollouts",
            "3",
            "--horizon",
            "0.5",
            "--out",
            str(out),
        ]
    )
    rec = json.loads(out.read_text())
    assert rec["seeds"] == 2 and rec["updates"] == 1
    assert len(rec["first_success_update"]) == 2
    assert np.shape(rec["mean_policy"]["reward_exp"]) == (2, 2)
    assert 0.0 <= rec["fraction_success_within"] <= 1.0
    assert all(np.isfinite(np.asarray(rec["mean_policy"]["reward_lin"])).ravel())


@pytest.mark.slow
def test_power_tau0_script_tiny_mjx(tmp_path):
    """The jitted MJX path of the script (compiles the whole run: ~1 min here)."""
    script = _load_script("power_tau0")
    out = tmp_path / "p.json"
    script.main(
        [
            "--seeds",
            "2",
            "--updates",
            "2",
            "--rollouts",
            "4",
            "--horizon",
            "0.3",
            "--out",
            str(out),
        ]
    )
    rec = json.loads(out.read_text())
    assert np.shape(rec["mean_policy"]["distance_m"]) == (3, 2)
    assert not np.any(rec["mean_policy"]["diverged"])


@pytest.mark.slow
def test_vmap_and_map_batching_agree():
    """vmap over worlds (the GPU path) gives what lax.map gives (slow on a CPU)."""
    tasks = [BallInCup(horizon=0.1, batch_mode=m) for m in ("map", "vmap")]
    thetas = np.tile(tasks[0].demo_theta(), (2, 1))
    a, b = (t.rollout_info(thetas, [29.0, 43.0]) for t in tasks)
    np.testing.assert_allclose(a.ball_distance, b.ball_distance, atol=1e-5)
    np.testing.assert_allclose(a.sum_abs_vel, b.sum_abs_vel, rtol=1e-4)


def test_render_filmstrip_and_gif(task, tmp_path):
    from aicsm_jax import render

    qpos = np.repeat(np.asarray(task.initial_qpos(35.0))[None], 3, axis=0)
    qpos[1:, task._plan_qadr[0]] += [0.2, 0.4]
    try:
        frames = render.render_frames(
            task.mj_model, qpos, camera="side", width=64, height=48
        )
    except RuntimeError as err:
        pytest.skip(f"no offscreen OpenGL here: {err}")
    assert frames.shape == (3, 48, 64, 3) and frames.dtype == np.uint8
    assert np.abs(frames[0].astype(int) - frames[2]).sum() > 0  # the arm moved
    paths = render.render_trajectory(
        task.mj_model,
        qpos,
        0.01,
        gif_path=tmp_path / "a.gif",
        png_path=tmp_path / "a.png",
        fps=100.0,
        n_strip=3,
        camera="side",
        width=64,
        height=48,
    )
    from PIL import Image

    assert Image.open(paths["gif"]).n_frames == 3
    assert paths["png"].stat().st_size > 0
    with pytest.raises(ValueError):
        render.render_frames(task.mj_model, qpos[:, :3])
    with pytest.raises(ValueError):
        render.render_frames(task.mj_model, qpos, camera="nope")
