"""Nothing lost: interrupted, concurrent, mixed-up and oversized studies, and the
command line's one-line errors (toy task, tiny sizes)."""

import json
import shutil

import numpy as np
import pytest

from aicsm_jax import cli
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import ResultsError, StudySpec, load_results, run_study

CFG = LearnerConfig(
    n_updates=4, n_init_updates=2, n_rollouts=4, n_best=4, gp_steps=10, gp_restarts=1
)
SPEC = StudySpec(task="toy", learner=CFG, n_seeds=2, chunk=2)
OTHER = StudySpec(task="toy", learner=CFG, n_seeds=2, chunk=2, seed=7)
TOY = ["--task", "toy", "--seeds", "2", "--updates", "4", "--init-updates", "2"]
TOY += ["--rollouts", "4", "--n-best", "4", "--chunk", "2"]
TOY += ["--gp-steps", "10", "--gp-restarts", "1"]
TOY += ["--no-compile-cache", "--quiet"]


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """A finished study whose callback tried a second study on its folder, and a
    finished study with another seed."""
    root = tmp_path_factory.mktemp("rel")
    out = root / "a"
    seen = []

    def second_study(update, metrics):
        if update == 2:
            try:
                run_study(SPEC, out, resume=True, progress=None)
                seen.append("ran")
            except ResultsError as e:
                seen.append(e)

    hist = run_study(SPEC, out, progress=None, callback=second_study)
    run_study(OTHER, root / "b", progress=None)
    return out, root / "b", hist, seen


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def _set_config(folder, **kw):
    meta = json.loads((folder / "config.json").read_text())
    meta.update(kw)
    (folder / "config.json").write_text(json.dumps(meta))


# 1 ----------------------------------------------------------------------------------
def test_killed_between_checkpoint_and_config_of_last_chunk_finishes(studies, tmp_path):
    out, _, hist, _ = studies
    d = _copy(out, tmp_path / "d")
    # What a kill after checkpoint.npz and before config.json of the last chunk
    # leaves: results and checkpoint at 4 updates, the config at 2.
    _set_config(d, updates_done=2, complete=False)
    resumed = run_study(SPEC, d, resume=True, progress=None)
    np.testing.assert_array_equal(resumed["sp_exp"], hist["sp_exp"])
    res = load_results(d)  # was: "unfinished, resume it", forever
    assert res["meta"]["complete"] and res["meta"]["updates_done"] == 4


# 2 ----------------------------------------------------------------------------------
def test_a_second_study_on_a_locked_folder_is_refused(studies):
    out, _, _, seen = studies
    assert len(seen) == 1 and isinstance(seen[0], ResultsError), seen
    assert "in use by another study" in str(seen[0])
    # the lock goes with the study: resuming the finished folder now works
    run_study(SPEC, out, resume=True, progress=None)


# 3 ----------------------------------------------------------------------------------
def test_results_of_another_study_are_refused(studies, tmp_path):
    out, other, _, _ = studies
    d = _copy(out, tmp_path / "d")
    shutil.copy(other / "results.npz", d / "results.npz")
    with pytest.raises(ResultsError, match="another study"):
        load_results(d)


def test_results_with_fewer_updates_than_the_config_are_refused(studies, tmp_path):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    with np.load(d / "results.npz") as z:
        arrays = {k: z[k] for k in z.files}
    for k in ("sp_exp", "sp_lin", "success_rate", "task", "rollouts"):
        arrays[k] = arrays[k][:, :2]
    for k in ("reward_exp", "reward_lin", "eisp", "lr_params"):
        arrays[k] = arrays[k][:, :2]
    np.savez(d / "results.npz", **arrays)
    with pytest.raises(ResultsError, match="holds 2 policy updates but 4"):
        load_results(d)


def test_resume_from_the_checkpoint_of_another_study_is_refused(studies, tmp_path):
    out, other, _, _ = studies
    d = _copy(out, tmp_path / "d")
    _set_config(d, updates_done=2, complete=False)
    shutil.copy(other / "checkpoint.npz", d / "checkpoint.npz")
    with pytest.raises(ResultsError, match="checkpoint.npz is from another study"):
        run_study(SPEC, d, resume=True, progress=None)


