"""Basketball on the KUKA LWR4+ in MuJoCo MJX (thesis 4.2.2, rewards 5.2).

A shallow bowl (the ball holder) on the flange, a ball resting in it, and a
hoop at height ``HOOP_HEIGHT`` whose centre lies tau (the task parameter,
120..240 cm) in front of the robot base along +x. The policy is three
joint-space DMPs (thesis 3.1) of 20 kernels each for A2, A4, A6, the joints that
turn about the world y axis and so move the holder in one vertical plane (60
parameters; thesis 4.1.1 names A2, A3, A5 and 4.2.2 names joints 2, 3, 6: in the
usual A1..A7 numbering only A2, A4, A6 are parallel, so we take those). The
other joints are held at home (0) by their servos. The ball leaves the holder by
the arm's motion alone and flies freely.

Control (100 Hz, like ``ball_in_cup``): each control step the DMP point, clipped
to the joint range, becomes the servo targets ``q* + (kv / kp) qd*`` of A2, A4,
A6, so the position servo ``kp (ctrl - q) - kv qd`` acts as
``kp (q* - q) + kv (qd* - qd)`` (velocity feed-forward; tracking does not depend
on the gains). The feed-forward velocity is zeroed where the target is clipped.

Rewards (both forms from one rollout, ``base.rewards_from``):

* d: the distance between the ball's centre and the hoop centre where the ball
  first passes down through the hoop plane (z = HOOP_HEIGHT; linear
  interpolation between the two control steps that bracket the crossing); if it
  never does, its closest approach to the hoop centre before it first touches
  the floor (rolling on the floor does not count). The hoop is above the
  highest point the arm can carry the ball to (1.26 m), so the crossing is
  always in free flight. A DMP path outside the joint range is clipped and
  penalised: the reward's distance is ``d + LIMIT_PENALTY * e`` with e the
  largest excess over the range (rad), capped at WORST_DISTANCE (2 m, the
  value a diverged world gets), so no rollout scores below a diverged one
  (``RolloutResult.distance``; the uncapped d is ``BasketballInfo.ball_distance``).
* sum v: sum over the control steps (100 Hz) of the absolute joint velocities
  of all seven joints (rad/s), as measured.
* success: the first downward crossing is less than ``SUCCESS_RADIUS`` from the
  hoop centre (inside the hoop).

A world whose state turns NaN or explodes (joint speed > 100 rad/s, ball speed
> 100 m/s, ball more than 100 m from the base) or whose plan is not finite is
flagged ``diverged`` and gets ``base.WORST_REWARD_*`` with distance 2 m and no
success. (A violent but finite throw, e.g. a policy far outside the joint range,
is clipped and scored, not flagged.)

The stages (``arm_task``): ``plan`` (DMP -> clip -> servo targets), ``world``
(the hoop centre in metres, the per-world model field ``body_pos`` of the body
"hoop"), physics (MJX or MuJoCo C, ``physics``) and ``score`` (the reward terms
from the recorded qpos and qvel). The batch of worlds runs as one compiled call:
``aicsm_jax.batching.batch_map`` vmaps the model over the hoop position on a GPU
and ``lax.map``s on the CPU. MuJoCo C (``rollout_c``, ``inspect.simulate_c``,
``make_task(backend="c")``) runs the same plans: much faster on a CPU, the
reference of the MJX parity test, and the source of ``qpos_trajectory`` for
rendering.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax import dmp
from aicsm_jax._types import Array
from aicsm_jax.tasks import scene
from aicsm_jax.tasks.arm_task import ArmTask
from aicsm_jax.tasks.base import WORST_DISTANCE, RolloutResult, scored
from aicsm_jax.tasks.physics import Plan, Trajectory
from aicsm_jax.tasks.task_config import ArmConfig, resolve

WORLD_FILE = "basketball_world.xml"
TOOL_FILE = "basketball_tool.xml"
TOOL_BODY = "ball_holder"

HOOP_HEIGHT = 1.35  # m, hoop plane above the floor (the robot base's plane)
SUCCESS_RADIUS = 0.11  # m, inside the hoop's inner radius 0.1127 m
BALL_RADIUS = 0.035  # m
LANDED_HEIGHT = BALL_RADIUS + 0.01  # m, ball centre below this: on the floor
CONTROL_DT = 0.01  # s, DMP step, control and reward sampling period (100 Hz)
HORIZON = 2.0  # s, default episode: the 1.25 s throw and the ball's flight
SETTLE_TIME = 2.0  # s, the ball settles in the holder before t = 0 (MuJoCo C)
LIMIT_PENALTY = 0.5  # m per rad of joint-range excess added to d
MAX_JOINT_SPEED = 100.0  # rad/s, beyond it a world counts as diverged
MAX_BALL_SPEED = 100.0  # m/s, beyond it a world counts as diverged
MAX_BALL_RANGE = 100.0  # m from the base, beyond it a world counts as diverged

PLANAR_JOINTS = ("A2", "A4", "A6")

# The scripted demonstration: joint poses (A2, A4, A6 in rad) joined by
# minimum-jerk segments, at rest at every pose. A human-like overhead throw:
# hold the ball at shoulder height behind the body, draw it back and down (wind
# up), swing forward and up over the shoulder, stop in the follow-through. The
# holder decelerates at the end of the swing and the ball rolls out over its
# front rim. The throw falls about 23 cm short of the hoop at tau0 = 180 cm.
DEMO_START = (-0.3, -1.4, 1.7)
DEMO_WINDUP = (-0.45, -1.55, 1.9)
DEMO_END = (0.2, 0.0, 0.3)
DEMO_HOLD = 0.1  # s at the start pose
DEMO_WINDUP_TIME = 0.5  # s, start -> wind-up
DEMO_THROW_TIME = 0.5  # s, wind-up -> end
DEMO_REST = 0.15  # s at the end pose
DEMO_DURATION = DEMO_HOLD + DEMO_WINDUP_TIME + DEMO_THROW_TIME + DEMO_REST

# Largest change of the joint path (rad) one kernel's weight moves by, at one
# exploration std; see Basketball.exploration_std.
EXPLORATION_RAD = 0.005


class BasketballInfo(NamedTuple):
    """Everything one batch of rollouts measured; every field has shape (B,...)."""

    result: RolloutResult  # the fields the learners use
    ball_distance: Array  # (B,) d before the joint-limit penalty, m
    limit_excess: Array  # (B,) e: largest excess of the DMP over the range, rad
    sum_abs_vel: Array  # (B,) sum v of eqs. (41)/(44), rad/s
    crossed: Array  # (B,) bool: the ball passed down through the hoop plane
    crossing: Array  # (B, 3) where it first did (zeros if never), m


class BasketballWorld(NamedTuple):
    """One world's task parameter in SI units."""

    hoop: Array  # (3,) the hoop centre, m


