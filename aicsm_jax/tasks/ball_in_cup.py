"""Ball-in-a-cup on the KUKA LWR4+ in MuJoCo MJX (thesis 4.2.1, rewards 5.2).

A cup on the flange, a ball on a string of length tau (the task parameter,
29..43 cm) tied to the cup's inner floor. The policy is two DMPs (thesis 3.1)
of 20 kernels each for the position of the cup's rim centre in the arm's
vertical plane (x and z here; the thesis calls them y and z), 40 parameters.
Each control step (100 Hz) the DMP point becomes joint targets for A2, A4, A6
by exact planar inverse kinematics that keeps the cup upright
(``planar_ik``); the other joints are held at home (0) by their servos.

Rewards (both forms from one rollout, ``base.rewards_from``):

* d (default ``reward_form="closest"``): the closest approach of the ball's
  centre to the rim centre over the episode. ``"first_crossing"`` takes the
  distance where the ball first passes down through the rim plane (linear
  interpolation between the two control steps that bracket the crossing),
  ``"kober_peters"`` where it last does; both fall back to the closest
  approach when it never does. docs/thesis_ambiguities.md ("which d") says
  why the default is the closest approach. A target outside the arm's
  workspace or joint limits is clamped (``planar_ik``) and its largest clamp
  distance e (m) is added: the reward's distance is ``d + e``
  (``RolloutResult.distance``), capped at 2 m, and a finite world's eq. (44)
  reward is never below a diverged world's (``cap_penalties``).
* sum v: sum over the control steps (100 Hz) of the absolute joint velocities
  of all seven joints (rad/s).
* success: the ball's centre is inside the cup (below the rim plane, above the
  floor, within the inner radius) at the end of the episode.

A world whose state turns NaN or explodes (joint speed > 100 rad/s, the ball
more than 0.5 m past the string's length) is flagged ``diverged`` and gets
``base.WORST_REWARD_*`` with distance 2 m and no success.

The stages (``arm_task``): ``plan`` (DMP -> IK -> servo targets), ``world``
(the string length in metres, the per-world model field ``tendon_range``, and
the hanging ball's initial state), physics (MJX or MuJoCo C, ``physics``) and
``score`` (the reward terms from the recorded sensordata and joint velocities).
The batch of worlds runs as one compiled call: ``aicsm_jax.batching.batch_map``
vmaps the model over the string length on a GPU and ``lax.map``s on the CPU.
MuJoCo C (``rollout_c``, ``make_task(backend="c")``, ``inspect.simulate_c``)
runs the same plans: much faster on a CPU, and the reference of the MJX parity
test. The task's knobs are ``BallInCupConfig`` (``default_config()``).

The distance d is one entry of ``REWARD_FORMS`` (``BallInCup(reward_form=...)``):
a function of the running terms and the recorded sensordata of the whole
episode. Another reading of d is another entry; the plan and the physics stay
as they are.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax import dmp
from aicsm_jax._types import Array
from aicsm_jax.tasks import planar_ik, scene
from aicsm_jax.tasks.arm_task import ArmTask, ids
from aicsm_jax.tasks.base import WORST_DISTANCE, RolloutResult, scored
from aicsm_jax.tasks.physics import Plan, Trajectory
from aicsm_jax.tasks.task_config import ArmConfig, resolve

WORLD_FILE = "ball_in_cup_world.xml"
TOOL_FILE = "ball_in_cup_tool.xml"
TOOL_BODY = "cup"

CUP_INNER_RADIUS = 0.045  # m, apothem of the octagonal wall
CUP_DEPTH = 0.09  # m, rim to inner floor
HOME_RIM = (0.35, 1.03)  # m, (x, z) of the rim centre at home
CONTROL_DT = 0.01  # s, DMP step, control and reward sampling period (100 Hz)
DEMO_DURATION = 2.5  # s, DMP duration: the demo's motion and its final rest
MAX_JOINT_SPEED = 100.0  # rad/s, beyond it a world counts as diverged
MAX_STRING_STRETCH = 0.5  # m past tau, beyond it a world counts as diverged
# Std of the normalised forcing (eq. 11, m) each kernel's weight adds under
# PoWER's exploration; see BallInCup.exploration_std (tuned in docs/scenes.md).
EXPLORATION_ACCEL = 1.5

PLANAR_JOINTS = ("A2", "A4", "A6")

# The scripted demonstration: via points (t s, dx m, dz m) of the rim centre
# relative to HOME_RIM, joined by a cubic spline that starts and ends at rest
# (a human-like throw): swing the cup back and a little down (0.3 s) so the
# ball swings forward, swing it forward and up (0.6 s), then forward and down
# (0.9 s) while the ball rises behind the cup, pull up and back under the ball
# (1.2 s), give way to catch it (1.5 s) and come to rest (1.8 s). The shape was
# found offline with MuJoCo C (a cross-entropy search for success around
# tau = 35 cm). The demo is that motion with every offset scaled by 0.98: of
# the scales 0.975, 0.980, ..., 0.995 the one that lands the ball closest to
# the rim centre at tau0 = 35 cm (2 mm; it catches at 35 cm only,
# docs/scenes.md), as the thesis's demonstration was recorded for tau0.
DEMO_VIA = (
    (0.0, 0.0, 0.0),
    (0.3, -0.2171, -0.0701),
    (0.6, 0.0663, 0.0903),
    (0.9, 0.2277, -0.1595),
    (1.2, -0.0528, 0.147),
    (1.5, -0.0183, 0.0682),
    (1.8, -0.1547, 0.122),
    (DEMO_DURATION, -0.1547, 0.122),
)


class BallInCupInfo(NamedTuple):
    """Everything one batch of rollouts measured; every field has shape (B,)."""

    result: RolloutResult  # the fields the learners use
    ball_distance: Array  # (B,) d before the workspace penalty, m
    ik_error: Array  # (B,) e: the largest workspace/limit clamp of the plan, m
    sum_abs_vel: Array  # (B,) sum v of eqs. (41)/(44), rad/s
    crossed: Array  # (B,) bool: the ball passed down through the rim plane


class BallInCupWorld(NamedTuple):
    """One world's task parameter in SI units."""

    string_length: Array  # () tau, m


