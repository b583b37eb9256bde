"""Learners on the analytic toy task: behaviour, determinism, transforms."""

from pathlib import Path
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax.analysis import updates_to_success
from aicsm_jax.learners import Learner, LearnerConfig, make_run
from aicsm_jax.tasks import make_task
from aicsm_jax.tasks.toy import ToyTask

TASK = ToyTask(n_params=6, tau_values=np.arange(29.0, 44.0, 2.0), tau0=35.0)
SMALL = LearnerConfig(
    n_updates=10, n_init_updates=4, n_rollouts=8, n_best=8, gp_steps=30, gp_restarts=1
)


@pytest.fixture(scope="module", params=["active", "random", "dasilva"])
def history(request):
    cfg = SMALL.replace(learner=request.param, dasilva_task_updates=3)
    run = jax.jit(make_run(TASK, cfg))
    return request.param, cfg, run(jax.random.PRNGKey(0))


def test_history_shapes_and_finite(history):
    name, cfg, h = history
    U, K = cfg.n_updates, TASK.tau_values.size
    assert h.sp_exp.shape == (U,)
    assert h.reward_exp.shape == (U, K)
    assert h.eisp.shape == (U, K)
    for leaf in jax.tree.leaves(h):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64))), name
    # every PoWER update spends N rollouts and one evaluation of the grid
    np.testing.assert_array_equal(np.diff(np.asarray(h.rollouts)), cfg.n_rollouts + K)


def test_initial_phase_practises_tau0(history):
    _, cfg, h = history
    np.testing.assert_allclose(np.asarray(h.task[: cfg.n_init_updates]), TASK.tau0)


def test_skill_improves(history):
    name, _cfg, h = history
    sp = np.asarray(h.sp_exp)
    assert sp[-1] > sp[0], f"{name}: skill performance did not improve: {sp}"


def test_active_chooses_by_eisp(history):
    name, cfg, h = history
    if name != "active":
        pytest.skip("EISP choice only for the active learner")
    u = cfg.n_init_updates  # first block start
    eisp = np.asarray(h.eisp[u])
    assert np.any(eisp != 0)
    chosen = float(h.task[u])
    assert chosen == pytest.approx(TASK.tau_values[int(np.argmax(eisp))])
    # the learning-rate model is fitted after the initial run (a > 0)
    assert float(h.lr_params[u, 0]) > 0


def test_same_key_same_result_and_vmap_matches():
    cfg = SMALL.replace(learner="active", n_updates=6)
    run = make_run(TASK, cfg)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    a = jax.jit(run)(keys[0])
    b = jax.jit(run)(keys[0])
    np.testing.assert_array_equal(np.asarray(a.sp_exp), np.asarray(b.sp_exp))
    batched = jax.jit(jax.vmap(run))(keys)
    np.testing.assert_allclose(
        np.asarray(batched.sp_exp[0]), np.asarray(a.sp_exp), rtol=1e-4, atol=1e-5
    )


def test_advance_in_chunks_equals_one_run():
    cfg = SMALL.replace(learner="random", n_updates=6)
    lrn = Learner(TASK, cfg)
    key = jax.random.PRNGKey(1)
    whole = jax.jit(lrn.run)(key)
    adv = jax.jit(lrn.advance, static_argnums=1)
    s = jax.jit(lrn.init)(key)
    s, h1 = adv(s, 4, 0)
    s, h2 = adv(s, 2, 4)
    np.testing.assert_allclose(
        np.concatenate([h1.sp_exp, h2.sp_exp]), np.asarray(whole.sp_exp), rtol=1e-5
    )


def test_bad_config_raises():
    with pytest.raises(ValueError, match="learner"):
        Learner(TASK, SMALL.replace(learner="greedy"))
    with pytest.raises(ValueError, match="n_updates"):
        Learner(TASK, SMALL.replace(n_updates=2))
    with pytest.raises(ValueError, match="tau0"):
        Learner(ToyTask(tau_values=np.arange(29.0, 44.0), tau0=35.5), SMALL)


def test_updates_to_success():
    sr = np.array([[0.2, 1.0, 1.0], [0.1, 0.5, 0.9]])
    first = updates_to_success(sr)
    assert first[0] == 2 and np.isinf(first[1])
    assert jnp.asarray(first).shape == (2,)