class _Monitor(NamedTuple):
    """Running reward terms carried through the rollout (one world)."""

    prev_ball: Array  # (3,) ball centre at the previous control step, m
    crossed: Array  # () bool
    crossing: Array  # (3,) ball centre at the first downward crossing, m
    d_min: Array  # () closest approach to the hoop centre before landing, m
    landed: Array  # () bool: the ball has touched the floor
    sum_v: Array  # () sum of |joint velocities| so far, rad/s
    bad: Array  # () bool: non-finite or exploding state seen


def _minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Returns 10 s^3 - 15 s^4 + 6 s^5 for s clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def demo_trajectory(dt: float = CONTROL_DT) -> np.ndarray:
    """Returns the scripted demonstration, (T, 3) joint angles A2, A4, A6 in rad.

    Sampled every ``dt`` seconds from 0 to ``DEMO_DURATION``; at rest at both
    ends.
    """
    n = round(DEMO_DURATION / dt) + 1
    t = np.arange(n) * dt
    q0, qw, q1 = (np.asarray(p, float) for p in (DEMO_START, DEMO_WINDUP, DEMO_END))
    s_wind = _minimum_jerk((t - DEMO_HOLD) / DEMO_WINDUP_TIME)[:, None]
    s_throw = _minimum_jerk((t - DEMO_HOLD - DEMO_WINDUP_TIME) / DEMO_THROW_TIME)
    return q0 + (qw - q0) * s_wind + (q1 - qw) * s_throw[:, None]