class _Monitor(NamedTuple):
    """Running reward terms carried through the rollout (one world)."""

    prev_rel: Array  # (3,) ball minus rim centre at the previous control step, m
    prev_h: Array  # () its height above the rim plane, m
    crossed: Array  # () bool
    d_cross: Array  # () distance at the first downward crossing, m
    d_last: Array  # () distance at the latest downward crossing, m
    d_min: Array  # () closest approach so far, m
    sum_v: Array  # () sum of |joint velocities| so far, rad/s
    bad: Array  # () bool: non-finite or exploding state seen


def _clamped_cubic_spline(t_knots, y_knots, t):
    """Returns the cubic spline through (t_knots, y_knots) with zero end slopes.

    Args:
      t_knots: (K,) increasing knot times.
      y_knots: (K,) values.
      t: (T,) query times inside [t_knots[0], t_knots[-1]].
    """
    tk = np.asarray(t_knots, float)
    yk = np.asarray(y_knots, float)
    k = len(tk)
    h = np.diff(tk)
    # Tridiagonal system for the second derivatives m with y'(t0) = y'(tK) = 0.
    a = np.zeros((k, k))
    b = np.zeros(k)
    a[0, :2] = [2 * h[0], h[0]]
    b[0] = 6 * ((yk[1] - yk[0]) / h[0])
    a[-1, -2:] = [h[-1], 2 * h[-1]]
    b[-1] = -6 * ((yk[-1] - yk[-2]) / h[-1])
    for i in range(1, k - 1):
        a[i, i - 1 : i + 2] = [h[i - 1], 2 * (h[i - 1] + h[i]), h[i]]
        b[i] = 6 * ((yk[i + 1] - yk[i]) / h[i] - (yk[i] - yk[i - 1]) / h[i - 1])
    m = np.linalg.solve(a, b)
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, k - 2)
    dt = t - tk[i]
    hi = h[i]
    c1 = (yk[i + 1] - yk[i]) / hi - hi * (2 * m[i] + m[i + 1]) / 6
    return yk[i] + c1 * dt + m[i] / 2 * dt**2 + (m[i + 1] - m[i]) / (6 * hi) * dt**3


def demo_trajectory(via=DEMO_VIA, dt: float = CONTROL_DT) -> np.ndarray:
    """Returns the scripted demonstration, (T, 2) rim centre (x, z) in metres.

    Sampled every ``dt`` seconds from 0 to the last via point's time.
    """
    via = np.asarray(via, float)
    n = round(via[-1, 0] / dt) + 1
    t = np.arange(n) * dt
    x = _clamped_cubic_spline(via[:, 0], via[:, 1], t)
    z = _clamped_cubic_spline(via[:, 0], via[:, 2], t)
    return np.stack([HOME_RIM[0] + x, HOME_RIM[1] + z], axis=-1)