def test_learning_rate_model_options():
    for lr_model in ("exponential_c0", "logistic"):
        cfg = SMALL.replace(learner="active", n_updates=6, lr_model=lr_model)
        h = jax.jit(make_run(TASK, cfg))(jax.random.PRNGKey(0))
        assert np.all(np.isfinite(np.asarray(h.eisp)))
        if lr_model == "exponential_c0":  # eq. (45): the asymptote stays at 0
            np.testing.assert_allclose(
                np.asarray(h.lr_params[cfg.n_init_updates :, 2]), 0.0
            )
    with pytest.raises(ValueError, match="lr_model"):
        Learner(TASK, SMALL.replace(lr_model="linear"))


@pytest.mark.parametrize("name", ["active", "dasilva"])
def test_chunks_of_any_size_give_the_same_run(name):
    """A chunk may end inside a block (the next update's rollouts are carried)."""
    cfg = SMALL.replace(learner=name, dasilva_task_updates=3, delta=2)
    lrn = Learner(TASK, cfg)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    ref = jax.jit(jax.vmap(lrn.run))(keys)

    def chunk(s, n, u0):
        return jax.vmap(lambda x: lrn.advance(x, n, u0), in_axes=0)(s)

    run = jax.jit(chunk, static_argnums=1)
    s, h1 = run(jax.vmap(lrn.init)(keys), 3, jnp.int32(0))
    s, h2 = run(s, 7, jnp.int32(3))
    got = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=1), h1, h2)
    for a, b, f in zip(got, ref, ref._fields, strict=True):
        np.testing.assert_allclose(
            np.asarray(a, np.float64),
            np.asarray(b, np.float64),
            rtol=1e-5,
            atol=1e-6,
            err_msg=f"{name}: {f}",
        )


REFERENCE_FILE = Path(__file__).parent / "data" / "learner_reference.npz"
REF_SMALL = LearnerConfig(
    n_updates=10,
    n_init_updates=4,
    n_rollouts=8,
    n_best=8,
    gp_steps=30,
    gp_restarts=1,
    # the reward GP the reference was recorded with
    gp_normalize=False,
    gp_polish_steps=0,
    gp_learning_rate=0.1,
    gp_init_lengthscale=1.0,
    gp_init_noise=1e-2,
)
REF_TINY = LearnerConfig(
    n_updates=5,
    n_init_updates=2,
    delta=2,
    dasilva_task_updates=2,
    n_rollouts=3,
    n_best=3,
    gp_steps=10,
    gp_restarts=1,
)


DIVERGENCE_FIELDS = ("diverged_power", "diverged_eval")


def _assert_matches_reference(prefix, hist):
    with np.load(REFERENCE_FILE) as ref:
        reference = dict(ref)
    for f, v in hist._asdict().items():
        if f in DIVERGENCE_FIELDS:  # recorded since; the toy task never diverges
            assert f"{prefix}_{f}" not in reference and not np.any(v), f
            continue
        # The learning-rate fit is an iterative optimisation inside a program
        # that XLA now fuses differently: its parameters moved by up to 4e-5
        # relative (measured), every reward, choice and rollout count by < 1e-5.
        # On another x86-64 CPU than the one the reference was written on they
        # moved by up to 1.2e-4 (measured on two machines, for the code that
        # wrote the reference too), hence 1e-3.
        rtol = 1e-3 if f == "lr_params" else 1e-5
        np.testing.assert_allclose(
            np.asarray(v, np.float64),
            reference[f"{prefix}_{f}"].astype(np.float64),
            rtol=rtol,
            atol=1e-6,
            err_msg=f"{prefix}: {f}",
        )


@pytest.mark.parametrize("name", ["active", "random", "dasilva"])
def test_fused_physics_calls_reproduce_the_two_call_loop_toy(name):
    """The loop with one physics call per update (the CSM's evaluation fused
    with the next update's rollouts) gives the histories that the loop with
    separate calls recorded (tests/data/learner_reference.npz)."""
    cfg = REF_SMALL.replace(learner=name, dasilva_task_updates=3, delta=2)
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    hist = jax.jit(jax.vmap(Learner(make_task("toy"), cfg).run))(keys)
    _assert_matches_reference(f"toy_{name}", hist)


