"""Checkpoints name each leaf by its path in the learner state, and a
checkpoint written before that (positional ``leaf_NNNN``) still resumes."""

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


# The leaves of the old fixture's checkpoint, in their positional order.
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
    assert not any(n.startswith("leaf_") for n in names)
    for n in ("state.key", "state.power.theta", "state.db.thetas", "state.lr.a"):
        assert n in names, sorted(names)
    with np.load(out / "checkpoint.npz") as ck:
        assert ck["state.power.theta"].shape == (2, 8)
        assert ck["state.key"].dtype == np.uint32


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