def _monitor_init(rel0: Array, h0: Array) -> _Monitor:
    return _Monitor(
        prev_rel=rel0,
        prev_h=h0,
        crossed=jnp.zeros((), bool),
        d_cross=jnp.zeros((), rel0.dtype),
        d_last=jnp.zeros((), rel0.dtype),
        d_min=jnp.sqrt(jnp.sum(rel0**2)),
        sum_v=jnp.zeros((), rel0.dtype),
        bad=jnp.zeros((), bool),
    )


def _monitor_step(mon: _Monitor, sens: Array, qvel_arm: Array, tau_m: Array):
    """Folds one control step's observation into the running reward terms.

    Args:
      mon: running terms.
      sens: (9,) sensordata: ball position, rim position, cup axis (world).
      qvel_arm: (7,) joint velocities of A1..A7, rad/s.
      tau_m: () string length, m.
    """
    rel = sens[0:3] - sens[3:6]
    axis = sens[6:9]
    h = jnp.dot(rel, axis)
    dist = jnp.sqrt(jnp.sum(rel**2))
    down_any = (mon.prev_h > 0) & (h <= 0)
    down = down_any & ~mon.crossed
    s = mon.prev_h / jnp.where(down_any, mon.prev_h - h, 1.0)
    d_here = jnp.sqrt(jnp.sum((mon.prev_rel + s * (rel - mon.prev_rel)) ** 2))
    speed = jnp.max(jnp.abs(qvel_arm))
    finite = jnp.all(jnp.isfinite(sens)) & jnp.all(jnp.isfinite(qvel_arm))
    bad = (
        ~finite
        | (speed > MAX_JOINT_SPEED)
        | (dist > tau_m + CUP_DEPTH + MAX_STRING_STRETCH)
    )
    return _Monitor(
        prev_rel=rel,
        prev_h=h,
        crossed=mon.crossed | down,
        d_cross=jnp.where(down, d_here, mon.d_cross),
        d_last=jnp.where(down_any, d_here, mon.d_last),
        d_min=jnp.minimum(mon.d_min, dist),
        sum_v=mon.sum_v + jnp.sum(jnp.abs(qvel_arm)),
        bad=mon.bad | bad,
    )


def _inside_cup(sens: Array) -> Array:
    """() bool: the ball's centre is inside the cup (from one sensordata row)."""
    rel = sens[0:3] - sens[3:6]
    axis = sens[6:9]
    h = jnp.dot(rel, axis)
    lateral = jnp.sqrt(jnp.sum((rel - h * axis) ** 2))
    return (h < 0) & (h > -CUP_DEPTH) & (lateral < CUP_INNER_RADIUS)


def _first_crossing(mon: _Monitor, sens: Array, world: BallInCupWorld):
    """d at the first downward rim crossing, else the closest approach (module doc).

    Returns (d (), crossed ()): the ball's distance, m, and whether it passed
    down through the rim plane.
    """
    del sens, world  # the running terms hold all this definition needs
    return jnp.where(mon.crossed, mon.d_cross, mon.d_min), mon.crossed


def _closest(mon: _Monitor, sens: Array, world: BallInCupWorld):
    """d: the ball's closest approach to the rim centre over the episode."""
    del sens, world
    return mon.d_min, mon.crossed


def _kober_peters(mon: _Monitor, sens: Array, world: BallInCupWorld):
    """d in the rim plane where the ball last passed down through it (Kober and
    Peters' reading, taken at the latest crossing), else the closest approach."""
    del sens, world
    return jnp.where(mon.crossed, mon.d_last, mon.d_min), mon.crossed


# Definitions of the ball's distance d: (running terms, recorded sensordata
# (T, 9), world) -> (d (), crossed ()), m; docs/thesis_ambiguities.md compares
# them ("which d").
REWARD_FORMS: dict[str, Callable] = {
    "first_crossing": _first_crossing,
    "closest": _closest,
    "kober_peters": _kober_peters,
}