@pytest.mark.slow  # compiles two MJX learners: minutes on a CPU
def test_fused_physics_call_gives_the_same_mjx_run_as_two_calls():
    """On the real scene, simulating the CSM's grid and the next rollouts as one
    batch of worlds gives what two separate calls give."""
    task = make_task("ball_in_cup", horizon=0.3)
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    cfg = REF_TINY.replace(learner="active")
    fused = jax.jit(jax.vmap(Learner(task, cfg).run))(keys)
    two = jax.jit(jax.vmap(Learner(task, cfg, fuse_physics=False).run))(keys)
    for a, b, f in zip(fused, two, fused._fields, strict=True):
        np.testing.assert_allclose(
            np.asarray(a, np.float64),
            np.asarray(b, np.float64),
            rtol=1e-5,
            atol=1e-6,
            err_msg=f,
        )


class _CountingToy(ToyTask):
    """Counts the physics calls that run and the worlds each one simulates."""

    calls: ClassVar[list] = []

    def evaluate(self, thetas, taus):
        jax.debug.callback(lambda t: self.calls.append(t.shape[0]), taus)
        return super().evaluate(thetas, taus)


def test_one_physics_call_per_update_inside_a_block():
    task = _CountingToy(n_params=6, tau_values=np.arange(29.0, 44.0, 2.0), tau0=35.0)
    cfg = SMALL.replace(learner="active", n_init_updates=4, delta=2, n_updates=10)
    task.calls.clear()
    jax.block_until_ready(jax.jit(Learner(task, cfg).run)(jax.random.PRNGKey(0)))
    jax.effects_barrier()
    N, K = cfg.n_rollouts, task.tau_values.size
    # demo on the grid; initial run: 1 + 3 fused + 1 (7 calls would be 10);
    # each block of delta = 2: rollouts, fused, evaluation (3, not 4).
    init = [K, N] + [K + N] * 3 + [K]
    block = [N, K + N, K]
    assert task.calls == init + block * 3


def test_joint_learner_runs_equal_separate_runs():
    act = SMALL.replace(learner="active")
    rnd = SMALL.replace(learner="random")
    keys = jax.random.split(jax.random.PRNGKey(5), 2)
    joint = Learner(TASK, act, joint=(rnd,))
    both = jax.jit(jax.vmap(joint.run))(
        jnp.concatenate([keys, keys]), jnp.array([0, 0, 1, 1])
    )
    for i, cfg in enumerate((act, rnd)):
        alone = jax.jit(jax.vmap(Learner(TASK, cfg).run))(keys)
        for a, b, f in zip(both, alone, alone._fields, strict=True):
            np.testing.assert_allclose(
                np.asarray(a[2 * i : 2 * i + 2], np.float64),
                np.asarray(b, np.float64),
                rtol=1e-5,
                atol=1e-6,
                err_msg=f"{cfg.learner}: {f}",
            )


def test_joint_learner_refuses_configs_that_differ_elsewhere():
    with pytest.raises(ValueError, match="differ only"):
        Learner(TASK, SMALL, joint=(SMALL.replace(learner="random", delta=3),))
    with pytest.raises(ValueError, match="differ only"):
        Learner(TASK, SMALL, joint=(SMALL.replace(learner="dasilva"),))


# Every learner's state (the others only where a piece of its configs reads them).
COMMON_FIELDS = {
    "key",
    "update",
    "block_end",
    "task_idx",
    "power",
    "db",
    "lr",
    "init_rewards",
    "eisp",
    "rollouts",
    "next_thetas",
    "next_reward",
    "next_diverged",
}
OBS_FIELDS = {"obs_x", "obs_y", "obs_mask"}
# A joint learner of the active and da Silva's choosers (one block schedule).
ACT3 = SMALL.replace(delta=3, dasilva_task_updates=3, csm_selection="all")


def _carried_fields(lrn) -> set:
    s = jax.eval_shape(lrn.init, jax.ShapeDtypeStruct((2,), jnp.uint32))
    return {f for f in s._fields if getattr(s, f) is not None}


