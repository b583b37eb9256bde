"""Studies: results on disk, resume, clear errors, plots, CLI, device sharding."""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import cli
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import ResultsError, StudySpec, load_results, run_study

# The reward-GP fit's start and step at their values before those fields
# existed (spec.ADDED_FIELDS), so this study's spec is written without them,
# as a folder from before them is.
CFG = LearnerConfig(
    n_updates=6,
    n_init_updates=3,
    n_rollouts=6,
    n_best=6,
    gp_steps=20,
    gp_restarts=1,
    gp_learning_rate=0.1,
    gp_init_lengthscale=1.0,
    gp_init_noise=1e-2,
)
SPEC = StudySpec(task="toy", learner=CFG, n_seeds=3, chunk=2)


CALLS = []


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    hist = run_study(
        SPEC, out, progress=None, callback=lambda u, m: CALLS.append((u, m))
    )
    return out, hist


def test_callback_gets_every_update_with_per_seed_means(finished):
    _out, hist = finished
    assert [u for u, _ in CALLS] == list(range(1, CFG.n_updates + 1))
    for u, m in CALLS:
        assert m["sp_exp"] == pytest.approx(hist["sp_exp"][:, u - 1].mean())
        assert m["success_rate"] == pytest.approx(hist["success_rate"][:, u - 1].mean())
        assert m["sp_exp_std"] == pytest.approx(hist["sp_exp"][:, u - 1].std())


def test_writes_config_and_results(finished):
    out, hist = finished
    meta = json.loads((out / "config.json").read_text())
    assert meta["complete"] and meta["updates_done"] == CFG.n_updates
    assert meta["spec"]["learner"]["learner"] == "active"
    assert len(meta["seeds"]["keys"]) == SPEC.n_seeds
    assert "jax" in meta["versions"] and "mujoco" in meta["versions"]
    res = load_results(out)
    assert res["sp_exp"].shape == (SPEC.n_seeds, CFG.n_updates)
    np.testing.assert_allclose(res["sp_exp"], hist["sp_exp"])
    assert not list(out.glob(".*.tmp")), "temporary files left behind"


def test_resume_after_interruption_matches(finished, tmp_path):
    _out, hist = finished
    part = tmp_path / "part"
    spec_short = SPEC
    # interrupt: run the first chunk only, by a progress callback that raises
    calls = []

    def stop_after_first(line):
        calls.append(line)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(spec_short, part, progress=stop_after_first)
    meta = json.loads((part / "config.json").read_text())
    assert meta["updates_done"] == SPEC.chunk and not meta["complete"]
    with pytest.raises(FileExistsError):
        run_study(SPEC, part, progress=None)
    resumed = run_study(SPEC, part, resume=True, progress=None)
    np.testing.assert_allclose(resumed["sp_exp"], hist["sp_exp"], rtol=1e-5, atol=1e-6)
    assert load_results(part)["meta"]["complete"]


@pytest.mark.parametrize("written_as", ["without_the_field", "with_it_hashed"])
def test_a_study_written_before_a_learner_field_existed_resumes(
    finished, tmp_path, written_as
):
    """A folder whose spec lacks a field added later (or holds it at its old
    value, hashed the old way) is the same study: it resumes and ends equal."""
    import hashlib

    from aicsm_jax.spec import ADDED_FIELDS, FORMAT_VERSION, normal_json

    _out, hist = finished
    part = tmp_path / "part"

    def stop(line):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(SPEC, part, progress=stop)
    meta = json.loads((part / "config.json").read_text())
    spec = dict(meta["spec"], learner=dict(meta["spec"]["learner"]))
    assert not set(ADDED_FIELDS) & set(spec["learner"])  # written canonical
    if written_as == "with_it_hashed":
        spec["learner"].update(ADDED_FIELDS)
    blob = json.dumps(
        {"format_version": FORMAT_VERSION, "spec": normal_json(spec)},
        sort_keys=True,
        default=str,
    )
    old_fp = hashlib.sha256(blob.encode()).hexdigest()[:16]
    meta.update(spec=spec, fingerprint=old_fp)
    (part / "config.json").write_text(json.dumps(meta))
    for name in ("checkpoint.npz", "results.npz"):  # as such a folder holds them
        with np.load(part / name) as f:
            arrays = dict(f)
        arrays["fingerprint"] = np.str_(old_fp)
        np.savez(part / name, **arrays)
    resumed = run_study(SPEC, part, resume=True, progress=None)
    np.testing.assert_allclose(resumed["sp_exp"], hist["sp_exp"], rtol=1e-5, atol=1e-6)
    assert load_results(part)["meta"]["complete"]
    # a field away from its old value is another study
    other = StudySpec(
        task="toy", learner=CFG.replace(power_reuse=False), n_seeds=3, chunk=2
    )
    with pytest.raises(ResultsError, match="different study"):
        run_study(other, part, resume=True, progress=None)


