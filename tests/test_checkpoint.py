"""Checkpoints name each leaf by its path in the learner state and hold only
what the learner carries; checkpoints written before that (positional
``leaf_NNNN``, or named with the leaves every learner's state held) still
resume."""

import json
import re
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from aicsm_jax.learners import History
from aicsm_jax.spec import StudySpec
from aicsm_jax.study import ResultsError, load_results, run_study

# A toy study stopped after its first chunk by the code before named leaves,
# and its histories run without a stop by the same code
# (tests/data/make_old_checkpoint.py says how they were made).
OLD = Path(__file__).parent / "data" / "old_checkpoint"
UNINTERRUPTED = Path(__file__).parent / "data" / "old_checkpoint_uninterrupted.npz"


# The leaves of every learner's checkpoint before a state held only what its
# choosers read: the old fixture's positional leaves, in this order.
OLD_LAYOUT = [
    "key",
    "update",
    "block_end",
    "task_idx",
    "n_blocks",
    *(f"power.{f}" for f in ("theta", "sigma", "mem_theta", "mem_return")),
    "power.mem_valid",
    "power.iteration",
    *(f"db.{f}" for f in ("taus", "thetas", "valid", "stamp", "count")),
    *(f"lr.{f}" for f in "abcd"),
    "init_rewards",
    "r_exp",
    "r_lin",
    "eisp",
    "obs_x",
    "obs_y",
    "obs_mask",
    "rollouts",
    "next_thetas",
    "next_reward",
    "learner_idx",
]
# What the default (active) learner's state carries now: no da Silva
# observations, eq. (41) rewards, finished-block count or joint config index.
ACTIVE_LEAVES = [
    n
    for n in OLD_LAYOUT
    if n not in ("n_blocks", "r_exp", "obs_x", "obs_y", "obs_mask", "learner_idx")
] + ["next_diverged"]


def _spec() -> StudySpec:
    return StudySpec.from_json(json.loads((OLD / "config.json").read_text())["spec"])


@pytest.fixture(scope="module")
def uninterrupted():
    with np.load(UNINTERRUPTED) as f:
        return dict(f)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The same study run without a stop by today's code on this machine."""
    return run_study(_spec(), tmp_path_factory.mktemp("fresh") / "s", progress=None)


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    out = tmp_path_factory.mktemp("old") / "study"
    shutil.copytree(OLD, out)
    with np.load(out / "checkpoint.npz") as ck:
        assert "leaf_0000" in ck.files and not any(
            k.startswith("state") for k in ck.files
        )
    notes = []
    hist = run_study(_spec(), out, resume=True, progress=notes.append)
    return out, hist, notes


def test_an_old_checkpoint_resumes_to_the_uninterrupted_run(
    resumed, fresh, uninterrupted
):
    out, hist, notes = resumed
    spec = _spec()
    assert any("2/4 policy updates already done" in n for n in notes), notes
    for k in History._fields:
        if k not in uninterrupted:  # recorded since (divergence): none on the toy
            assert hist[k].shape == fresh[k].shape and not hist[k].any(), k
            continue
        assert hist[k].shape == uninterrupted[k].shape == fresh[k].shape, k
        assert hist[k].shape[:2] == (2, 4), k
        # on this machine, as the uninterrupted run
        np.testing.assert_allclose(hist[k], fresh[k], rtol=1e-5, atol=1e-6)
        # as the run recorded with the checkpoint, on the machine that wrote it
        # (another CPU's float32 kernels: the learning-rate fit's large
        # coefficients differ there in the fifth digit)
        np.testing.assert_allclose(hist[k], uninterrupted[k], rtol=1e-3, atol=1e-5)
    res = load_results(out)
    np.testing.assert_allclose(res["sp_exp"], fresh["sp_exp"], rtol=1e-5)
    assert spec.learner.n_updates == 4
    # the stop is real: the folder held the first chunk only
    np.testing.assert_array_equal(
        load_results(OLD, allow_incomplete=True)["sp_exp"], hist["sp_exp"][:, :2]
    )


def test_the_resumed_study_writes_named_leaves(resumed):
    out, _hist, _notes = resumed
    with np.load(out / "checkpoint.npz") as ck:
        names = set(ck.files)
    # the leaves the active learner carries, no more (no da Silva observations)
    assert names == {f"state.{n}" for n in ACTIVE_LEAVES} | {
        "updates_done",
        "fingerprint",
    }
    with np.load(out / "checkpoint.npz") as ck:
        assert ck["state.power.theta"].shape == (2, 8)
        assert ck["state.key"].dtype == np.uint32


@pytest.fixture(scope="module")
def resumed_named(tmp_path_factory):
    """The old fixture's checkpoint as a named one of the layout before (every
    learner's state held da Silva's observations), resumed."""
    out = tmp_path_factory.mktemp("named") / "study"
    shutil.copytree(OLD, out)
    with np.load(out / "checkpoint.npz") as ck:
        arrays = {f"state.{n}": ck[f"leaf_{i:04d}"] for i, n in enumerate(OLD_LAYOUT)}
        assert len(arrays) + 2 == len(ck.files)
        arrays |= {"updates_done": ck["updates_done"], "fingerprint": ck["fingerprint"]}
    arrays["state.next_diverged"] = np.zeros((2, 4), bool)
    np.savez(out / "checkpoint.npz", **arrays)
    return out, run_study(_spec(), out, resume=True, progress=None)