def test_a_state_carries_only_what_its_choosers_read():
    act, rnd = SMALL.replace(learner="active"), SMALL.replace(learner="random")
    das = SMALL.replace(learner="dasilva")
    assert _carried_fields(Learner(TASK, act)) == COMMON_FIELDS | {"r_lin"}
    logistic = Learner(TASK, act.replace(lr_model="logistic"))
    assert _carried_fields(logistic) == COMMON_FIELDS | {"r_exp"}
    assert _carried_fields(Learner(TASK, rnd)) == COMMON_FIELDS
    assert _carried_fields(Learner(TASK, das)) == COMMON_FIELDS | OBS_FIELDS | {
        "n_blocks"
    }
    refit = Learner(TASK, act.replace(lr_refit=True))
    assert _carried_fields(refit) == COMMON_FIELDS | {"r_lin", "n_blocks", "refit"}
    # a joint learner carries what any of its configs reads, and its index
    ar = Learner(TASK, act, joint=(rnd,))
    assert _carried_fields(ar) == COMMON_FIELDS | {"r_lin", "learner_idx"}
    ad = Learner(TASK, ACT3, joint=(ACT3.replace(learner="dasilva"),))
    assert _carried_fields(ad) == COMMON_FIELDS | OBS_FIELDS | {
        "r_lin",
        "n_blocks",
        "learner_idx",
    }


def test_a_joint_learners_part_states_are_its_configs_own():
    """``part_state`` is what config i's learner alone carries (what a joint
    study saves in its folder); ``joint_state`` puts it back, with zeros in
    the fields only the other configs read."""
    das = ACT3.replace(learner="dasilva")
    joint = Learner(TASK, ACT3, joint=(das,))
    s = jax.vmap(joint.init)(jax.random.split(jax.random.PRNGKey(2), 2), jnp.arange(2))
    s = s._replace(obs_y=s.obs_y + 1.0, n_blocks=s.n_blocks + 2)  # not init's zeros
    for i, cfg in enumerate((ACT3, das)):
        part = joint.part_state(s, i)
        assert {f for f in part._fields if getattr(part, f) is not None} == (
            _carried_fields(Learner(TASK, cfg))
        ), cfg.learner
        back = joint.joint_state(part, i)
        assert jax.tree.structure(back) == jax.tree.structure(s)
        np.testing.assert_array_equal(back.learner_idx, [i, i])
        # what config i reads comes back; what only the other reads is zeros
        others = {"active": ("obs_y", "n_blocks"), "dasilva": ("r_lin",)}
        for f in ("key", "update", "power", "db", "r_lin", "obs_y", "n_blocks"):
            got, want = (
                jax.tree.leaves(getattr(back, f)),
                jax.tree.leaves(getattr(s, f)),
            )
            for a, b in zip(got, want, strict=True):
                if f in others[cfg.learner]:
                    assert not np.any(a), (cfg.learner, f)
                else:
                    np.testing.assert_array_equal(a, b, err_msg=f)


REWARD_VECTORS = Path(__file__).parent / "data" / "reward_vectors.npz"
# Drawn by scripts/record_reward_vectors.py (its provenance_json says from
# where) after the fit's settings were chosen on REWARD_VECTORS.
REWARD_VECTORS_CONFIRM = Path(__file__).parent / "data" / "reward_vectors_confirm.npz"
# Drawn after gp_low_noise_restarts was chosen and committed, with a generator
# seed from that commit's hash (docs/design.md, reward GP, third pass).
REWARD_VECTORS_JUDGE = [
    Path(__file__).parent / "data" / f"reward_vectors_judge{s}.npz"
    for s in ("", "_ablation")
]


# scikit-learn's optimum of each confirmation vector's evidence, as
# `python tests/test_learners.py` recorded it (the settings and scikit-learn's
# version are in the file): the default suite compares the fit against these,
# and `test_recorded_sklearn_optima_are_sklearns` (-m slow) fits them again.
SKLEARN_OPTIMA = Path(__file__).parent / "data" / "reward_vectors_confirm_sklearn.json"
SKLEARN_RESTARTS = 20


