"""MJX-Warp's overflow verdict, checked on the CPU (no GPU needed).

MuJoCo Warp sets ``OverflowType`` bits in ``d._impl.overflow``; only the
buffer bits mean a broken world. The iteration bits say the solver stopped at
its iteration limit, which MuJoCo C's solver also does with these scenes.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang carries MuJoCo Warp's OverflowType")
from mujoco.mjx.third_party.mujoco_warp import OverflowType as O  # noqa: E402

from aicsm_jax.tasks import physics  # noqa: E402

BROKEN, LIMIT = physics.warp_overflow_masks()
CAPACITY = [
    O.NEFC,
    O.NJMAX_NNZ,
    O.BROADPHASE,
    O.NARROWPHASE,
    O.CCD,
    O.HFIELD,
    O.CONTACT_MATCH,
    O.NVMAX,
    O.EPA_HORIZON,
    O.TACTILE,
]


@pytest.mark.parametrize(
    "bits",
    [O.NONE, O.ITERATIONS, O.LS_ITERATIONS, O.ITERATIONS | O.LS_ITERATIONS],
    ids=["none", "iterations", "ls_iterations", "both_limits"],
)
def test_a_solver_iteration_limit_is_not_a_broken_world(bits):
    assert not bool(physics.warp_world_broken(jnp.int32(int(bits)), BROKEN))


@pytest.mark.parametrize("bit", CAPACITY, ids=lambda b: b.name)
def test_every_capacity_bit_is_a_broken_world_alone_and_with_the_limits(bit):
    for extra in (0, int(O.ITERATIONS), int(O.ITERATIONS | O.LS_ITERATIONS)):
        assert bool(physics.warp_world_broken(jnp.int32(int(bit) | extra), BROKEN))


def test_a_bit_of_a_later_release_counts_as_broken():
    """Unknown bits are read as a buffer overflow: never physics that looks
    valid and is not."""
    assert bool(physics.warp_world_broken(jnp.int32(1 << 20), BROKEN))


def test_the_masks_split_the_enum_exactly():
    assert int(O.ITERATIONS | O.LS_ITERATIONS) == LIMIT
    assert (int(O.ALL) & BROKEN) == int(O.ALL) & ~LIMIT
    assert (BROKEN & LIMIT) == 0


def test_the_verdict_batches_and_jits_like_the_rollout_uses_it():
    """At 37 cm the probe on an H200 saw only bit 512 (ITERATIONS), on 754 of
    1,250 steps: a batch of such words must give no broken world."""
    bits = jnp.array([0, 512, 1024, 1536, 1, 512 | 8, 4, 2048], dtype=jnp.int32)
    want = np.array([False, False, False, False, True, True, True, True])
    eager = np.asarray(physics.warp_world_broken(bits, BROKEN))
    jitted = np.asarray(
        jax.jit(physics.warp_world_broken, static_argnums=1)(bits, BROKEN)
    )
    np.testing.assert_array_equal(eager, want)
    np.testing.assert_array_equal(jitted, want)


def test_the_warp_model_prints_no_overflow_warnings():
    """MuJoCo Warp's per-step warning (597,818 lines in one 1,024-seed study)
    is switched off by the model option its message names."""
    from aicsm_jax._mjx import mjx
    from aicsm_jax.tasks import make_task

    m = make_task("ball_in_cup", backend="c").c_model(35.0)
    model = mjx.put_model(m, impl="warp")
    assert model.opt._impl.warn_overflow != 0  # MuJoCo Warp's default: all bits
    quiet = physics.warp_quiet(model)
    assert quiet.opt._impl.warn_overflow == 0
    # nothing else of the model changes
    assert quiet.opt.iterations == model.opt.iterations
    assert quiet.opt._impl.ccd_iterations == model.opt._impl.ccd_iterations


def test_the_warp_model_starts_its_solver_cold_and_the_mjmodel_keeps_its_warm_start():
    """MuJoCo Warp always starts Newton from the warm start where MuJoCo C
    takes the cheaper of it and the smooth acceleration; at the 37 cm rim
    strike that costs it one iteration more than the scene's 4 allow
    (docs/scenes.md, "MJX-Warp against MuJoCo C"). Only the MJX-Warp model
    gets ``DisableBit.WARMSTART``; MuJoCo C's MjModel is left as it is."""
    import mujoco

    from aicsm_jax._mjx import mjx
    from aicsm_jax.tasks import make_task

    m = make_task("ball_in_cup", backend="c").c_model(37.0)
    model = mjx.put_model(m, impl="warp")
    cold = physics.warp_cold_start(model)
    assert cold.opt.disableflags & mjx.DisableBit.WARMSTART
    assert not model.opt.disableflags & mjx.DisableBit.WARMSTART
    assert not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_WARMSTART
    assert cold.opt.iterations == model.opt.iterations == m.opt.iterations
