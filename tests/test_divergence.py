"""No divergence is silent: a user task whose physics returns NaN at one task
parameter is counted per update, warned of, totalled, and stops the study
unless it is told to go on (toy task, tiny sizes)."""

import json

import numpy as np
import pytest

from aicsm_jax import cli
from aicsm_jax.analysis import MAX_DIVERGED_SHARE, divergence_totals
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import DivergenceError, StudySpec, load_results, run_study

CFG = LearnerConfig(
    learner="random",
    n_updates=4,
    n_init_updates=2,
    n_rollouts=4,
    n_best=4,
    gp_steps=10,
    gp_restarts=1,
)
S, N = 2, CFG.n_rollouts

# The user task as a module, for the command line's "module:factory".
TASK_MODULE = '''
import jax
import jax.numpy as jnp

from aicsm_jax.tasks import make_task as builtin
from aicsm_jax.tasks.base import scored

BAD_TAU = 43.0  # the last point of the toy grid, not tau0


class NanAtOneTau:
    """The toy task whose physics comes back NaN at BAD_TAU; scored as the
    built-in tasks score their worlds (base.scored: worst rewards, diverged)."""

    def __init__(self):
        self._toy = toy = builtin("toy")
        self.name, self.units, self.n_params = "nan_at_43", toy.units, toy.n_params
        self.tau_values, self.tau0 = toy.tau_values, toy.tau0
        self.tau_low, self.tau_high = toy.tau_low, toy.tau_high
        self.demo_theta, self.exploration_std = toy.demo_theta, toy.exploration_std

    def evaluate(self, thetas, taus):
        r = self._toy.evaluate(thetas, taus)
        d = jnp.where(jnp.abs(taus - BAD_TAU) < 1e-3, jnp.nan, r.distance)
        sum_v = 10.0 * jnp.mean(jnp.abs(thetas), axis=-1)
        false = jnp.zeros_like(r.success)
        return jax.vmap(scored)(d, sum_v, false, ~false, r.success)


def make_task():
    return NanAtOneTau()
'''


@pytest.fixture()
def nan_task(tmp_path, monkeypatch):
    (tmp_path / "nan_task_mod.py").write_text(TASK_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    import nan_task_mod

    return importlib.reload(nan_task_mod)


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if "warning:" in line]


def test_histories_count_every_diverged_rollout_where_it_diverged(
    nan_task, tmp_path, capsys
):
    task = nan_task.make_task()
    taus = np.asarray(task.tau_values)
    K, bad = taus.size, int(np.argmin(np.abs(taus - nan_task.BAD_TAU)))
    spec = StudySpec(task=task, learner=CFG, n_seeds=S, chunk=2)
    hist = run_study(spec, tmp_path / "s", progress=None, allow_divergence=True)

    # The evaluation diverges at the bad tau after every update, nowhere else.
    want_eval = np.zeros((S, CFG.n_updates, K), bool)
    want_eval[:, :, bad] = True
    np.testing.assert_array_equal(hist["diverged_eval"], want_eval)
    # Every PoWER rollout of an update practising the bad tau diverges.
    practised = np.abs(hist["task"] - nan_task.BAD_TAU) < 1e-3  # (S, U)
    want_power = np.zeros((S, CFG.n_updates, K), np.int32)
    want_power[:, :, bad] = N * practised
    np.testing.assert_array_equal(hist["diverged_power"], want_power)

    # One warning line, at update 1: the two seeds' evaluations at 43 cm.
    (line,) = _warnings(capsys.readouterr().err)
    assert f"2 of {S * (N + K)} rollouts diverged at update 1" in line
    assert "(PoWER 0, evaluation 2) at task parameter 43 (2) cm" in line
    assert "scored as the worst result" in line

    # The results on disk carry the same counts and the totals.
    res = load_results(tmp_path / "s")
    np.testing.assert_array_equal(res["diverged_power"], want_power)
    tot = divergence_totals(res, N)
    assert tot["diverged_eval"] == S * CFG.n_updates
    assert tot["diverged_power"] == N * int(practised.sum())
    assert tot["rollouts"] == S * CFG.n_updates * (N + K)
    assert tot["first_update"] == 1 and tot["taus"] == [43.0]


def test_a_study_over_the_limit_stops_and_resumes_when_allowed(nan_task, tmp_path):
    spec = StudySpec(task=nan_task.make_task(), learner=CFG, n_seeds=S, chunk=2)
    assert 2 / (S * (N + 15)) > MAX_DIVERGED_SHARE  # the test's share is over it
    with pytest.raises(DivergenceError, match=r"update 1 .*--allow-divergence"):
        run_study(spec, tmp_path / "s", progress=None)
    # The chunk that diverged was kept; going on resumes it.
    assert json.loads((tmp_path / "s" / "config.json").read_text())["updates_done"] == 2
    hist = run_study(
        spec, tmp_path / "s", resume=True, progress=None, allow_divergence=True
    )
    assert hist["diverged_eval"].shape[1] == CFG.n_updates