def _reward_vectors(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (inputs scaled to [-1, 1] as ``TaskGrid.scaled`` does, rewards) of a
    recorded file, one pair per vector."""
    with np.load(path) as z:
        n = sum(k.startswith("y") for k in z.files)
        data = [(z[f"tau{i}"], z[f"y{i}"]) for i in range(n)]
    return [
        ((2.0 * (tau - tau.min()) / (tau.max() - tau.min()) - 1.0)[:, None], y)
        for tau, y in data
    ]


def _sklearn_optimum(x: np.ndarray, y: np.ndarray, jitter: float) -> float:
    """scikit-learn's best log evidence of (x, y): constant x RBF + white noise,
    normalize_y, ``SKLEARN_RESTARTS`` L-BFGS restarts."""
    import warnings

    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    kern = C(1.0, (1e-5, 1e5)) * RBF(1.0, (1e-5, 1e5)) + WhiteKernel(1e-2, (1e-5, 1e5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence warnings at bounds
        ref = GaussianProcessRegressor(
            kern,
            alpha=jitter,
            normalize_y=True,
            n_restarts_optimizer=SKLEARN_RESTARTS,
            random_state=0,
        ).fit(x.astype(np.float64), y.astype(np.float64))
    return float(ref.log_marginal_likelihood_value_)


def _fitted_evidence(cfg, data) -> np.ndarray:
    """The reward-GP fit's log evidence on each vector (float32, key i for
    vector i), every vector in one vmapped call: padded to the longest, the
    padding masked out as the learner's database capacity is."""
    from aicsm_jax import gp

    n = max(len(y) for _, y in data)
    X = np.zeros((len(data), n, 1), np.float32)
    Y = np.zeros((len(data), n, 1), np.float32)
    M = np.zeros((len(data), n), bool)
    for i, (x, y) in enumerate(data):
        X[i, : len(y)], Y[i, : len(y), 0], M[i, : len(y)] = x, y, True

    def one(key, x, y, m):
        return gp.log_marginal_likelihood(cfg, gp.fit(key, cfg, x, y, m), x, y, m)

    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(len(data)))
    return np.asarray(jax.jit(jax.vmap(one))(keys, X, Y, M), np.float64)


def _recorded_sklearn_optima() -> list[float]:
    import json

    return json.loads(SKLEARN_OPTIMA.read_text())["log_marginal_likelihood"]


# The default suite checks the 40 vectors drawn after the choice (against
# scikit-learn's recorded optima); the 20 the settings were chosen on (a
# weaker check of the same property) and the judging vectors run with -m slow,
# scikit-learn fitting them there.
@pytest.mark.parametrize(
    "path, low_noise",
    [
        pytest.param(REWARD_VECTORS, 0, marks=pytest.mark.slow),
        (REWARD_VECTORS_CONFIRM, 0),
        *(pytest.param(p, 4, marks=pytest.mark.slow) for p in REWARD_VECTORS_JUDGE),
    ],
    ids=["chosen_on", "confirm", "judge_low_noise", "judge_ablation_low_noise"],
)
def test_reward_gp_reaches_sklearns_evidence_optimum_on_recorded_rewards(
    path, low_noise
):
    """The active learner's reward-GP fit (its default settings, float32)
    against scikit-learn's optimum of the same evidence (normalize_y, 20 L-BFGS
    restarts) on eq. (44) reward vectors recorded from ball-in-a-cup and
    basketball studies: 20 on which the settings were chosen and 40 drawn
    after the choice (docs/design.md); and, with four low-noise restarts
    (``gp_low_noise_restarts``), the 58 judging vectors of the third pass."""
    from aicsm_jax.learners import reward_gp_config

    cfg = reward_gp_config(LearnerConfig(gp_low_noise_restarts=low_noise))
    data = _reward_vectors(path)
    assert len(data) >= 18
    if path == REWARD_VECTORS_CONFIRM:
        refs = np.asarray(_recorded_sklearn_optima())
        assert len(refs) == len(data)
    else:
        refs = np.asarray([_sklearn_optimum(x, y, cfg.jitter) for x, y in data])
    gaps = refs - _fitted_evidence(cfg, data)
    # Measured: every gap below 0.02 nats on the first set (and on 3 other
    # keys per vector), below 0.001 on the second; the earlier settings (8
    # restarts from lengthscale 1, noise 1e-2, step 0.1) missed by up to 0.53
    # and 0.60 nats.
    assert np.all(gaps < 0.1), np.round(gaps, 3)


@pytest.mark.slow
def test_recorded_sklearn_optima_are_sklearns():
    """The recorded optima the default suite compares against are what
    scikit-learn gives on the confirmation vectors now (same settings)."""
    from aicsm_jax.learners import reward_gp_config

    jitter = reward_gp_config(LearnerConfig()).jitter
    data = _reward_vectors(REWARD_VECTORS_CONFIRM)
    now = [_sklearn_optimum(x, y, jitter) for x, y in data]
    np.testing.assert_allclose(now, _recorded_sklearn_optima(), rtol=1e-6, atol=1e-6)


