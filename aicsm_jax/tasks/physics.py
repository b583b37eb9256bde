"""The physics stage of an arm task: MuJoCo MJX or MuJoCo C behind one interface.

An arm task (``arm_task.ArmTask``) evaluates a policy in three stages:

    plan(theta)                  -> Plan          pure JAX: DMP, IK, servo targets
    physics(ctrl, world)         -> Trajectory    MJX (traced) or MuJoCo C (numpy)
    score(trajectory, world, plan) -> info        pure JAX: rewards, success

``world = task.world(tau)`` is the task parameter in SI units (the one place a
task converts its units); ``task.model_fields(world)`` names the per-world model
fields it sets and ``task.initial_state(world)`` the state at t = 0. Both are
written with plain arithmetic and indexing, so the same function runs on JAX
arrays (MJX) and on numpy arrays (MuJoCo C, whose callback must not call JAX).

A physics stage returns the state after every control period (each control is
held for ``n_substeps`` physics steps) and knows nothing of rewards: a new way
to score the same motion is a new ``score``, and a new simulator is a new class
with the ``run`` of these two. MuJoCo Warp runs inside ``MJXPhysics``
(``impl="warp"``), behind MJX's own API.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax._mjx import mjx
from aicsm_jax._types import Array
from aicsm_jax.tasks.c_rollout import FULLPHYSICS, CRollout, LRUCache

# Per-world model fields: field name -> (index into the field, value).
ModelFields = dict


class Plan(NamedTuple):
    """A policy's servo targets and what the plan measured (one world)."""

    ctrl: Array  # (T, nu) actuator targets, one per control period
    diagnostic: Array  # () the task's plan diagnostic (IK error m, limit excess rad)
    ok: Array  # () bool: the plan is finite


class Trajectory(NamedTuple):
    """The state after every control period (one world: (T, n); a batch: (B, T, n))."""

    qpos: Array  # (T, nq)
    qvel: Array  # (T, nv)
    sensordata: Array  # (T, nsensordata)


# MJX-Warp's capacities per world for these scenes where the task names none.
# MuJoCo C over the demo and 300 noisy policies (scripts/scene_capacity.py,
# docs/scenes.md): ball-in-a-cup at most 2 contacts and 8 constraint rows at
# once, basketball 4 and 16. Four times the larger is the default headroom.
WARP_CAPACITY = {"nconmax": 16, "njmax": 64}
# The shared contact buffer holds nconmax contacts for at least this many worlds
# (16 x 32,768 contacts, about 100 MB): a 1,024-seed study of two learners
# simulates 51,200 worlds per call, with at most 4 contacts each (204,800).
WARP_MIN_WORLDS = 32_768


def warp_overflow_masks() -> tuple[int, int]:
    """MuJoCo Warp's ``OverflowType`` bits, split: (broken, solver limit).

    ``ITERATIONS`` and ``LS_ITERATIONS`` say only that the solver or its line
    search stopped at its iteration limit, as MuJoCo C's also does with these
    scenes' ``iterations="4"``: the state is still the solver's answer. Every
    other bit (``NEFC``, ``BROADPHASE``, ``NARROWPHASE``, ... and any bit a
    later release adds) says a buffer ran out, so that world's physics is
    wrong from that step on.
    """
    from mujoco.mjx.third_party.mujoco_warp import OverflowType

    limit = int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
    return ~limit, limit


def warp_world_broken(bits: Array, broken_mask: int) -> Array:
    """True where a world's ``OverflowType`` bits (any shape) mark a buffer
    overflow, not a solver iteration limit (``warp_overflow_masks``)."""
    return (jnp.asarray(bits) & broken_mask) != 0


def warp_quiet(model):
    """An MJX-Warp model that prints no overflow warnings.

    MuJoCo Warp prints a line for every world and step that reaches a limit
    (597,818 lines, about 100 MB, in one 1,024-seed study on an H200), most of
    them the harmless iteration limit; a world that really overflows gets NaN
    states (``MJXPhysics.run``), which the studies count and report as
    diverged rollouts instead.
    """
    opt_impl = model.opt._impl.replace(warn_overflow=0)
    return model.replace(opt=model.opt.replace(_impl=opt_impl))


def warp_cold_start(model):
    """An MJX-Warp model whose Newton solver starts from the smooth acceleration.

    MuJoCo C (and MJX-JAX) start each solve from whichever of the previous
    step's acceleration (the warm start) and the unconstrained one has the
    lower cost; MuJoCo Warp starts from the warm start whenever there is a
    constraint. On the ball-in-a-cup demo at 37 cm the warm start is the worse
    one when the ball strikes the rim (physics step 496, t = 0.992 s): from it
    MuJoCo Warp needs 5 Newton iterations where the scene allows 4, stops
    short, and the ball leaves the rim 4.6 cm/s off (15.6 mm from MuJoCo C's
    by 1.24 s, against a tolerance of 5 mm). From the smooth acceleration,
    MuJoCo C's choice there, it converges in 3 (0.019 mm over the episode).
    Warp's ``DisableBit.WARMSTART`` is set on the MJX model only: the MjModel
    (MuJoCo C, MJX-JAX) keeps its warm start (docs/scenes.md, "MJX-Warp
    against MuJoCo C").
    """
    flags = model.opt.disableflags | mjx.DisableBit.WARMSTART
    return model.replace(opt=model.opt.replace(disableflags=flags))


