"""Studies: results on disk, resume, clear errors, plots, CLI, device sharding."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from aicsm_jax import cli
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import ResultsError, StudySpec, load_results, run_study

CFG = LearnerConfig(
    n_updates=6, n_init_updates=3, n_rollouts=6, n_best=6, gp_steps=20, gp_restarts=1
)
SPEC = StudySpec(task="toy", learner=CFG, n_seeds=3, chunk=2)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    hist = run_study(SPEC, out, progress=None)
    return out, hist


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
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    summary = json.loads(text[text.index("{") :])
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