# ------------------------------------------------- task parameters in 2-D

TASK2 = ToyTask(n_params=4, k=2)  # 5 x 5 product grid over [29, 43]^2 cm
SMALL2 = SMALL.replace(n_updates=12, gp_steps=20)


@pytest.fixture(scope="module")
def history2():
    """Active, random and da Silva on the 2-D toy task, 2 seeds each."""
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    out = {}
    for name in ("active", "random", "dasilva"):
        cfg = SMALL2.replace(learner=name, dasilva_task_updates=2)
        learner = Learner(TASK2, cfg)
        out[name] = (learner, cfg, jax.jit(jax.vmap(learner.run))(keys))
    return out


@pytest.mark.parametrize("name", ["active", "random", "dasilva"])
def test_two_dimensional_task_runs_on_its_grid(history2, name):
    learner, cfg, h = history2[name]
    U, K = cfg.n_updates, len(TASK2.tau_values)
    assert learner.vector_tau and learner.tau_dim == 2
    assert h.task.shape == (2, U, 2) and h.reward_exp.shape == (2, U, K)
    for leaf in jax.tree.leaves(h):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64))), name
    task = np.asarray(h.task)
    np.testing.assert_array_equal(
        task[:, : cfg.n_init_updates],
        np.broadcast_to(TASK2.tau0, (2, cfg.n_init_updates, 2)),
    )
    # every practised task parameter is a point of the grid
    grid = np.asarray(TASK2.tau_values)
    d = np.abs(task[..., None, :] - grid).max(-1).min(-1)
    assert np.all(d == 0)
    # each block practises one task; the two seeds do not choose alike
    blocks = task[:, cfg.n_init_updates :].reshape(2, -1, cfg.block_updates, 2)
    assert np.all(blocks == blocks[:, :, :1])
    assert np.any(task[0] != task[1])
    sp = np.asarray(h.sp_exp)
    assert np.all(sp[:, -1] > sp[:, 0]), sp


def test_two_dimensional_active_learner_chooses_by_eisp(history2):
    _, cfg, h = history2["active"]
    u = cfg.n_init_updates
    for s in range(2):
        eisp = np.asarray(h.eisp[s, u])
        assert np.any(eisp != 0)
        np.testing.assert_array_equal(
            np.asarray(h.task[s, u]), TASK2.tau_values[int(np.argmax(eisp))]
        )


def test_two_dimensional_learner_matches_its_csm_and_task():
    """The CSM's evaluation in the history is the task's reward of the CSM
    fitted on the database, with (k,) task parameters throughout."""
    cfg = SMALL2.replace(learner="random")
    learner = Learner(TASK2, cfg)
    state, h = jax.jit(lambda k: learner.advance(learner.init(k), 8, 0))(
        jax.random.PRNGKey(1)
    )
    assert state.db.taus.shape == (learner.capacity, 2)
    assert learner.csm_cfg.d == 2 and learner.csm_cfg.tau_low == (29.0, 29.0)
    n = int(np.asarray(state.db.valid).sum())
    assert n >= 2  # the initial block and at least one more
    thetas = learner.csm_thetas(jax.random.PRNGKey(0), state.db)
    res = TASK2.evaluate(thetas, jnp.asarray(TASK2.tau_values))
    np.testing.assert_allclose(res.reward_exp, h.reward_exp[-1], rtol=1e-5, atol=1e-7)


def test_vector_task_checks():
    with pytest.raises(ValueError, match="tau0 = "):
        Learner(ToyTask(n_params=4, k=2, tau0=(30.0, 30.0)), SMALL2)
    with pytest.raises(ValueError, match=r"shape \(K, 3\), got \(25, 2\)"):
        ToyTask(n_params=4, k=3, tau_values=TASK2.tau_values)
    with pytest.raises(ValueError, match=r"shape \(B, 2\)"):
        TASK2.rollout(np.zeros(4), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="must lie in"):
        TASK2.rollout(np.zeros(4), np.array([35.0, 50.0]))
    r = TASK2.rollout(np.zeros(4), TASK2.tau_values[:3])
    assert r.reward_exp.shape == (3,)