def test_spec_reads_back_what_it_ran_before_and_after_the_reward_gp_start():
    """A learner spec without the reward-GP start fields (written before they
    existed) reads back at the fit those studies ran, not at today's default;
    today's default is written out and reads back as itself."""
    from aicsm_jax.spec import ADDED_FIELDS

    new = StudySpec(task="toy", learner=LearnerConfig(), n_seeds=2)
    d = new.to_json()
    assert d["learner"]["gp_learning_rate"] == LearnerConfig().gp_learning_rate
    assert StudySpec.from_json(d) == new
    old = dict(
        d,
        learner={
            k: v
            for k, v in d["learner"].items()
            if not k.startswith("gp_init") and k != "gp_learning_rate"
        },
    )
    back = StudySpec.from_json(old).learner
    assert back.gp_learning_rate == ADDED_FIELDS["gp_learning_rate"] == 0.1
    assert (back.gp_init_lengthscale, back.gp_init_noise) == (1.0, 1e-2)
    assert back != LearnerConfig()


def test_resume_with_other_settings_refused(finished):
    out, _ = finished
    other = StudySpec(task="toy", learner=CFG.replace(delta=1), n_seeds=3, chunk=2)
    with pytest.raises(ResultsError, match="different study"):
        run_study(other, out, resume=True, progress=None)