def test_joint_study_warns_per_learner_and_the_cli_reports_totals(
    nan_task, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    argv = ["run", "--task", "nan_task_mod:make_task", "--seeds", str(S)]
    argv += ["--updates", "4", "--init-updates", "2", "--rollouts", "4"]
    argv += ["--n-best", "4", "--chunk", "2", "--gp-steps", "10"]
    argv += ["--gp-restarts", "1", "--no-compile-cache", "--quiet"]
    argv += ["--learner", "active,random"]
    # Without the flag: one warning per learner, then a one-line error.
    with pytest.raises(SystemExit) as e:
        cli.main([*argv, "--out", str(tmp_path / "a")])
    msg = str(e.value.code)
    assert msg.startswith("error: [nan_task_mod:make_task/") and "\n" not in msg
    assert "diverged at update 1" in msg and "--allow-divergence" in msg
    assert len(_warnings(capsys.readouterr().err)) == 1  # stopped at the first
    # With it: the study ends; its summary gives the totals per learner.
    assert cli.main([*argv, "--out", str(tmp_path / "b"), "--allow-divergence"]) == 0
    out, err = capsys.readouterr()
    assert len(_warnings(err)) == 2
    summary = json.loads(out)
    for name in ("active", "random"):
        div = summary[name]["divergence"]
        assert div["diverged_eval"] == S * CFG.n_updates and div["taus"] == [43.0]
        assert div["first_update"] == 1 and div["max_update_share"] > 0
        assert "final_success_rate_mean" in summary[name]


def test_results_written_before_divergence_was_recorded_still_load(tmp_path):
    spec = StudySpec(task="toy", learner=CFG, n_seeds=S, chunk=2)
    run_study(spec, tmp_path / "s", progress=None)
    path = tmp_path / "s" / "results.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if not k.startswith("diverged_")}
    np.savez(path, **arrays)
    res = load_results(tmp_path / "s")
    assert not res["diverged_power"].any() and not res["divergence_recorded"]
    assert divergence_totals(res, N)["diverged"] is None  # "not recorded"


def test_the_report_gives_the_totals_or_says_they_were_not_recorded():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "results_report.py"
    spec = importlib.util.spec_from_file_location("results_report_div", path)
    rr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rr)
    d = {
        "rollouts": 1900,
        "diverged": 30,
        "diverged_power": 22,
        "diverged_eval": 8,
        "max_update_share": 0.04,
        "first_update": 3,
        "taus": [43.0],
    }
    text = rr.diverged_text({"studies": {}, "divergence": {"active": d}})
    assert text == (
        "active: 30 of 1,900 (PoWER 22, evaluation 8; first at update 3, at "
        "tau 43.0; at most 4 % of one update's rollouts)"
    )
    old = {"active": dict.fromkeys(d)}
    assert rr.diverged_text({"divergence": old}) == "active: not recorded"
    assert rr.diverged_text({"studies": {"a": "x"}}).startswith("not recorded")


def test_power_runs_count_their_diverged_rollouts(nan_task, capsys):
    import jax
    import jax.numpy as jnp

    from aicsm_jax import power_curves
    from aicsm_jax.analysis import power_divergence_totals

    task = nan_task.make_task()
    U, n_roll, taus = 3, 4, np.array([float(task.tau0), nan_task.BAD_TAU], np.float32)
    cfg = power_curves.config(task, U, n_roll, 2)
    run = power_curves.make_power_curves(task, cfg)
    keys = power_curves.fold_in_keys(jax.random.split(jax.random.PRNGKey(0), 2), U)
    cur = run(keys, jnp.asarray(taus))
    np.testing.assert_array_equal(cur.diverged_rollouts[1:], [[0, n_roll]] * U)
    assert not np.asarray(cur.diverged_rollouts[0]).any()
    # leaves (U+1, S, T) as the experiments hold them: one seed, two taus
    cur = jax.tree.map(lambda x: np.asarray(x)[:, None], cur)
    tot = power_divergence_totals(cur, n_roll, taus)
    assert tot["diverged_power"] == U * n_roll
    assert tot["diverged_eval"] == U + 1  # the demo and each mean policy at 43
    assert tot["rollouts"] == 2 * (1 + U * (n_roll + 1))
    assert tot["first_update"] == 1 and tot["taus"] == [43.0]
    assert tot["max_update_share"] == (n_roll + 2) / (2 * (n_roll + 1))
    # the experiments' PoWER runs say so on stderr
    from aicsm_jax.experiments.power_runs import _warn_divergence

    _warn_divergence(task, cur, n_roll, taus)
    (line,) = _warnings(capsys.readouterr().err)
    assert "[nan_at_43/PoWER runs] 16 of 32 rollouts diverged" in line
    assert "at task parameter 43 cm" in line