# ------------------------------------------------ options beyond the thesis
# docs/design.md, "Beyond the thesis": each option is off by default; here each
# is switched on alone on the toy task (grid 29..43 cm step 2; CSM regions
# {29, 31, 33}, {35, 37}, {39, 41, 43}; tau0 = 35 in the middle one).
BEYOND = SMALL.replace(learner="active", n_updates=14)
BEYOND_VARIANTS = (
    BEYOND,
    BEYOND.replace(max_region_streak=1),
    BEYOND.replace(explore_bonus=100.0),
    BEYOND.replace(lr_refit=True),
)


def _region(tau):
    return np.digitize(np.asarray(tau, float), [29 + 14 / 3, 29 + 28 / 3])


@pytest.fixture(scope="module")
def beyond():
    """The variants as one joint program (2 seeds each), and its jitted run."""
    lrn = Learner(TASK, BEYOND_VARIANTS[0], joint=BEYOND_VARIANTS[1:])
    run = jax.jit(jax.vmap(lrn.run))
    keys = jax.random.split(jax.random.PRNGKey(11), 2)
    n = len(BEYOND_VARIANTS)
    idx = jnp.repeat(jnp.arange(n), 2)
    hist = run(jnp.tile(keys, (n, 1)), idx)
    return (
        lrn,
        run,
        keys,
        {i: jax.tree.map(lambda a, i=i: a[2 * i : 2 * i + 2], hist) for i in range(n)},
    )


def _block_tasks(h, cfg):
    starts = [0, *range(cfg.n_init_updates, cfg.n_updates, cfg.delta)]
    return np.asarray(h.task)[:, starts]  # (seeds, blocks)


def test_presets_and_new_options_default_to_the_thesis(monkeypatch):
    from aicsm_jax import learners

    assert LearnerConfig.preset("thesis") == LearnerConfig()
    assert LearnerConfig.preset("thesis", task="basketball", delta=4).delta == 4
    monkeypatch.setitem(
        learners.PRESETS,
        "test",
        {"c_d": -0.01, "per_task": {"ball_in_cup": {"policy_search": "sep_cma_es"}}},
    )
    bic = LearnerConfig.preset("test", task="ball_in_cup")
    assert (bic.c_d, bic.policy_search) == (-0.01, "sep_cma_es")
    assert LearnerConfig.preset("test", task="basketball").policy_search == "power"
    with pytest.raises(ValueError, match="preset must be one of"):
        LearnerConfig.preset("chosen")
    for bad, match in (
        ({"explore_bonus": -1.0}, "explore_bonus"),
        ({"max_region_streak": -1}, "max_region_streak"),
        ({"lr_refit": True, "lr_model": "logistic"}, "lr_refit"),
        ({"n_parallel": 3}, "multiple of n_parallel"),
        ({"n_parallel": 2, "learner": "dasilva"}, "dasilva"),
    ):
        with pytest.raises(ValueError, match=match):
            SMALL.replace(**bad).validate()


def test_default_spec_is_written_as_before():
    """The new fields at their defaults leave a study's spec (and fingerprint)
    as studies written before them have it."""
    from aicsm_jax.spec import StudySpec

    spec = StudySpec(task="toy", learner=LearnerConfig()).to_json()
    for name in (
        "explore_bonus",
        "max_region_streak",
        "lr_refit",
        "n_parallel",
        "gp_low_noise_restarts",
    ):
        assert name not in spec["learner"]


def test_streak_cap_never_repeats_a_region(beyond):
    _, _, _, h = beyond
    tasks = _block_tasks(h[1], BEYOND_VARIANTS[1])
    regions = _region(tasks)
    assert np.all(regions[:, 1:] != regions[:, :-1]), tasks
    # without the cap the thesis's learner does repeat a region here
    plain = _region(_block_tasks(h[0], BEYOND))
    assert np.any(plain[:, 1:] == plain[:, :-1])


def test_exploration_bonus_visits_every_region_first(beyond):
    _, _, _, h = beyond
    regions = _region(_block_tasks(h[2], BEYOND_VARIANTS[2]))
    for row in regions:
        assert set(row[:3].tolist()) == {0, 1, 2}, regions
    # the recorded EISP is the thesis's, without the bonus
    assert np.all(np.isfinite(np.asarray(h[2].eisp)))