def warp_available() -> str | None:
    """None where MJX-Warp can run here, else the reason it cannot (one line)."""
    try:
        import warp  # noqa: F401
    except ImportError as e:  # pragma: no cover - depends on the machine
        return f"warp-lang is not installed ({e}): pip install 'aicsm-jax[warp]'"
    if jax.default_backend() != "gpu":
        return f"MJX-Warp needs an NVIDIA GPU; JAX runs on {jax.default_backend()}"
    return None


class MJXPhysics:
    """MuJoCo MJX in the JAX program: pure, jittable, one world per call.

    With ``impl="warp"`` the steps are MuJoCo Warp's (through MJX's API; an
    NVIDIA GPU and warp-lang are needed). Its contact buffer is shared by all
    worlds of a batch, so the batch size must be known before tracing:
    ``reserve(n_worlds)`` sizes it (``ArmTask.evaluate_record`` calls it).

    Args:
      mj_model: the scene (its solver options included).
      n_substeps: physics steps per control period.
      scan_unroll: ``unroll`` of the substep scan (``scene.PHYSICS_KEYS``).
      impl: "jax" (MJX-JAX) or "warp" (MJX-Warp).
      graph_mode: MJX-Warp's CUDA graph mode ("jax", "warp", "warp_staged");
        None for MJX's default.
      nconmax, njmax: MJX-Warp's contact and constraint capacities per world
        (``WARP_CAPACITY`` where None).
    """

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        n_substeps: int,
        scan_unroll=1,
        impl: str = "jax",
        graph_mode: str | None = None,
        nconmax: int | None = None,
        njmax: int | None = None,
    ):
        self.mj_model = mj_model
        self.impl = impl
        self.n_substeps = int(n_substeps)
        self.scan_unroll = int(scan_unroll)
        self.nconmax = int(nconmax or WARP_CAPACITY["nconmax"])
        self.njmax = int(njmax or WARP_CAPACITY["njmax"])
        self._n_worlds = 0
        if impl == "warp":
            why = warp_available()
            if why is not None:
                raise ValueError(f"physics impl 'warp' cannot run here: {why}")
            kw = {}
            if graph_mode is not None:
                from mujoco.mjx.warp import types as mjxw_types

                kw["graph_mode"] = getattr(mjxw_types.GraphMode, graph_mode.upper())
            self.model = warp_cold_start(
                warp_quiet(mjx.put_model(mj_model, impl="warp", **kw))
            )
            self._broken_mask, _ = warp_overflow_masks()
            self.data0 = None
            self.reserve(1)
        else:
            self.model = mjx.put_model(mj_model)
            self.data0 = mjx.make_data(self.model)

    def reserve(self, n_worlds: int) -> None:
        """Sizes MJX-Warp's shared contact buffer for ``n_worlds`` worlds, at
        least ``WARP_MIN_WORLDS`` (no-op for MJX-JAX, or where it is large
        enough already). Under an outer ``vmap`` (seeds) the worlds of a call
        are more than its traced batch shows; the floor covers those studies,
        and a world that still overflows is flagged (``run``)."""
        n_worlds = max(int(n_worlds), WARP_MIN_WORLDS)
        if self.impl != "warp" or n_worlds <= self._n_worlds:
            return
        self._n_worlds = n_worlds
        self.data0 = mjx.make_data(
            self.mj_model,
            impl="warp",
            naconmax=self.nconmax * self._n_worlds,
            njmax=self.njmax,
        )

    def run(self, ctrl: Array, fields: ModelFields, qpos0, qvel0) -> Trajectory:
        """Rolls out ctrl (T, nu) in the scene with ``fields`` set, from (qpos0,
        qvel0)."""
        mx = self.model.replace(
            **{k: getattr(self.model, k).at[i].set(v) for k, (i, v) in fields.items()}
        )
        d0 = self.data0.replace(
            qpos=jnp.asarray(qpos0, ctrl.dtype),
            qvel=jnp.asarray(qvel0, ctrl.dtype),
            ctrl=ctrl[0],
        )

        warp = self.impl == "warp"

        def substep(carry, _):
            d, bad = carry
            d = mjx.step(mx, d)
            if warp:  # a buffer overflowed: not the solver's iteration limit
                bad = bad | jnp.any(
                    warp_world_broken(d._impl.overflow, self._broken_mask)
                )
            return (d, bad), None

        def control_step(carry, u):
            d, bad = carry
            (d, bad), _ = jax.lax.scan(
                substep,
                (d.replace(ctrl=u), bad),
                None,
                length=self.n_substeps,
                unroll=self.scan_unroll,
            )
            return (d, bad), Trajectory(d.qpos, d.qvel, d.sensordata)

        (_, bad), traj = jax.lax.scan(control_step, (d0, jnp.asarray(False)), ctrl)
        if warp:
            # Its physics is wrong from that step on: NaN states, never a result
            # that looks valid (the tasks score a non-finite state as a failure).
            traj = jax.tree.map(lambda x: jnp.where(bad, jnp.nan, x), traj)
        return traj