def test_corrupt_and_missing_results_give_clear_errors(finished, tmp_path):
    out, _ = finished
    with pytest.raises(ResultsError, match="missing"):
        load_results(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.json").write_text((out / "config.json").read_text())
    data = (out / "results.npz").read_bytes()
    (bad / "results.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultsError, match="unreadable or truncated"):
        load_results(bad)
    (bad / "config.json").write_text("{not json")
    with pytest.raises(ResultsError, match="unreadable"):
        load_results(bad)
    meta = json.loads((out / "config.json").read_text())
    meta["format_version"] = 999
    (bad / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ResultsError, match="version"):
        load_results(bad)


def test_plot_cli_draws_pngs(finished, tmp_path):
    out, _ = finished
    assert cli.main(["plot", str(out), str(out), "--out", str(tmp_path)]) == 0
    for name in ("skill_performance.png", "success_rate.png", "tasks_practised.png"):
        p = tmp_path / name
        assert p.is_file() and p.stat().st_size > 5000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_cli_on_missing_dir_is_clear(tmp_path, capsys):
    with pytest.raises(SystemExit, match="missing"):
        cli.main(["plot", str(tmp_path / "nope")])


def test_run_cli_toy(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = cli.main(
        [
            "run",
            "--task",
            "toy",
            "--learner",
            "random",
            "--seeds",
            "2",
            "--updates",
            "4",
            "--init-updates",
            "2",
            "--rollouts",
            "4",
            "--chunk",
            "2",
            "--out",
            str(out),
            "--no-compile-cache",
        ]
    )
    assert rc == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)  # stdout holds the summary only
    assert "compiling" in captured.err and "4/4" in captured.err  # the bar
    assert summary["out"] == str(out)
    assert 0.0 <= summary["final_success_rate_mean"] <= 1.0
    assert load_results(out)["sp_exp"].shape == (2, 4)


def test_sharded_over_four_cpu_devices_matches_one(finished, tmp_path):
    """Seeds sharded over 4 forced host devices give the one-device results."""
    _out, hist = finished
    script = textwrap.dedent(f"""
        import jax, numpy as np
        assert len(jax.devices()) == 4, jax.devices()
        from aicsm_jax.learners import LearnerConfig
        from aicsm_jax.study import StudySpec, run_study
        cfg = LearnerConfig(**{CFG.__dict__!r})
        spec = StudySpec(task="toy", learner=cfg, n_seeds=3, chunk=2)
        h = run_study(spec, None, progress=None)
        np.save({str(tmp_path / "sp.npy")!r}, h["sp_exp"])
    """)
    env = dict(os.environ)
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    env["JAX_PLATFORMS"] = "cpu"
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=600)
    sp4 = np.load(tmp_path / "sp.npy")
    np.testing.assert_allclose(sp4, hist["sp_exp"], rtol=1e-5, atol=1e-6)


def test_runner_refuses_an_update_count_that_is_not_the_states():
    """The block schedule follows the count passed to advance; a wrong one is an
    error, not a silently shifted schedule."""
    import jax

    from aicsm_jax.learners import Learner
    from aicsm_jax.study import _Runner, seed_keys
    from aicsm_jax.tasks import make_task

    runner = _Runner(Learner(make_task("toy"), CFG), 2, "auto")
    state = runner.init(seed_keys(0, 2))
    with pytest.raises(ResultsError, match="has done \\[0\\] updates, not 1"):
        runner.advance(state, 2, 1)
    state, _ = runner.advance(state, 2, 0)
    assert np.all(np.asarray(jax.device_get(state.update)) == 2)


def test_compiled_program_memory_is_checked_before_it_runs(monkeypatch):
    """Where a chunk's program is compiled anyway, its needs come from XLA's own
    memory analysis: a study whose compiled chunk needs more than the devices
    have is refused with the compiled figures, and nothing runs."""
    import jax

    from aicsm_jax import machine
    from aicsm_jax import study as study_mod
    from aicsm_jax.learners import Learner
    from aicsm_jax.study import _Runner, seed_keys
    from aicsm_jax.tasks import make_task

    runner = _Runner(Learner(make_task("toy"), CFG), 2, "auto")
    runner.check_memory = True
    state = runner.init(seed_keys(0, 2))
    prog = jax.jit(lambda x: (x * 2.0).sum()).lower(jnp.ones((64, 64))).compile()
    need = machine.compiled_bytes(prog)
    if need is None:
        pytest.skip("this JAX backend gives no memory analysis")
    assert need["arguments"] >= 64 * 64 * 4 and need["total"] >= need["arguments"]
    monkeypatch.setattr(machine, "available_bytes", lambda: 1000)
    with pytest.raises(ResultsError, match="by its compiled program") as e:
        runner.advance(state, 2, 0)
    assert "\n" not in str(e.value) and "1e-06 GB are available" in str(e.value)
    assert not runner._advance  # refused: no program kept, nothing ran
    monkeypatch.setattr(machine, "available_bytes", lambda: None)
    state, _ = runner.advance(state, 2, 0)  # unknown memory: it runs
    assert np.all(np.asarray(jax.device_get(state.update)) == 2)
    assert study_mod.check_compiled_memory is machine.check_compiled_memory


def test_export_csv_has_one_row_per_seed_update_and_tau(finished, tmp_path, capsys):
    import csv

    out, hist = finished
    assert cli.main(["export", str(out), "--format", "csv"]) == 0
    rows = list(csv.DictReader(capsys.readouterr().out.splitlines()))
    res = load_results(out)
    S, U, K = res["reward_exp"].shape
    assert len(rows) == S * U * K
    r = rows[(2 * U + 4) * K + 7]  # seed 2, update 5, the 8th task parameter
    assert (r["seed"], r["update"], r["task"], r["learner"]) == (
        "2",
        "5",
        "toy",
        "active",
    )
    assert float(r["tau"]) == res["tau_values"][7]
    assert float(r["reward_exp"]) == float(res["reward_exp"][2, 4, 7])
    assert float(r["reward_lin"]) == float(res["reward_lin"][2, 4, 7])
    assert float(r["task_practised"]) == float(res["task"][2, 4])
    assert float(r["sp_exp"]) == float(hist["sp_exp"][2, 4])
    assert cli.main(["export", str(out), "--out", str(tmp_path / "r.csv")]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "r.csv")
    assert len((tmp_path / "r.csv").read_text().splitlines()) == S * U * K + 1


def test_load_results_as_frame(finished):
    pd = pytest.importorskip("pandas")
    out, _ = finished
    df = load_results(out, as_frame=True)
    assert isinstance(df, pd.DataFrame)
    res = load_results(out)
    means = df.groupby(["seed", "update"])["reward_exp"].mean().to_numpy()
    np.testing.assert_allclose(means, res["sp_exp"].reshape(-1), rtol=1e-5)


def test_as_frame_without_pandas_says_so(finished, monkeypatch):
    out, _ = finished
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match="pip install pandas"):
        load_results(out, as_frame=True)


