"""What the two LWR4+ tasks share: setup, the batched front doors, the C path.

A subclass provides the physics of one world and its scoring:

- ``_one_world(theta, tau, record=False) -> info`` (MJX, pure);
- ``_plan(theta) -> (ctrl (T, nu), diagnostic (), finite ())``: servo targets
  and a plan diagnostic named by ``plan_diagnostic`` (the IK error or the
  joint-limit excess), which ``simulate_c`` returns under that name;
- ``_score_recorded(*recorded, tau, diagnostic, finite) -> info`` to score a
  MuJoCo C run from ``_recorded(out)``, the arrays it needs of what
  ``simulate_ctrl_c`` returned, whose trailing sizes ``_recorded_dims()`` gives;
- ``_build_c_model(tau) -> MjModel`` (``c_model`` caches it) and
  ``_initial_qpos_qvel_c(tau) -> (qpos, qvel or None)`` in numpy (it runs
  inside the C backend's callback, where JAX must not be called).
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax import batching
from aicsm_jax._mjx import mjx
from aicsm_jax._types import Array
from aicsm_jax.tasks import scene
from aicsm_jax.tasks.base import RolloutResult, check_inputs
from aicsm_jax.tasks.c_rollout import FULLPHYSICS, CRollout, LRUCache


def ids(m: mujoco.MjModel, kind, names) -> np.ndarray:
    """The ids of the named objects of one kind."""
    return np.array([mujoco.mj_name2id(m, kind, n) for n in names])


class ArmTask:
    """Base of :class:`BallInCup` and :class:`Basketball` (see module doc)."""

    plan_diagnostic = "plan_diagnostic"

    def _setup(
        self,
        m: mujoco.MjModel,
        horizon: float,
        control_dt: float,
        batch_mode: batching.BatchMode,
        map_batch_size: int | None,
        planar_joints: tuple[str, ...],
        physics: dict | None = None,
    ) -> None:
        """Checks the options and reads what both tasks need from the model.

        ``physics`` overrides solver options of the scene (``scene.PHYSICS_KEYS``)
        for MJX and MuJoCo C alike; ``m`` is copied first when it is given.
        """
        if not (np.isfinite(horizon) and horizon >= 2 * control_dt):
            raise ValueError(f"horizon must be >= {2 * control_dt} s, got {horizon}")
        batching.resolve(batch_mode)  # raises on a bad mode
        self.physics = scene.check_physics(physics)
        if self.physics:
            m = copy.deepcopy(m)  # load_model's models are cached and shared
            scene.apply_physics(m, self.physics)
        self._scan_unroll = int(self.physics.get("scan_unroll", 1))
        self.horizon = float(horizon)
        self.batch_mode = batch_mode
        self.map_batch_size = map_batch_size
        self.n_control = round(horizon / control_dt)
        self.mj_model = m
        self.n_substeps = round(control_dt / m.opt.timestep)
        if abs(self.n_substeps * m.opt.timestep - control_dt) > 1e-9:
            raise ValueError(
                f"the control period {control_dt} s must be a multiple of the "
                f"timestep {m.opt.timestep} s"
            )
        jnt = mujoco.mjtObj.mjOBJ_JOINT
        arm_j = ids(m, jnt, scene.ARM_JOINTS)
        plan_j = ids(m, jnt, planar_joints)
        self._arm_qadr = m.jnt_qposadr[arm_j]
        self._arm_vadr = m.jnt_dofadr[arm_j]
        self._plan_joints = plan_j
        self._plan_qadr = m.jnt_qposadr[plan_j]
        act = ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, planar_joints)
        self._plan_act = act
        # Position servo: force = kp (ctrl - q) - kv qd. Commanding
        # q* + (kv / kp) qd* turns it into kp (q* - q) + kv (qd* - qd): velocity
        # feed-forward, so the arm follows the plan without a velocity lag.
        kp = m.actuator_gainprm[act, 0]
        kv = -m.actuator_biasprm[act, 2]
        self._kv_over_kp = kv / kp
        self._c_models = LRUCache()
        self._c_sim: CRollout | None = None

    def _finish_setup(self) -> None:
        """Builds the MJX model and the jitted entry points (after the subclass)."""
        self._mjx_model = mjx.put_model(self.mj_model)
        self._mjx_data0 = mjx.make_data(self._mjx_model)
        self._info_jit = jax.jit(self.evaluate_info)
        self._plan_batch = jax.jit(jax.vmap(self._plan))
        self._score_batch = jax.jit(jax.vmap(self._score_recorded))

    # -------------------------------------------------------------- MJX path

    def evaluate_info(self, thetas: Array, taus: Array):
        """Pure, jittable: (B, P) policies and (B,) task parameters -> info."""
        return batching.batch_map(
            lambda xs: self._one_world(*xs),
            (thetas, taus),
            self.batch_mode,
            self.map_batch_size,
        )

    def evaluate(self, thetas: Array, taus: Array) -> RolloutResult:
        """Pure, jittable: (B, P) policies, (B,) task parameters -> result.

        One compiled call for the whole batch. Inputs are not checked (use
        ``rollout``): a tau outside the task's range (e.g. -10 cm) is simulated
        and scored as given, and may report success.
        """
        return self.evaluate_info(thetas, taus).result

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager: checks shapes and ranges (ValueError), then runs ``evaluate``."""
        return self.rollout_info(thetas, taus).result

    def rollout_info(self, thetas, taus):
        """Eager ``evaluate_info`` with the checks of ``rollout``."""
        thetas, taus = check_inputs(self, thetas, taus)
        return self._info_jit(jnp.asarray(thetas), jnp.asarray(taus))

    # --------------------------------------------------------- MuJoCo C path

    def _c_rollout(self) -> CRollout:
        if self._c_sim is None:
            self._c_sim = CRollout(self.n_substeps, self.c_model, self._initial_state_c)
        return self._c_sim

    def c_model(self, tau_cm: float) -> mujoco.MjModel:
        """A MuJoCo C model for tau (task units); cached per rounded tau (LRU)."""
        return self._c_models.get_or_make(CRollout.key(tau_cm), self._build_c_model)

    def _initial_state_c(self, tau_cm: float) -> np.ndarray:
        m = self.c_model(tau_cm)
        d = mujoco.MjData(m)
        qpos, qvel = self._initial_qpos_qvel_c(tau_cm)
        d.qpos[:] = qpos
        if qvel is not None:
            d.qvel[:] = qvel
        state = np.empty(mujoco.mj_stateSize(m, FULLPHYSICS))
        mujoco.mj_getState(m, d, state, FULLPHYSICS)
        return state

    def initial_state_c(self, tau_cm: float) -> np.ndarray:
        """The full-physics MuJoCo state at t = 0 for tau (a copy of the cached one)."""
        return self._c_rollout().state0(tau_cm).copy()

    def controls(self, thetas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Control sequences of a batch: ctrl (B, T, nu), diagnostic (B,), finite (B,)."""
        thetas, _ = check_inputs(self, thetas, self.tau0)
        ctrl, diag, ok = self._plan_batch(jnp.asarray(thetas))
        return np.asarray(ctrl, float), np.asarray(diag), np.asarray(ok)

    def simulate_c(self, thetas, taus, n_threads: int | None = None) -> dict:
        """MuJoCo C rollouts (``mujoco.rollout``) of the same plans as ``evaluate``.

        Returns the numpy arrays of ``simulate_ctrl_c`` per control step plus
        the plan's diagnostic (named ``plan_diagnostic``) and ``plan_ok`` (B,).
        """
        thetas, taus = check_inputs(self, thetas, taus)
        ctrl, diag, ok = self.controls(thetas)
        out = self.simulate_ctrl_c(ctrl, taus, n_threads)
        return dict(out, **{self.plan_diagnostic: diag}, plan_ok=ok)

    def rollout_info_c(self, thetas, taus):
        """Like ``rollout_info`` but simulated by MuJoCo C (fast on a CPU)."""
        thetas, taus = check_inputs(self, thetas, taus)
        ctrl, diag, ok = self.controls(thetas)
        recorded = self.physics_c(ctrl, taus)
        return self._score_batch(
            *recorded, jnp.asarray(taus), jnp.asarray(diag), jnp.asarray(ok)
        )

    def physics_c(self, ctrl, taus) -> tuple[np.ndarray, ...]:
        """MuJoCo C only (numpy in, numpy out, no JAX call): the recorded arrays
        ``_score_recorded`` needs, float32, for ctrl (..., T, nu) and taus (...)."""
        ctrl = np.asarray(ctrl)
        taus = np.asarray(taus)
        lead = taus.shape
        out = self.simulate_ctrl_c(ctrl.reshape(-1, *ctrl.shape[-2:]), taus.reshape(-1))
        return tuple(
            np.ascontiguousarray(x, np.float32).reshape(*lead, *x.shape[1:])
            for x in self._recorded(out)
        )

    def rollout_c(self, thetas, taus) -> RolloutResult:
        """Like ``rollout`` but simulated by MuJoCo C."""
        return self.rollout_info_c(thetas, taus).result