class CPhysics:
    """MuJoCo C (``mujoco.rollout`` on a thread pool) of a task's scene.

    ``simulate`` is numpy and MuJoCo C only (it runs inside a
    ``jax.pure_callback``, where calling JAX can deadlock on the CPU); ``run``
    is that callback, pure to JAX. Models and initial states are built once per
    task parameter (rounded to 1e-4 task units, LRU-cached): the model fields
    from ``world(float(tau))`` (float64, as MuJoCo C holds them), the initial
    state from ``world(np.float32(tau))`` (float32, as the JAX plan computes it,
    so MJX and MuJoCo C start from the same state).

    Args:
      mj_model: the scene.
      n_substeps: physics steps per control period.
      world, model_fields, initial_state: the task's functions (module doc).
      tau_dim: 0 for a scalar task parameter (taus (B,)), k for a vector one
        (taus (B, k); the cache key is then a tuple).
    """

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        n_substeps: int,
        world: Callable,
        model_fields: Callable,
        initial_state: Callable,
        tau_dim: int = 0,
    ):
        self.mj_model = mj_model
        self._tau_shape = (int(tau_dim),) if tau_dim else ()
        self._world = world
        self._model_fields = model_fields
        self._initial_state = initial_state
        self.models = LRUCache()
        self.rollout = CRollout(n_substeps, self.model, self._state0)

    def model(self, tau: float) -> mujoco.MjModel:
        """The MjModel for tau (task units), with the task's per-world fields set."""
        return self.models.get_or_make(CRollout.key(tau), self._build_model)

    def _build_model(self, tau: float) -> mujoco.MjModel:
        m = copy.deepcopy(self.mj_model)
        tau = np.asarray(tau, float) if self._tau_shape else float(tau)
        for name, (i, v) in self._model_fields(self._world(tau)).items():
            getattr(m, name)[i] = v
        return m

    def _state0(self, tau: float) -> np.ndarray:
        m = self.model(tau)
        d = mujoco.MjData(m)
        tau32 = np.asarray(tau, np.float32) if self._tau_shape else np.float32(tau)
        qpos, qvel = self._initial_state(self._world(tau32))
        d.qpos[:] = np.asarray(qpos, float)
        d.qvel[:] = np.asarray(qvel, float)
        state = np.empty(mujoco.mj_stateSize(m, FULLPHYSICS))
        mujoco.mj_getState(m, d, state, FULLPHYSICS)
        return state

    def simulate(self, ctrl, taus, n_threads: int | None = None) -> Trajectory:
        """Numpy in, numpy out (float64): ctrl (B, T, nu), taus (B,) or (B, k)."""
        state, sens = self.rollout.run(ctrl, taus, n_threads)
        nq, nv = self.mj_model.nq, self.mj_model.nv
        return Trajectory(
            state[..., 1 : 1 + nq], state[..., 1 + nq : 1 + nq + nv], sens
        )

    def _callback(self, ctrl, taus) -> Trajectory:
        """``simulate`` for any leading batch shape, float32 (no JAX call)."""
        ctrl = np.asarray(ctrl)
        taus = np.asarray(taus)
        lead = taus.shape[: taus.ndim - len(self._tau_shape)]
        out = self.simulate(
            ctrl.reshape(-1, *ctrl.shape[-2:]), taus.reshape(-1, *self._tau_shape)
        )
        return Trajectory(
            *(
                np.ascontiguousarray(x, np.float32).reshape(*lead, *x.shape[1:])
                for x in out
            )
        )

    def run(self, ctrl: Array, taus: Array) -> Trajectory:
        """Pure (to JAX): ctrl (B, T, nu), taus (B,) or (B, k) -> Trajectory (B, T,
        ...).

        Under ``vmap`` the batch reaches MuJoCo C as one call.
        """
        m = self.mj_model
        T = ctrl.shape[-2]
        shapes = Trajectory(
            *(
                jax.ShapeDtypeStruct((*ctrl.shape[:-2], T, n), jnp.float32)
                for n in (m.nq, m.nv, m.nsensordata)
            )
        )
        return jax.pure_callback(
            self._callback, shapes, ctrl, taus, vmap_method="broadcast_all"
        )