def test_saved_csm_gives_the_policies_of_the_last_update(finished):
    """The CSM refitted from each seed's saved database reproduces the rewards
    the history recorded at the last update (which ends mid-block here)."""
    from aicsm_jax.export import csm_policy
    from aicsm_jax.tasks import make_task

    out, _ = finished
    res = load_results(out)
    task = make_task("toy")
    for seed in range(SPEC.n_seeds):
        thetas = np.stack(
            [csm_policy(res, seed, float(t), task=task) for t in res["tau_values"]]
        )
        r = task.rollout(thetas, res["tau_values"])
        np.testing.assert_allclose(
            r.reward_exp, res["reward_exp"][seed, -1], rtol=1e-4, atol=1e-6
        )
    with pytest.raises(ValueError, match="seed must lie in"):
        csm_policy(res, SPEC.n_seeds, 35.0, task=task)
    with pytest.raises(ValueError, match="tau must lie in"):
        csm_policy(res, 0, 50.0, task=task)


# -- joint studies: several learners as one program ------------------------------
JOINT_CFG = CFG.replace(n_updates=4)
JOINT = StudySpec(
    task="toy", learner=JOINT_CFG, n_seeds=2, chunk=2, learners=("active", "random")
)
# The toy task's joint and separate runs agreed exactly (max |difference| 0.0
# over every history and database array, measured on a 2-core CPU); the joint
# program is another XLA program, so the test allows float32 rounding.
JOINT_ATOL = 1e-6


def _stop_at(update):
    def callback(u, metrics):
        assert set(metrics) == {"active", "random"}
        if u == update:
            raise KeyboardInterrupt

    return callback


def _assert_same(a: dict, b: dict):
    for k in ("sp_exp", "sp_lin", "success_rate", "reward_exp", "task", "rollouts"):
        np.testing.assert_allclose(a[k], b[k], atol=JOINT_ATOL, rtol=0, err_msg=k)
    np.testing.assert_allclose(a["eisp"], b["eisp"], atol=JOINT_ATOL, equal_nan=True)


@pytest.fixture(scope="module")
def joint(tmp_path_factory):
    """A joint study interrupted after its first chunk and resumed, and the
    separate study of each of its learners."""
    root = tmp_path_factory.mktemp("joint")
    with pytest.raises(KeyboardInterrupt):
        run_study(JOINT, root / "j", progress=None, callback=_stop_at(2))
    cut = {
        k: json.loads((root / "j" / k / "config.json").read_text())
        for k in JOINT.parts()
    }
    hist = run_study(JOINT, root / "j", resume=True, progress=None)
    sep = {
        k: run_study(part, root / k, progress=None) for k, part in JOINT.parts().items()
    }
    return root, cut, hist, sep


def test_joint_spec_parts_are_the_separate_studies():
    from aicsm_jax.study import fingerprint

    parts = JOINT.parts()
    assert list(parts) == ["active", "random"]
    assert parts["random"] == StudySpec(
        task="toy", learner=JOINT_CFG.replace(learner="random"), n_seeds=2, chunk=2
    )
    assert "learners" not in SPEC.to_json()  # single studies keep their fingerprint
    assert StudySpec.from_json(JOINT.to_json()) == JOINT
    assert fingerprint(JOINT) != fingerprint(parts["active"])
    two = StudySpec(task="toy", learner=JOINT_CFG, learners=(JOINT_CFG, JOINT_CFG))
    assert list(two.parts()) == ["active", "active_1"]