def _finish(
    mon: _Monitor, ball_d, crossed, last_sens: Array, plan: Plan, cap: bool = False
):
    """Returns the per-world BallInCupInfo from the running terms and d."""
    ik_error = plan.diagnostic
    result = scored(
        ball_d + ik_error, mon.sum_v, mon.bad, plan.ok, _inside_cup(last_sens), cap
    )
    diverged = result.diverged

    def safe(x):
        return jnp.where(diverged, jnp.zeros_like(x), x)

    return BallInCupInfo(
        result=result,
        ball_distance=jnp.where(diverged, WORST_DISTANCE, ball_d),
        ik_error=safe(ik_error),
        sum_abs_vel=safe(mon.sum_v),
        crossed=crossed & ~diverged,
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class BallInCupConfig(ArmConfig):
    """The ball-in-a-cup task's knobs (``config.ArmConfig``'s and these).

    Attributes:
      horizon: simulated seconds per rollout; default the demo's 2.5 s.
      demo_via: via points (t s, dx m, dz m) of the demonstration's rim centre
        relative to ``HOME_RIM`` (default ``DEMO_VIA``); the last one's time
        is the DMP's duration.
      reward_form: the definition of d, a key of ``REWARD_FORMS``
        (docs/thesis_ambiguities.md, "which d").
      cap_penalties: cap the distance at 2 m and a finite world's eq. (44)
        reward at a diverged world's (``base.scored``).
    """

    horizon: float = DEMO_DURATION
    demo_via: tuple = DEMO_VIA
    reward_form: str = "closest"
    cap_penalties: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reward_form not in REWARD_FORMS:
            raise ValueError(
                f"reward_form must be one of {sorted(REWARD_FORMS)}, "
                f"got {self.reward_form!r}"
            )


def default_config() -> BallInCupConfig:
    """The task as the thesis runs it (``BallInCupConfig``'s defaults)."""
    return BallInCupConfig()


class BallInCup(ArmTask):
    """The ball-in-a-cup task (thesis 4.2.1) as a batched MJX rollout.

    Args:
      config: a ``BallInCupConfig`` (None: ``default_config()``).
      overrides: fields of the config to replace (``BallInCup(horizon=0.5)``).
    """

    name = "ball_in_cup"
    units = "cm"
    n_params = 40
    tau_low = 29.0
    tau_high = 43.0
    tau0 = 35.0
    plan_diagnostic = "ik_error"  # simulate_c's name for the plan's IK error
    render_camera = "side"  # camera of the world file (aicsm_jax.render)
    qpos_dt = CONTROL_DT  # s between the poses of qpos_trajectory

    def __init__(self, config: BallInCupConfig | None = None, **overrides):
        cfg = resolve(config, default_config, overrides)
        self.reward_form = cfg.reward_form
        self._distance = REWARD_FORMS[cfg.reward_form]
        self.cap_penalties = bool(cfg.cap_penalties)
        # A private copy: load_model is cached and shared by every task instance.
        m = copy.deepcopy(scene.load_model(WORLD_FILE, TOOL_FILE, TOOL_BODY))
        self._setup_config(m, cfg, CONTROL_DT, PLANAR_JOINTS)
        self.tau_values = np.arange(29.0, 44.0, dtype=np.float32)
        ball_j = ids(m, mujoco.mjtObj.mjOBJ_JOINT, ("ball_x", "ball_z"))
        ball_qadr = m.jnt_qposadr[ball_j]

        self.arm = self._planar_arm(m)
        self._fit_demo(demo_trajectory(cfg.demo_via))

        # Home pose: the plan's start (the DMP starts at rest at y0).
        home = planar_ik.inverse(self.arm, self._dmp_params.y0, 0.0)
        if not bool(home.reachable):
            raise ValueError(f"the demo's start {self._dmp_params.y0} is unreachable")
        q_home = np.zeros(m.nq)
        q_home[self._plan_qadr] = np.asarray(home.q, float)
        self._set_home(np.asarray(home.q, float))
        # The ball hangs at rest, string taut: its qpos is affine in tau. In
        # float32, the precision of the JAX plan, so MJX and C start alike.
        d = mujoco.MjData(m)
        d.qpos[:] = q_home
        mujoco.mj_kinematics(m, d)
        anchor = d.site("string_anchor").xpos.copy()
        ball_body = m.body("ball").pos.copy()
        q_anchor = q_home.astype(np.float32)  # the ball at the anchor (tau = 0)
        q_anchor[ball_qadr[0]] = np.float32(anchor[0] - ball_body[0])
        q_anchor[ball_qadr[1]] = np.float32(anchor[2] - ball_body[2])
        self._q_anchor = q_anchor
        self._q_per_length = np.zeros(m.nq, np.float32)  # it hangs tau below
        self._q_per_length[ball_qadr[1]] = 1.0
        self._finish_setup()

    # ------------------------------------------------------------------ setup

    @staticmethod
    def _planar_arm(m: mujoco.MjModel) -> planar_ik.PlanarArm:
        """The planar A2-A4-A6 chain measured from the compiled model."""
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        jnt = mujoco.mjtObj.mjOBJ_JOINT
        jid = ids(m, jnt, PLANAR_JOINTS)
        pts = d.xanchor[jid]
        rim = d.site("cup_rim").xpos
        lengths = (
            float(np.linalg.norm(pts[1] - pts[0])),
            float(np.linalg.norm(pts[2] - pts[1])),
            float(np.linalg.norm(rim - pts[2])),
        )
        lo = tuple(float(v) for v in m.jnt_range[jid, 0])
        hi = tuple(float(v) for v in m.jnt_range[jid, 1])
        return planar_ik.PlanarArm(
            base=(float(pts[0, 0]), float(pts[0, 2])),
            lengths=lengths,
            q_low=lo,
            q_high=hi,
            elbow=1,
        )

    # ------------------------------------------------------------- the policy

    def exploration_std(self) -> np.ndarray:
        """(40,) PoWER exploration std per DMP weight.

        The forcing term is (mix of weights) * phase * (g - y0) (eq. 11): the
        same change of the cup's path needs a weight change proportional to
        1 / (x(c_i) |g - y0|). The std is set so every kernel perturbs the
        normalised acceleration by the same amount.
        """
        c, _ = dmp.basis_centres_widths(self._dmp_cfg)
        s = np.abs(
            np.asarray(
                dmp.forcing_scale(
                    self._dmp_cfg, self._dmp_params.y0, self._dmp_params.goal
                )
            )
        )
        std = EXPLORATION_ACCEL / (c[None, :] * s[:, None])
        return std.reshape(-1).astype(np.float32)

    def cup_plan(self, theta: Array) -> Array:
        """(n_control, 2) the DMP's rim-centre path (x, z) for one theta, metres."""
        return self.dmp_path(theta)

    def plan(self, theta: Array) -> Plan:
        """Servo targets for one theta and the IK error of its path."""
        return self._plan_from_path(self.cup_plan(theta))

    def _plan_from_path(self, y: Array) -> Plan:
        """Servo targets for a rim path y (T, 2) and its IK error (m)."""
        finite = jnp.all(jnp.isfinite(y))
        y = jnp.where(finite, y, jnp.asarray(self._dmp_params.y0, y.dtype))
        ik = jax.vmap(planar_ik.inverse, in_axes=(None, 0, None))(self.arm, y, 0.0)
        q = ik.q  # (T, 3)
        ctrl = self.servo_targets(q, jnp.gradient(q, CONTROL_DT, axis=0))
        ik_error = jnp.max(ik.pos_error)
        return Plan(ctrl, ik_error, finite & jnp.isfinite(ik_error))

    # ------------------------------------------------------------- the world

    def world(self, tau) -> BallInCupWorld:
        """The string length of tau (cm) in metres (numpy or JAX)."""
        return BallInCupWorld(string_length=self.to_si(tau))

    def model_fields(self, world: BallInCupWorld) -> dict:
        """The string's length is the upper limit of its tendon's range."""
        return {"tendon_range": ((0, 1), world.string_length)}

    def initial_state(self, world: BallInCupWorld):
        """(qpos (nq,), qvel (nv,)): the arm at home, the ball hanging at rest on
        a taut string (the dtype of the string length, float32 in the plan)."""
        qpos = self._q_anchor - self._q_per_length * world.string_length
        return qpos, np.zeros(self.mj_model.nv, np.float32)

    # ------------------------------------------------------------- the score

    def score(self, traj: Trajectory, world: BallInCupWorld, plan: Plan):
        """BallInCupInfo of one world from its recorded sensordata and qvel."""
        sens = traj.sensordata
        qvel_arm = traj.qvel[:, self._arm_vadr]
        tau_m = world.string_length
        # Sensors at t = 0 need one forward pass; the hanging ball is below the
        # rim, so start the monitor from the analytic rest state instead.
        rel0 = jnp.array([0.0, 0.0, -(CUP_DEPTH + tau_m)], sens.dtype)
        mon0 = _monitor_init(rel0, rel0[2])

        def step(mon, obs):
            return _monitor_step(mon, obs[0], obs[1], tau_m), None

        mon, _ = jax.lax.scan(step, mon0, (sens, qvel_arm))
        ball_d, crossed = self._distance(mon, sens, world)
        return _finish(mon, ball_d, crossed, sens[-1], plan, self.cap_penalties)