# 4 ----------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [2**32, 2**64, -1])
def test_seed_outside_32_bits_is_refused(seed, tmp_path):
    spec = StudySpec(task="toy", learner=CFG, n_seeds=2, chunk=2, seed=seed)
    with pytest.raises(ValueError, match=r"seed must lie in \[0, 2\*\*32 - 1\]"):
        run_study(spec, tmp_path / "s", progress=None)
    assert not (tmp_path / "s" / "config.json").exists()


def test_cli_seed_outside_32_bits_is_one_line(tmp_path, capsys):
    argv = ["run", *TOY, "--seed", str(2**32), "--out", str(tmp_path / "s")]
    _one_line_error(capsys, argv, "seed must lie in [0, 2**32 - 1]")


# 5 ----------------------------------------------------------------------------------
def test_resume_without_config_is_refused(studies, tmp_path):
    out, _, _, _ = studies
    with pytest.raises(ResultsError, match="config.json is missing"):
        run_study(SPEC, tmp_path / "empty", resume=True, progress=None)
    d = _copy(out, tmp_path / "d")
    (d / "config.json").unlink()
    with pytest.raises(ResultsError, match="config.json is missing but it holds"):
        run_study(SPEC, d, resume=True, progress=None)
    with pytest.raises(ResultsError, match="--force"):
        run_study(SPEC, d, progress=None)  # results without a config: not overwritten


def test_resume_without_checkpoint_is_refused_unless_forced(studies, tmp_path):
    out, _, hist, _ = studies
    d = _copy(out, tmp_path / "d")
    (d / "checkpoint.npz").unlink()
    with pytest.raises(ResultsError, match="checkpoint.npz is missing"):
        run_study(SPEC, d, resume=True, progress=None)
    again = run_study(SPEC, d, resume=True, force=True, progress=None)
    np.testing.assert_allclose(again["sp_exp"], hist["sp_exp"], rtol=1e-6)
    assert load_results(d)["meta"]["complete"]


# 6 ----------------------------------------------------------------------------------
def test_c_model_cache_is_bounded():
    from aicsm_jax.tasks import make_task

    task = make_task("ball_in_cup", horizon=0.1)
    task._c_models.maxsize = 3
    sim = task._c_rollout()
    sim._state0.maxsize = 3
    for tau in np.linspace(29.0, 43.0, 8):
        task.c_model(tau)
        sim.state0(tau)
    # the three most recently used are kept
    assert set(task._c_models) == set(sim._state0) == {39.0, 41.0, 43.0}
    m = task.c_model(43.0)  # a hit keeps the same model
    assert task.c_model(43.0) is m


# 7 ----------------------------------------------------------------------------------
def _one_line_error(capsys, argv, match):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    msg = e.value.code  # printed on stderr, exit status 1, by the interpreter
    assert isinstance(msg, str) and msg.startswith("error: "), msg
    assert "\n" not in msg and match in msg, msg
    assert "Traceback" not in capsys.readouterr().err


@pytest.fixture()
def policy_files(tmp_path):
    files = {}
    np.savez(tmp_path / "p.npz", a=np.zeros(8))
    files["npz"] = (tmp_path / "p.npz", ".npz archive")
    (tmp_path / "p.txt").write_text("hello")
    files["text"] = (tmp_path / "p.txt", "not a NumPy file")
    (tmp_path / "p.npy").write_bytes(b"")
    files["empty"] = (tmp_path / "p.npy", "is empty")
    np.save(tmp_path / "obj.npy", np.array([object()] * 8), allow_pickle=True)
    files["object"] = (tmp_path / "obj.npy", "is not a .npy file")
    np.save(tmp_path / "c.npy", np.zeros(8, complex))
    files["complex"] = (tmp_path / "c.npy", "complex")
    np.save(tmp_path / "s.npy", np.array(["a"] * 8))
    files["strings"] = (tmp_path / "s.npy", "<U1")
    return files


@pytest.mark.parametrize(
    "kind", ["npz", "text", "empty", "object", "complex", "strings"]
)
def test_bad_policy_files_are_one_line_errors(policy_files, kind, capsys):
    path, match = policy_files[kind]
    argv = ["rollout", "--task", "toy", "--tau", "35", "--policy", str(path)]
    _one_line_error(capsys, argv, match)