def test_an_old_named_checkpoint_resumes_without_the_leaves_it_no_longer_needs(
    resumed_named, resumed, fresh
):
    out, hist = resumed_named
    _, hist_positional, _ = resumed
    for k in History._fields:
        # as the uninterrupted run on this machine
        np.testing.assert_allclose(hist[k], fresh[k], rtol=1e-5, atol=1e-6)
        # the same state as the positional checkpoint's: the same bytes
        np.testing.assert_array_equal(hist[k], hist_positional[k], err_msg=k)
    with np.load(out / "checkpoint.npz") as ck:
        assert not any(n.startswith("state.obs_") for n in ck.files), ck.files
        assert len(ck.files) == len(ACTIVE_LEAVES) + 2


def _break(out: Path, edit) -> None:
    with np.load(out / "checkpoint.npz") as ck:
        arrays = dict(ck)
    edit(arrays)
    np.savez(out / "checkpoint.npz", **arrays)


def test_a_named_checkpoint_is_checked_by_name(resumed, tmp_path):
    out, _hist, _notes = resumed
    spec = _spec()
    for i, (edit, msg) in enumerate(
        [
            (lambda a: a.pop("state.power.sigma"), "lacks state.power.sigma"),
            (
                lambda a: a.update({"state.power.extra": np.zeros(2)}),
                "holds unknown state.power.extra",
            ),
            (  # only the leaves older layouts held are left out unread
                lambda a: a.update({"state.obs_z": np.zeros(2)}),
                "holds unknown state.obs_z",
            ),
            (
                lambda a: a.update(
                    {"state.power.theta": a["state.power.theta"].astype(np.float64)}
                ),
                "state.power.theta is float64 (2, 8), expected float32 (2, 8)",
            ),
        ]
    ):
        copy = tmp_path / str(i)
        shutil.copytree(out, copy)
        _break(copy, edit)
        with pytest.raises(ResultsError, match=re.escape(msg)):
            # resume reads the checkpoint; a finished study has nothing to run
            run_study(spec, copy, resume=True, progress=None)


def test_leaf_names_follow_the_state():
    from aicsm_jax.results import leaf_names

    tree = {"a": (np.zeros(1), np.ones(2)), "b": np.zeros(3)}
    assert leaf_names(tree) == ["state['a'][0]", "state['a'][1]", "state['b']"]
    assert len(leaf_names(tree)) == len(jax.tree.leaves(tree))


def _template():
    """The shape of the old fixture's study's learner state today."""
    from aicsm_jax.learners import Learner
    from aicsm_jax.study import seed_keys

    return jax.eval_shape(
        jax.vmap(Learner("toy", _spec().learner).init), seed_keys(0, 2)
    )


def test_a_positional_checkpoint_is_read_by_the_layout_it_was_written_in():
    from aicsm_jax.results import leaf_names
    from aicsm_jax.results.checkpoint import state_from_arrays

    with np.load(OLD / "checkpoint.npz") as ck:
        old = {k: ck[k] for k in ck.files if k.startswith("leaf_")}
    state = state_from_arrays(_template(), old)
    got = dict(zip(leaf_names(state), jax.tree.leaves(state), strict=True))
    for i, n in enumerate(OLD_LAYOUT):  # each leaf the state has, by position
        if f"state.{n}" in got:
            np.testing.assert_array_equal(got[f"state.{n}"], old[f"leaf_{i:04d}"], n)
    assert not np.any(state.next_diverged)  # recorded since: none flagged
    # obs_x (position 24) is not read; the others are, by their position
    del old["leaf_0024"]
    state_from_arrays(_template(), old)
    for edit, msg in [
        (lambda a: a.pop("leaf_0005"), "lacks state.power.theta"),
        (lambda a: a.update({"leaf_0040": np.zeros(2)}), "holds unknown leaf_0040"),
        (
            lambda a: a.update({"leaf_0022": a["leaf_0022"][:, :3]}),
            "state.r_lin is float32 (2, 3), expected float32 (2, 15)",
        ),
    ]:
        broken = dict(old)
        edit(broken)
        with pytest.raises(ResultsError, match=re.escape(msg)):
            state_from_arrays(_template(), broken)


def test_a_checkpoint_holds_the_leaves_its_learner_carries():
    from aicsm_jax.learners import Learner
    from aicsm_jax.results.checkpoint import checkpoint_arrays, state_from_arrays
    from aicsm_jax.study import seed_keys

    keys = seed_keys(0, 2)
    for kind in ("active", "random", "dasilva"):
        lrn = Learner("toy", _spec().learner.replace(learner=kind))
        arrays = checkpoint_arrays(jax.vmap(lrn.init)(keys), 0, "fp")
        state = {k: v for k, v in arrays.items() if k.startswith("state")}
        obs = {"state.obs_x", "state.obs_y", "state.obs_mask"}
        assert (obs <= state.keys()) == (kind == "dasilva"), kind
        assert not obs & state.keys() or kind == "dasilva", kind
        assert "state.learner_idx" not in state  # a joint learner's alone
        template = jax.eval_shape(jax.vmap(lrn.init), keys)
        back = state_from_arrays(template, state)
        for a, b in zip(jax.tree.leaves(back), state.values(), strict=True):
            np.testing.assert_array_equal(a, b)
        if kind == "dasilva":  # the leaves da Silva's chooser reads are needed
            del state["state.obs_x"]
            with pytest.raises(ResultsError, match="lacks state.obs_x"):
                state_from_arrays(template, state)
