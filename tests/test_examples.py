"""The user-task example (examples/reach_task.py): it meets the task protocol,
runs through the active learner and random order, and the command line takes it
as ``--task examples.reach_task:make_task`` from the repository root."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from aicsm_jax import cli, export
from aicsm_jax.experiments import cli as experiments_cli
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import (
    ResultsError,
    StudySpec,
    fingerprint,
    load_results,
    run_study,
)
from aicsm_jax.tasks import check_task, load_task

ROOT = Path(__file__).resolve().parents[1]
FACTORY = "examples.reach_task:make_task"
HORIZON = 1.0  # s, the whole reach (with MuJoCo C the compile takes the time)
CFG = LearnerConfig(
    n_updates=3, n_init_updates=2, n_rollouts=3, n_best=3, gp_steps=5, gp_restarts=1
)
# The flags of the same study on the command line.
FLAGS = ["--task", FACTORY, "--backend", "c", "--horizon", str(HORIZON)]
FLAGS += ["--seeds", "2", "--updates", "3", "--init-updates", "2", "--rollouts", "3"]
FLAGS += ["--chunk", "3", "--gp-steps", "5", "--gp-restarts", "1"]
FLAGS += ["--learner", "active,random", "--quiet", "--no-compile-cache"]


@pytest.fixture(autouse=True)
def from_the_repository_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # where the README runs the example from


def _spec():
    return StudySpec(
        task=FACTORY,
        learner=CFG,
        n_seeds=2,
        chunk=3,
        task_kwargs={"backend": "c", "horizon": HORIZON},
        batch_mode="vmap",
        learners=("active", "random"),
    )


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("reach")
    return out, run_study(_spec(), out, progress=None)


@pytest.fixture(scope="module")
def task():
    return load_task(FACTORY, backend="c", horizon=HORIZON)


def test_the_example_meets_the_protocol_and_is_short(task):
    check_task(task)  # load_task checks too; an explicit call documents it
    assert task.name == "reach" and task.n_params == 60
    assert task.tau0 in task.tau_values and len(task.tau_values) == 7
    assert len((ROOT / "examples" / "reach_task.py").read_text().splitlines()) < 150


def test_the_demo_reaches_near_the_target_at_tau0_only(task):
    taus = np.array([40.0, 55.0, 70.0], np.float32)
    res = task.rollout(np.repeat(task.demo_theta()[None], 3, axis=0), taus)
    d = np.asarray(res.distance)
    assert 0.04 < d[1] < 0.08, d  # 5.6 cm: close, not yet a success (< 2 cm)
    assert d[0] > 1.5 * d[1] and d[2] > 1.5 * d[1], d
    assert not np.any(res.success) and not np.any(res.diverged)
    np.testing.assert_allclose(res.reward_exp, np.exp(res.reward_lin), rtol=1e-5)


def test_active_and_random_run_on_the_example(study):
    out, hist = study
    K, U = 7, CFG.n_updates
    assert set(hist) == {"active", "random"}
    for name, h in hist.items():
        assert h["reward_exp"].shape == (2, U, K) and h["sp_exp"].shape == (2, U)
        assert np.all(np.isfinite(h["reward_exp"])) and np.all(h["reward_exp"] > 0)
        assert np.all(h["reward_lin"] < 0) and np.all(np.isfinite(h["reward_lin"]))
        res = load_results(out / name)
        np.testing.assert_allclose(res["sp_exp"], h["sp_exp"])
        meta = json.loads((out / name / "config.json").read_text())
        assert meta["spec"]["task"] == FACTORY  # recorded as given
        assert meta["fingerprint"] == fingerprint(_spec().parts()[name])
    # the spec's factory string rebuilds the task: the learned CSM's policy
    theta = export.csm_policy(load_results(out / "active"), 0, 60.0)
    assert theta.shape == (60,) and np.all(np.isfinite(theta))
    # the initial run is on tau0 for both; afterwards the learners choose
    assert np.all(hist["active"]["task"][:, : CFG.n_init_updates] == 55.0)
    assert np.all(hist["random"]["task"][:, : CFG.n_init_updates] == 55.0)


def test_the_cli_runs_the_example_by_its_factory(study, capsys):
    out, hist = study
    # The same study from the command line: its spec is the same, so it is
    # the finished study, read back (nothing is run again).
    assert cli.main(["run", *FLAGS, "--out", str(out), "--resume"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for name in ("active", "random"):
        assert summary[name]["fingerprint"] == fingerprint(_spec().parts()[name])
        got = summary[name]["final_sp_exp_mean"]
        assert got == pytest.approx(hist[name]["sp_exp"][:, -1].mean())


def test_resume_refuses_the_example_with_other_settings(study):
    out, _ = study
    other = dataclasses.replace(_spec(), task_kwargs={"backend": "c", "horizon": 0.9})
    with pytest.raises(ResultsError, match="different study"):
        run_study(other, out, resume=True, progress=None)


def test_the_parsers_take_the_factory():
    args = cli.build_parser().parse_args(["run", "--task", FACTORY, "--out", "x"])
    assert args.task == FACTORY
    p = experiments_cli.build_parser()
    assert p.parse_args(["active-vs-random", "--task", FACTORY]).task == [FACTORY]