def test_joint_study_resumes_and_equals_the_separate_studies(joint):
    from aicsm_jax.study import fingerprint

    root, cut, hist, sep = joint
    assert set(hist) == {"active", "random"}
    for k, part in JOINT.parts().items():
        _assert_same(hist[k], sep[k])
        res = load_results(root / "j" / k)  # the same layout as a separate study
        _assert_same(res, sep[k])
        assert res["meta"]["fingerprint"] == fingerprint(part)
        assert res["meta"]["spec"] == json.loads(json.dumps(part.to_json()))
        assert res["meta"]["joint"] == ["active", "random"]
        assert res["meta"]["complete"] and res["sp_exp"].shape == (2, 4)
        alone = load_results(root / k)
        np.testing.assert_allclose(res["db_thetas"], alone["db_thetas"], atol=1e-6)
        assert cut[k]["updates_done"] == 2 and not cut[k]["complete"]


def test_joint_study_refuses_configs_that_differ_outside_joint_fields(tmp_path):
    bad = StudySpec(
        task="toy",
        learner=JOINT_CFG,
        learners=("active", JOINT_CFG.replace(learner="random", n_rollouts=4)),
    )
    with pytest.raises(ValueError, match="may differ only in"):
        run_study(bad, tmp_path / "b", progress=None)
    assert not (tmp_path / "b" / "active" / "config.json").exists()
    with pytest.raises(ValueError, match="learner names or LearnerConfigs"):
        StudySpec(task="toy", learners=(3,)).check()


def test_joint_study_folders_lock_and_refuse_like_single_ones(joint):
    root, *_ = joint
    with pytest.raises(FileExistsError, match="already holds a study"):
        run_study(JOINT, root / "j", progress=None)


@pytest.mark.slow
def test_joint_study_whose_folders_drifted_apart_resumes_each_alone(tmp_path):
    """An interruption between the learners' writes (here: one folder finished
    on its own) leaves the folders at different updates; each then resumes as
    a separate study, and the results still equal the separate studies'."""
    with pytest.raises(KeyboardInterrupt):
        run_study(JOINT, tmp_path / "j", progress=None, callback=_stop_at(2))
    parts = JOINT.parts()
    run_study(parts["random"], tmp_path / "j" / "random", resume=True, progress=None)
    hist = run_study(JOINT, tmp_path / "j", resume=True, progress=None)
    for k, part in parts.items():
        _assert_same(hist[k], run_study(part, None, progress=None))


def test_export_of_a_vector_tau_study_has_a_column_per_component(tmp_path):
    """A 2-D task's rows carry tau_0, tau_1 and the practised task's two parts."""
    import csv

    from aicsm_jax import export

    spec = StudySpec(
        task="toy",
        task_kwargs={"n_params": 4, "k": 2},
        learner=CFG.replace(n_updates=4, n_init_updates=2),
        n_seeds=2,
        chunk=2,
    )
    out = tmp_path / "s2"
    run_study(spec, out, progress=None)
    run_study(
        dataclasses.replace(spec, task_kwargs={"n_params": 4}),
        tmp_path / "one_d",
        progress=None,
    )
    res = load_results(out)
    S, U, K = res["reward_exp"].shape
    taus = np.asarray(res["tau_values"])
    assert taus.shape == (K, 2)
    cols = export.columns(res)
    assert "tau" not in cols and cols[5:7] == ("tau_0", "tau_1")
    assert cols[9:11] == ("task_practised_0", "task_practised_1")
    rows = list(csv.DictReader(export.to_csv(res).splitlines()))
    assert len(rows) == S * U * K and tuple(rows[0]) == cols
    r = rows[(1 * U + 2) * K + 3]  # seed 1, update 3, the 4th grid point
    assert (float(r["tau_0"]), float(r["tau_1"])) == tuple(taus[3])
    assert float(r["reward_exp"]) == float(res["reward_exp"][1, 2, 3])
    practised = np.asarray(res["task"])[1, 2]
    assert (float(r["task_practised_0"]), float(r["task_practised_1"])) == tuple(
        practised
    )
    with pytest.raises(SystemExit, match="their columns differ"):
        cli.main(["export", str(out), str(tmp_path / "one_d")])
    bad = {**res, "tau_values": taus[:-1]}
    with pytest.raises(ValueError, match="tau_values has shape"):
        export.to_rows(bad)