def test_online_refit_moves_the_learning_rate_model(beyond):
    lrn, run, keys, h = beyond
    n0, d = BEYOND.n_init_updates, BEYOND.delta
    fixed = np.asarray(h[0].lr_params)[:, n0:]
    np.testing.assert_allclose(fixed, fixed[:, :1].repeat(fixed.shape[1], 1))
    refit = np.asarray(h[3].lr_params)
    assert np.all(np.isfinite(refit))
    # the first block starts with the thesis's fit; from the second on, a refit
    np.testing.assert_allclose(refit[:, n0 : n0 + d], fixed[:, :d], rtol=1e-5)
    assert np.any(np.abs(refit[:, n0 + d :] - fixed[:, d:]) > 1e-4)
    # the joint program's refit runs equal the refit learner alone
    alone = jax.jit(jax.vmap(Learner(TASK, BEYOND_VARIANTS[3]).run))(keys)
    for a, b, f in zip(h[3], alone, alone._fields, strict=True):
        np.testing.assert_allclose(
            np.asarray(a, np.float64),
            np.asarray(b, np.float64),
            rtol=1e-5,
            atol=1e-6,
            err_msg=f,
        )
    # one compiled program serves other seeds (no retrace)
    n = len(BEYOND_VARIANTS)
    run(
        jnp.tile(jax.random.split(jax.random.PRNGKey(12), 2), (n, 1)),
        jnp.repeat(jnp.arange(n), 2),
    )
    assert run._cache_size() == 1


def test_parallel_picks_practise_two_tasks_per_block_at_equal_rollouts():
    cfg = BEYOND.replace(n_parallel=2)
    lrn = Learner(TASK, cfg)
    keys = jax.random.split(jax.random.PRNGKey(13), 2)
    state, h = jax.jit(jax.vmap(lambda k: lrn.advance(lrn.init(k), cfg.n_updates, 0)))(
        keys
    )
    K = TASK.tau_values.size
    for leaf in jax.tree.leaves(h):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64)))
    # the same N rollouts (split over the two tasks) and one grid per update
    np.testing.assert_array_equal(np.diff(np.asarray(h.rollouts)), cfg.n_rollouts + K)
    n_blocks = (cfg.n_updates - cfg.n_init_updates) // cfg.delta
    db = state.db
    np.testing.assert_array_equal(np.asarray(db.count), 1 + 2 * n_blocks)
    for i in range(2):  # each block's two samples are distinct task parameters
        order = np.argsort(np.where(db.valid[i], db.stamp[i], 10**6))
        taus = np.asarray(db.taus[i])[order][1 : 1 + 2 * n_blocks, 0].reshape(-1, 2)
        assert np.all(taus[:, 0] != taus[:, 1]), taus
        # the first pick of a block is eq. (40)'s, and the history records it
        u = cfg.n_init_updates
        assert float(h.task[i, u]) == pytest.approx(
            TASK.tau_values[int(np.argmax(np.asarray(h.eisp[i, u])))]
        )
        assert taus[0, 0] == pytest.approx(float(h.task[i, u]))
    assert np.asarray(h.sp_exp)[:, -1].mean() > np.asarray(h.sp_exp)[:, 0].mean()


if __name__ == "__main__":  # records SKLEARN_OPTIMA
    import json

    import sklearn

    from aicsm_jax.learners import reward_gp_config

    jitter = reward_gp_config(LearnerConfig()).jitter
    optima = [
        _sklearn_optimum(x, y, jitter)
        for x, y in _reward_vectors(REWARD_VECTORS_CONFIRM)
    ]
    record = {
        "vectors": REWARD_VECTORS_CONFIRM.name,
        "what": "scikit-learn's best log marginal likelihood per vector: "
        "ConstantKernel(1, (1e-5, 1e5)) * RBF(1, (1e-5, 1e5)) + "
        "WhiteKernel(1e-2, (1e-5, 1e5)), alpha = the reward GP's jitter, "
        f"normalize_y, {SKLEARN_RESTARTS} L-BFGS restarts, random_state 0, "
        "float64; inputs scaled to [-1, 1]",
        "jitter": jitter,
        "sklearn": sklearn.__version__,
        "log_marginal_likelihood": optima,
    }
    SKLEARN_OPTIMA.write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", SKLEARN_OPTIMA)