def test_rollout_toy_with_the_c_backend_is_one_line(capsys):
    argv = ["rollout", "--task", "toy", "--tau", "35", "--backend", "c"]
    _one_line_error(capsys, argv, "no MuJoCo C path")


@pytest.mark.parametrize(
    "content,match",
    [
        (b"\xff\xfe{}", "unreadable"),
        (b"[1, 2]", "holds a list"),
        (b'{"format_version": 1}', "lacks ['spec', 'updates_done']"),
        (b'{"format_version": 1, "spec": 3, "updates_done": 0}', "not a study spec"),
    ],
)
def test_malformed_config_is_one_line(content, match, tmp_path, capsys):
    (tmp_path / "config.json").write_bytes(content)
    with pytest.raises(ResultsError, match="config"):
        load_results(tmp_path)
    _one_line_error(capsys, ["plot", str(tmp_path)], match)
    _one_line_error(capsys, ["run", *TOY, "--out", str(tmp_path), "--resume"], match)


def test_unwritable_out_is_one_line_before_the_study_is_built(tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    _one_line_error(
        capsys, ["run", *TOY, "--out", str(tmp_path / "file" / "s")], "--out"
    )


@pytest.mark.parametrize(
    "flags",
    [["--updates", "100000"], ["--seeds", "10000000"]],
    ids=["updates", "seeds"],
)
def test_sizes_that_cannot_fit_are_refused_with_the_number(
    flags, tmp_path, capsys, monkeypatch
):
    from aicsm_jax import study

    monkeypatch.setattr(study, "available_bytes", lambda: 16e9)  # any machine
    argv = ["run", *TOY, *flags, "--out", str(tmp_path / "s")]
    _one_line_error(capsys, argv, "16 GB are available")


def test_render_zero_frames_is_one_line(tmp_path, capsys):
    argv = ["render", "--task", "ball_in_cup", "--tau", "35", "--frames", "0"]
    _one_line_error(capsys, [*argv, "--out", str(tmp_path / "r.gif")], "--frames")


def test_keyboard_interrupt_stops_cleanly_and_says_how_to_resume(
    studies, tmp_path, capsys, monkeypatch
):
    from aicsm_jax import study

    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    _set_config(d, updates_done=2, complete=False)
    with np.load(d / "checkpoint.npz") as z:
        ck = {k: z[k] for k in z.files}
    ck["updates_done"] = np.int64(2)
    np.savez(d / "checkpoint.npz", **ck)  # (its state's own count stays 4)

    def interrupt(self, state, n, done):
        raise KeyboardInterrupt

    monkeypatch.setattr(study._Runner, "advance", interrupt)
    with pytest.raises(SystemExit) as e:
        cli.main(["run", *TOY, "--out", str(d), "--resume"])
    assert e.value.code == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "interrupted" in err and "--resume" in err and "2 of 4" in err


# 8 ----------------------------------------------------------------------------------
def test_stray_tmp_files_are_cleaned_on_the_next_start(studies, tmp_path):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    stray = [d / ".results.npz.k2j3h4ab.tmp", d / ".config.json.x8y9z0_q.tmp"]
    for p in stray:
        p.write_bytes(b"half a file")
    keep = d / "notes.tmp"
    keep.write_text("a user's file")
    run_study(SPEC, d, resume=True, progress=None)
    assert not any(p.exists() for p in stray)
    assert keep.exists()


def test_render_study_errors_are_one_line(studies, tmp_path, capsys):
    out, _, _, _ = studies
    argv = ["render", "--study", str(out), "--tau", "35", "--out", str(tmp_path / "r")]
    _one_line_error(capsys, argv, "no scene to render")


def test_progress_lines_name_the_studys_folder(tmp_path):
    """An ablation variant's progress says which variant it is, not 'active'."""
    lines: list[str] = []
    run_study(SPEC, tmp_path / "n_best_10", progress=lines.append)
    assert lines and all(ln.startswith("[toy/n_best_10] ") for ln in lines)
    lines.clear()
    run_study(SPEC, None, progress=lines.append)
    assert lines and all(ln.startswith("[toy/active] ") for ln in lines)