def _monitor_init(ball0: Array, hoop: Array) -> _Monitor:
    dtype = ball0.dtype
    return _Monitor(
        prev_ball=ball0,
        crossed=jnp.zeros((), bool),
        crossing=jnp.zeros((3,), dtype),
        d_min=jnp.sqrt(jnp.sum((ball0 - hoop) ** 2)),
        landed=jnp.zeros((), bool),
        sum_v=jnp.zeros((), dtype),
        bad=jnp.zeros((), bool),
    )


def _monitor_step(
    mon: _Monitor, ball: Array, ball_vel: Array, qvel_arm: Array, hoop: Array
) -> _Monitor:
    """Folds one control step's observation into the running reward terms.

    Args:
      mon: running terms.
      ball: (3,) ball centre, m (world).
      ball_vel: (3,) its linear velocity, m/s.
      qvel_arm: (7,) joint velocities of A1..A7, rad/s.
      hoop: (3,) hoop centre, m.
    """
    h_prev = mon.prev_ball[2] - hoop[2]
    h = ball[2] - hoop[2]
    # First downward crossing of the hoop plane, before the ball has landed.
    down = (h_prev > 0) & (h <= 0) & ~mon.crossed & ~mon.landed
    s = h_prev / jnp.where(down, h_prev - h, 1.0)
    at_plane = mon.prev_ball + s * (ball - mon.prev_ball)
    dist = jnp.sqrt(jnp.sum((ball - hoop) ** 2))
    landed = mon.landed | (ball[2] < LANDED_HEIGHT)
    finite = (
        jnp.all(jnp.isfinite(ball))
        & jnp.all(jnp.isfinite(ball_vel))
        & jnp.all(jnp.isfinite(qvel_arm))
    )
    bad = (
        ~finite
        | (jnp.max(jnp.abs(qvel_arm)) > MAX_JOINT_SPEED)
        | (jnp.sqrt(jnp.sum(ball_vel**2)) > MAX_BALL_SPEED)
        | (jnp.sqrt(jnp.sum(ball**2)) > MAX_BALL_RANGE)
    )
    return _Monitor(
        prev_ball=ball,
        crossed=mon.crossed | down,
        crossing=jnp.where(down, at_plane, mon.crossing),
        d_min=jnp.where(landed, mon.d_min, jnp.minimum(mon.d_min, dist)),
        landed=landed,
        sum_v=mon.sum_v + jnp.sum(jnp.abs(qvel_arm)),
        bad=mon.bad | bad,
    )


def _finish(mon: _Monitor, hoop: Array, excess: Array, plan_ok: Array):
    """Returns the per-world BasketballInfo."""
    d_cross = jnp.sqrt(jnp.sum((mon.crossing - hoop) ** 2))
    ball_d = jnp.where(mon.crossed, d_cross, mon.d_min)
    distance = jnp.minimum(ball_d + LIMIT_PENALTY * excess, WORST_DISTANCE)
    success = mon.crossed & (d_cross < SUCCESS_RADIUS)
    result = scored(distance, mon.sum_v, mon.bad, plan_ok, success)
    diverged = result.diverged

    def safe(x):
        return jnp.where(diverged, jnp.zeros_like(x), x)

    return BasketballInfo(
        result=result,
        ball_distance=jnp.where(diverged, WORST_DISTANCE, ball_d),
        limit_excess=safe(excess),
        sum_abs_vel=safe(mon.sum_v),
        crossed=mon.crossed & ~diverged,
        crossing=safe(mon.crossing),
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class BasketballConfig(ArmConfig):
    """The basketball task's knobs: ``config.ArmConfig``'s, with the episode
    ``horizon`` 2 s by default (the throw and the ball's flight to the
    farthest hoop)."""

    horizon: float = HORIZON


def default_config() -> BasketballConfig:
    """The task as the thesis runs it (``BasketballConfig``'s defaults)."""
    return BasketballConfig()


class Basketball(ArmTask):
    """The basketball task (thesis 4.2.2) as a batched MJX rollout.

    Args:
      config: a ``BasketballConfig`` (None: ``default_config()``).
      overrides: fields of the config to replace (``Basketball(horizon=0.3)``).
    """

    name = "basketball"
    units = "cm"
    n_params = 60
    tau_low = 120.0
    tau_high = 240.0
    tau0 = 180.0
    plan_diagnostic = "limit_excess"  # simulate_c's name for the plan's excess

    def __init__(self, config: BasketballConfig | None = None, **overrides):
        cfg = resolve(config, default_config, overrides)
        m = scene.load_model(WORLD_FILE, TOOL_FILE, TOOL_BODY)
        self._setup_config(m, cfg, CONTROL_DT, PLANAR_JOINTS)
        self.tau_values = np.arange(120.0, 241.0, 10.0, dtype=np.float32)
        plan_j = self._plan_joints
        ball_j = m.joint("ball")
        self._ball_qadr = int(ball_j.qposadr[0])
        self._ball_vadr = int(ball_j.dofadr[0])
        self._hoop_body = m.body("hoop").id
        # hoop = along * tau_m + offset: plain arithmetic (numpy and JAX alike)
        self._hoop_along = np.array([1.0, 0.0, 0.0])
        self._hoop_offset = np.array([0.0, 0.0, HOOP_HEIGHT])
        self._q_low = m.jnt_range[plan_j, 0].copy()
        self._q_high = m.jnt_range[plan_j, 1].copy()

        self._fit_demo(demo_trajectory())
        self._sigma = self._exploration_std()
        self._set_home(np.asarray(self._dmp_params.y0, float))
        self._qpos0, self._qvel0 = self._settled_state(m)

        self._finish_setup()

    # ------------------------------------------------------------------ setup

    def _settled_state(self, m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) at t = 0: the arm at the demo's start, the ball at rest in it.

        The ball is dropped 1 mm above the holder's plate and settles for
        SETTLE_TIME under the servos (MuJoCo C): the servos sag by 1.6 mrad under
        the holder's weight, so the ball rolls 4 mm to the back rim and rests
        there after about 1.1 s. The velocities left (< 1e-4) are zeroed, so MJX
        and C start from the same state.
        """
        d = mujoco.MjData(m)
        d.qpos[self._plan_qadr] = np.asarray(self._dmp_params.y0, float)
        mujoco.mj_kinematics(m, d)
        site = d.site("holder_centre")
        axis = site.xmat.reshape(3, 3)[:, 2]
        b = self._ball_qadr
        d.qpos[b : b + 3] = site.xpos + axis * (BALL_RADIUS + 0.001)
        d.qpos[b + 3 : b + 7] = (1.0, 0.0, 0.0, 0.0)
        d.ctrl[:] = self._ctrl_home
        for _ in range(round(SETTLE_TIME / m.opt.timestep)):
            mujoco.mj_step(m, d)
        return d.qpos.copy(), np.zeros(m.nv)

    # ------------------------------------------------------------- the policy

    def exploration_std(self) -> np.ndarray:
        """(60,) PoWER exploration std per DMP weight.

        The DMP path is linear in its weights; the std of each weight is set so
        that one std moves its joint's path by at most EXPLORATION_RAD (rad) at
        any time, whatever the kernel's phase and the DoF's scale (g - y0).
        """
        return self._sigma.copy()

    def _exploration_std(self) -> np.ndarray:
        # Over the DMP's whole duration, not the (possibly shorter) horizon, so the
        # std does not depend on the horizon and no kernel has zero influence.
        n_full = round(HORIZON / CONTROL_DT)  # the default episode
        cfg_full = dataclasses.replace(self._dmp_cfg, n_steps=n_full)
        params = self._dmp_params

        def plan_full(th):
            return dmp.rollout(cfg_full, dmp.with_theta(params, th)).y

        jac = jax.jacfwd(plan_full)(jnp.asarray(self._theta_demo))
        jac = np.abs(np.asarray(jac)).max(axis=0)  # (3, 60): per DoF, per weight
        dof = np.repeat(np.arange(3), self._dmp_cfg.n_basis)
        influence = jac[dof, np.arange(self.n_params)]
        return (EXPLORATION_RAD / influence).astype(np.float32)

    def joint_plan(self, theta: Array) -> Array:
        """(n_control, 3) the DMP's joint path A2, A4, A6 for one theta, unclipped."""
        return self.dmp_path(theta)

    def _excess(self, y: Array) -> Array:
        lo = jnp.asarray(self._q_low, y.dtype)
        hi = jnp.asarray(self._q_high, y.dtype)
        return jnp.max(jnp.maximum(jnp.maximum(y - hi, lo - y), 0.0))

    def limit_excess(self, theta: Array) -> Array:
        """() the largest excess (rad) of one theta's DMP path over the joint range."""
        return self._excess(self.joint_plan(theta))

    def plan(self, theta: Array) -> Plan:
        """Servo targets for one theta and its path's joint-limit excess (rad)."""
        params = dmp.with_theta(self._dmp_params, theta)
        tr = dmp.rollout(self._dmp_cfg, params)
        finite = jnp.all(jnp.isfinite(tr.y)) & jnp.all(jnp.isfinite(tr.yd))
        y0 = jnp.asarray(self._dmp_params.y0, tr.y.dtype)
        y = jnp.where(finite, tr.y, y0)
        yd = jnp.where(finite, tr.yd, 0.0)
        lo = jnp.asarray(self._q_low, y.dtype)
        hi = jnp.asarray(self._q_high, y.dtype)
        inside = (y > lo) & (y < hi)
        ctrl = self.servo_targets(jnp.clip(y, lo, hi), jnp.where(inside, yd, 0.0))
        return Plan(ctrl, self._excess(y), finite)

    # ------------------------------------------------------------- the world

    def world(self, tau) -> BasketballWorld:
        """The hoop centre for a distance tau (cm), m (numpy or JAX)."""
        return BasketballWorld(
            hoop=self._hoop_along * self.to_si(tau) + self._hoop_offset
        )

    def model_fields(self, world: BasketballWorld) -> dict:
        """The hoop's body position."""
        return {"body_pos": (self._hoop_body, world.hoop)}

    def initial_state(self, world: BasketballWorld):
        """(qpos, qvel): the demo's start pose, the ball at rest in the holder."""
        return self._qpos0, self._qvel0  # the same for every hoop distance

    # ------------------------------------------------------------- the score

    def score(self, traj: Trajectory, world: BasketballWorld, plan: Plan):
        """BasketballInfo of one world from its recorded qpos and qvel."""
        b, bv = self._ball_qadr, self._ball_vadr
        hoop = world.hoop
        qpos, qvel = traj.qpos, traj.qvel
        mon0 = _monitor_init(jnp.asarray(self._qpos0[b : b + 3], qpos.dtype), hoop)
        arm_v = jnp.asarray(self._arm_vadr)

        def step(mon, obs):
            q, v = obs
            return _monitor_step(
                mon, q[b : b + 3], v[bv : bv + 3], v[arm_v], hoop
            ), None

        mon, _ = jax.lax.scan(step, mon0, (qpos, qvel))
        return _finish(mon, hoop, plan.diagnostic, plan.ok)
