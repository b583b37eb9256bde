"""Nothing lost: interrupted, concurrent, mixed-up and oversized studies, and the
command line's one-line errors (toy task, tiny sizes)."""

import contextlib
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
    from aicsm_jax.tasks import inspect, make_task

    task = make_task("ball_in_cup", horizon=0.1)
    inspect.c_models(task).maxsize = 3
    sim = inspect.c_rollout(task)
    sim._state0.maxsize = 3
    for tau in np.linspace(29.0, 43.0, 8):
        task.c_model(tau)
        sim.state0(tau)
    # the three most recently used are kept
    assert set(inspect.c_models(task)) == set(sim._state0) == {39.0, 41.0, 43.0}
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


# -- Trust: a results folder never runs code -----------------------------------------
MARKER_MOD = """
from aicsm_jax.tasks import make_task

def make(path, **kw):
    open(path, "w").write("code ran")
    return make_task("toy")
"""


def _as_user_task_study(src, dst, marker):
    """A copy of ``src`` whose config (and files, consistently fingerprinted)
    names a user factory that writes ``marker`` when called."""
    from aicsm_jax.spec import fingerprint

    d = _copy(src, dst)
    meta = json.loads((d / "config.json").read_text())
    meta["spec"]["task"] = "trust_marker_mod:make"
    meta["spec"]["task_kwargs"] = {"path": str(marker)}
    meta["fingerprint"] = fingerprint(meta["spec"])
    (d / "config.json").write_text(json.dumps(meta))
    with np.load(d / "results.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["fingerprint"] = np.str_(meta["fingerprint"])
    np.savez(d / "results.npz", **arrays)
    return d


@pytest.fixture()
def marker_module(tmp_path, monkeypatch):
    mods = tmp_path / "mods"
    mods.mkdir()
    (mods / "trust_marker_mod.py").write_text(MARKER_MOD)
    monkeypatch.syspath_prepend(str(mods))
    return tmp_path / "MARKER"


def test_render_of_a_folder_naming_a_user_factory_never_runs_it(
    studies, tmp_path, capsys, marker_module
):
    out, _, _, _ = studies
    d = _as_user_task_study(out, tmp_path / "evil", marker_module)
    argv = ["render", "--study", str(d), "--tau", "35", "--out", str(tmp_path / "r")]
    _one_line_error(capsys, argv, "--allow-code")
    assert not marker_module.exists()
    # consent given: the factory runs (then the toy task has no scene)
    _one_line_error(capsys, [*argv, "--allow-code"], "rendering needs")
    assert marker_module.exists()


def test_csm_policy_of_a_folder_naming_a_user_factory_never_runs_it(
    studies, tmp_path, marker_module
):
    from aicsm_jax import export
    from aicsm_jax.tasks import TaskError

    out, _, _, _ = studies
    res = load_results(_as_user_task_study(out, tmp_path / "evil", marker_module))
    with pytest.raises(TaskError, match="allow_code"):
        export.csm_policy(res, 0, 35.0)
    assert not marker_module.exists()


# -- Trust: writes never follow planted links ----------------------------------------
@pytest.mark.parametrize("dangling", [False, True], ids=["to-a-file", "dangling"])
def test_a_planted_lock_link_is_refused_and_its_target_untouched(
    dangling, tmp_path, capsys
):
    victim = tmp_path / "victim.txt"
    if not dangling:
        victim.write_text("precious")
    out = tmp_path / "s"
    out.mkdir()
    (out / ".aicsm_jax.lock").symlink_to(victim)
    _one_line_error(capsys, ["run", *TOY, "--out", str(out)], "symbolic link")
    if dangling:
        assert not victim.exists()
    else:
        assert victim.read_text() == "precious"


def test_a_hard_linked_lock_file_is_refused(tmp_path):
    from aicsm_jax.io import FolderLock

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / ".aicsm_jax.lock").hardlink_to(victim)
    with pytest.raises(OSError, match="not a plain file of its own"):
        FolderLock(tmp_path / "s").__enter__()
    assert victim.read_text() == "precious"


def test_plot_never_writes_through_a_planted_png_link(studies, tmp_path, capsys):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    victim = tmp_path / "victim.png"
    victim.write_text("precious")
    (d / "skill_performance.png").symlink_to(victim)
    cli.main(["plot", str(d)])
    assert victim.read_text() == "precious"
    png = d / "skill_performance.png"
    assert not png.is_symlink() and png.read_bytes()[:4] == b"\x89PNG"


def test_start_up_cleans_only_the_temp_files_this_package_names(studies, tmp_path):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    ours = d / ".checkpoint.npz.a1b2c3d4.tmp"
    ours.write_bytes(b"half a file")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    users = [d / ".my.notes.tmp", d / ".notes.txt.abcdefgh.tmp", d / ".x.y.tmp"]
    for p in users:
        p.write_text("a user's file")
    link = d / ".results.npz.zzzzzzzz.tmp"  # a link named like ours: not deleted
    link.symlink_to(victim)
    run_study(SPEC, d, resume=True, progress=None)
    assert not ours.exists()
    assert all(p.exists() for p in users) and link.is_symlink()
    assert victim.read_text() == "precious"


# -- Trust: the fingerprint hole -----------------------------------------------------
def test_a_config_without_fingerprint_is_refused_and_force_adopts_only_its_own(
    studies, tmp_path, capsys
):
    out, other, _, _ = studies
    # another study's checkpoint and results under this study's spec, no fingerprint
    d = _copy(other, tmp_path / "d")
    meta = json.loads((d / "config.json").read_text())
    meta["spec"] = json.loads((out / "config.json").read_text())["spec"]
    del meta["fingerprint"]
    meta.update(updates_done=2, complete=False)
    (d / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ResultsError, match="has no fingerprint.*--force"):
        run_study(SPEC, d, resume=True, progress=None)
    with pytest.raises(ResultsError, match="from another study"):
        run_study(SPEC, d, resume=True, force=True, progress=None)
    _one_line_error(capsys, ["plot", str(d), "--partial"], "has no fingerprint")
    # its own files: adopted, and the study finishes
    e = _copy(out, tmp_path / "e")
    _set_config(e, updates_done=2, complete=False)
    meta = json.loads((e / "config.json").read_text())
    del meta["fingerprint"]
    (e / "config.json").write_text(json.dumps(meta))
    run_study(SPEC, e, resume=True, force=True, progress=None)
    assert load_results(e)["meta"]["complete"]


# -- Trust: bounded work -------------------------------------------------------------
def test_render_sizes_are_bounded_before_work(tmp_path, capsys):
    base = ["render", "--task", "ball_in_cup", "--tau", "35", "--out"]
    base.append(str(tmp_path / "r.gif"))
    _one_line_error(capsys, [*base, "--horizon", "1e9"], "shorter --horizon")
    _one_line_error(
        capsys,
        [*base, "--horizon", "0.1", "--frames", "1000000000"],
        "must be at most the rollout's",
    )
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("cmd", ["run", "rollout"])
def test_a_horizon_that_cannot_fit_is_one_line(cmd, tmp_path, capsys):
    if cmd == "run":
        argv = ["run", *TOY[2:], "--task", "ball_in_cup", "--backend", "c"]
        argv += ["--out", str(tmp_path / "s")]
    else:
        argv = ["rollout", "--task", "ball_in_cup", "--backend", "c", "--tau", "35"]
    _one_line_error(capsys, [*argv, "--horizon", "1e9"], "shorter --horizon")


# -- Trust: no tracebacks ------------------------------------------------------------
FAULTY_MOD = """
import sys
import numpy as np
from aicsm_jax.tasks import make_task

def boom(**kw):
    raise RuntimeError("boom")

def sysexit(**kw):
    sys.exit(0)

class _Wrap:
    def __init__(self, bad):
        self._t, self._bad, self.name = make_task("toy"), bad, "wrapped_" + bad
    def __getattr__(self, k):
        return getattr(self._t, k)
    def evaluate(self, thetas, taus):
        r = self._t.evaluate(thetas, taus)
        if self._bad == "nan":
            return r._replace(reward_exp=r.reward_exp * float("nan"))
        return r._replace(reward_exp=r.reward_exp * 0 + 5.0)

def nan_task(**kw):
    return _Wrap("nan")

def bad_range(**kw):
    return _Wrap("range")
"""


@pytest.fixture()
def faulty_module(tmp_path, monkeypatch):
    mods = tmp_path / "mods"
    mods.mkdir()
    (mods / "trust_faulty_mod.py").write_text(FAULTY_MOD)
    (mods / "trust_raise_mod.py").write_text("raise ImportError('cannot')\n")
    (mods / "trust_exit_mod.py").write_text("import sys\nsys.exit(3)\n")
    monkeypatch.syspath_prepend(str(mods))


@pytest.mark.parametrize(
    "task,match",
    [
        ("trust_faulty_mod:boom", "RuntimeError: boom"),
        ("trust_faulty_mod:sysexit", "it called sys.exit(0)"),
        ("trust_raise_mod:make", "cannot import module"),
        ("trust_exit_mod:make", "it called sys.exit(3)"),
        ("trust_faulty_mod:nan_task", "'wrapped_nan'"),
        ("trust_faulty_mod:bad_range", "reward_exp is 5.0"),
    ],
)
def test_a_user_task_that_fails_is_one_line(
    task, match, faulty_module, tmp_path, capsys
):
    argv = ["run", *TOY[2:], "--task", task, "--out", str(tmp_path / "s")]
    _one_line_error(capsys, argv, match)
    assert not (tmp_path / "s" / "results.npz").exists()


def test_a_chunk_with_bad_rewards_stops_the_study_with_the_tasks_name():
    from aicsm_jax.learners import History
    from aicsm_jax.study_checks import check_chunk as _check_chunk
    from aicsm_jax.tasks import TaskError, make_task

    toy = make_task("toy")
    K = len(toy.tau_values)
    ok = np.full((2, 2, K), 0.5, np.float32)
    hist = History(*[ok] * len(History._fields))._replace(reward_lin=-ok)
    _check_chunk(toy, hist, 4)
    bad = ok.copy()
    bad[1, 1, 3] = np.nan
    with pytest.raises(
        TaskError,
        match=r"'toy' returned reward_exp nan at tau .* "
        r"\(seed 1, update 6\)",
    ):
        _check_chunk(toy, hist._replace(reward_exp=bad), 4)
    with pytest.raises(TaskError, match="reward_lin 0.5"):
        _check_chunk(toy, hist._replace(reward_lin=ok), 4)


@pytest.mark.slow
def test_nan_rewards_mid_study_stop_it_with_the_tasks_name(tmp_path):
    from aicsm_jax.tasks import TaskError, make_task

    toy = make_task("toy")
    demo = np.asarray(toy.demo_theta())

    class Late:  # right on its demonstration; NaN at the last tau once it moves
        name, units, n_params = "late_nan", toy.units, toy.n_params
        tau_values, tau_low, tau_high, tau0 = (
            toy.tau_values,
            toy.tau_low,
            toy.tau_high,
            toy.tau0,
        )
        demo_theta, exploration_std = toy.demo_theta, toy.exploration_std

        def evaluate(self, thetas, taus):
            import jax.numpy as jnp

            r = toy.evaluate(thetas, taus)
            moved = jnp.any(thetas != demo, axis=-1)
            bad = moved & (taus >= float(toy.tau_values[-1]) - 1e-3)  # not tau0
            return r._replace(reward_exp=jnp.where(bad, jnp.nan, r.reward_exp))

    spec = StudySpec(task=Late(), learner=CFG, n_seeds=2, chunk=2)
    with pytest.raises(TaskError, match=r"'late_nan' returned reward_exp nan"):
        run_study(spec, tmp_path / "s", progress=None)


def test_checkpoints_of_the_wrong_dtype_or_count_are_one_line(
    studies, tmp_path, capsys
):
    out, _, _, _ = studies
    for k, edit, match in [
        (
            "int",
            lambda a: a.update(
                {
                    n: a[n].astype(np.int32)
                    for n in a
                    if n.startswith("state") and a[n].dtype.kind == "f"
                }
            ),
            "is int32",
        ),
        ("neg", lambda a: a.update(updates_done=np.int64(-4)), "records -4"),
        ("str", lambda a: a.update(updates_done=np.str_("four")), "records"),
        (
            "nan",
            lambda a: a.update(
                {
                    n: a[n] * np.nan
                    for n in a
                    if n.startswith("state") and a[n].dtype.kind == "f"
                }
            ),
            "non-finite policy",
        ),
    ]:
        d = _copy(out, tmp_path / k)
        _set_config(d, updates_done=2, complete=False)
        with np.load(d / "checkpoint.npz") as z:
            ck = {n: z[n] for n in z.files}
        edit(ck)
        np.savez(d / "checkpoint.npz", **ck)
        _one_line_error(capsys, ["run", *TOY, "--out", str(d), "--resume"], match)


@pytest.mark.parametrize(
    "edit,match",
    [
        ({"updates_done": None}, "updates_done None"),
        ({"updates_done": 99}, "updates_done 99"),
        ({"fingerprint": 7}, "fingerprint 7"),
    ],
)
def test_bad_config_values_are_one_line(studies, tmp_path, capsys, edit, match):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    _set_config(d, **edit)
    _one_line_error(capsys, ["plot", str(d)], match)


def test_bad_results_arrays_are_one_line(studies, tmp_path, capsys):
    out, _, _, _ = studies
    for k, edit, match in [
        (
            "rows",
            lambda a: a.update(sp_exp=np.concatenate([a["sp_exp"]] * 2)),
            "expected numbers of shape (2, 4",
        ),
        ("nan", lambda a: a.update(sp_exp=a["sp_exp"] * np.nan), "sp_exp is nan"),
    ]:
        d = _copy(out, tmp_path / k)
        with np.load(d / "results.npz") as z:
            arrays = {n: z[n] for n in z.files}
        edit(arrays)
        np.savez(d / "results.npz", **arrays)
        _one_line_error(capsys, ["plot", str(d)], match)
        _one_line_error(capsys, ["export", str(d)], match)


def test_plot_into_an_unwritable_place_is_one_line(studies, tmp_path, capsys):
    out, _, _, _ = studies
    (tmp_path / "file").write_text("not a folder")
    argv = ["plot", str(out), "--out", str(tmp_path / "file" / "figs")]
    _one_line_error(capsys, argv, "has a file where a folder is needed")


@pytest.mark.parametrize(
    "flags,match",
    [
        (["--seeds", "0"], "--seeds must lie in [1"),
        (["--updates", "-1"], "--updates must lie in [1"),
        (["--seed", "4294967296"], "--seed must lie in [0, 2**32 - 1]"),
        (["--toy-params", "0"], "--toy-params must lie in [1"),
        (["--step-ms", "nan", "--dry-run"], "--step-ms must be a finite number"),
        (["--c-step-us", "-1", "--dry-run"], "--c-step-us must be a finite number"),
        (["--out", ""], "--out must name a folder"),
    ],
)
def test_experiment_bad_numbers_are_one_line(flags, match, tmp_path, capsys):
    argv = ["experiment", "active-vs-random", "--task", "toy", "--scale", "small"]
    argv += ["--no-compile-cache", "--out", str(tmp_path / "e"), *flags]
    _one_line_error(capsys, argv, match)


def test_experiment_with_a_garbage_result_json_is_one_line(tmp_path, capsys):
    r = tmp_path / "e" / "active-vs-random" / "toy"
    r.mkdir(parents=True)
    (r / "result.json").write_text("{garbage")
    argv = ["experiment", "active-vs-random", "--task", "toy", "--scale", "small"]
    argv += ["--no-compile-cache", "--out", str(tmp_path / "e")]
    _one_line_error(capsys, argv, "is unreadable or truncated")


def _signal_at_advance(monkeypatch, signum):
    import os

    from aicsm_jax import study

    def advance(self, state, n, done):
        os.kill(os.getpid(), signum)
        import time

        time.sleep(5)  # the handler interrupts this
        raise AssertionError("the signal did not stop the study")

    monkeypatch.setattr(study._Runner, "advance", advance)


@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_sigterm_and_ctrl_c_give_the_resume_hint(
    name, studies, tmp_path, capsys, monkeypatch
):
    import signal
    import sys

    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    _set_config(d, updates_done=2, complete=False)
    with np.load(d / "checkpoint.npz") as z:
        ck = {k: z[k] for k in z.files}
    ck["updates_done"] = np.int64(2)
    np.savez(d / "checkpoint.npz", **ck)
    signum = getattr(signal, name)
    _signal_at_advance(monkeypatch, signum)
    # once stopped, main ignores further signals: put back the handlers found
    found = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    hook = sys.unraisablehook
    try:
        with pytest.raises(SystemExit) as e:
            cli.main(["run", *TOY, "--out", str(d), "--resume"])
    finally:
        for s, handler in found.items():
            signal.signal(s, handler)
        sys.unraisablehook = hook
    assert e.value.code == 128 + signum
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--resume" in err and "2 of 4" in err


def test_ctrl_c_while_starting_is_one_line_and_never_swallowed(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "aicsm_jax.cli",
            "run",
            *TOY,
            "--out",
            str(tmp_path / "s"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    time.sleep(0.8)  # importing JAX
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err


# -- Trust: nothing silent -----------------------------------------------------------
@pytest.mark.parametrize(
    "flag,value,match",
    [
        ("--gp-learning-rate", "nan", "--gp-learning-rate must be a finite"),
        ("--gp-learning-rate", "-0.2", "--gp-learning-rate must be > 0"),
        ("--gp-init-noise", "inf", "--gp-init-noise must be a finite"),
        ("--sigma-decay", "inf", "--sigma-decay must be a finite"),
        ("--c-d", "-inf", "--c-d must be a finite"),
        ("--updates", "3000000000", "at most 2**31 - 1"),
        ("--horizon", "nan", "--horizon must be a finite number"),
        # the study spec's refusals, by the flag users type (--seeds), not
        # the field it sets (n_seeds)
        ("--seeds", "0", "error: --seeds must be >= 1, got 0"),
        ("--n-seeds", "0", "error: --seeds must be >= 1, got 0"),
        ("--chunk", "-1", "error: --chunk must be >= 1, got -1"),
        ("--updates", "1", "error: --updates (1) must be >= n_init_updates (2)"),
    ],
)
def test_numeric_flags_out_of_range_are_one_line(flag, value, match, tmp_path, capsys):
    argv = ["run", *TOY, f"{flag}={value}", "--out", str(tmp_path / "s")]
    _one_line_error(capsys, argv, match)
    assert not (tmp_path / "s").exists()


def test_learner_config_numbers_are_validated():
    for kw in [
        {"gp_learning_rate": float("nan")},
        {"gp_init_noise": float("inf")},
        {"sigma_scale": 1e39},
        {"gp_steps": 0},
        {"gp_restarts": 0},
    ]:
        with pytest.raises(ValueError, match=next(iter(kw))):
            LearnerConfig(**kw).validate()


def test_out_empty_is_refused(tmp_path, capsys, monkeypatch, studies):
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, ["run", *TOY, "--out", ""], "--out must name")
    _one_line_error(capsys, ["plot", str(studies[0]), "--out", ""], "--out must name")
    assert not list(tmp_path.iterdir())


def test_json_is_written_strict(tmp_path):
    from aicsm_jax.io import write_json

    write_json(tmp_path / "a.json", {"x": float("nan"), "y": [np.float32("inf"), 1.5]})

    def bad(token):
        raise ValueError(token)

    got = json.loads((tmp_path / "a.json").read_text(), parse_constant=bad)
    assert got == {"x": None, "y": [None, 1.5]}


# -- Trust: errors that say what to do -----------------------------------------------
def test_spec_differs_names_the_fields(studies, tmp_path):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    other = StudySpec(
        task="toy", learner=CFG.replace(n_rollouts=5, n_best=5), n_seeds=2, chunk=2
    )
    with pytest.raises(ResultsError, match=r"learner\.n_rollouts: 4 -> 5"):
        run_study(other, d, resume=True, progress=None)


def test_out_that_is_a_file_is_a_sentence(tmp_path, capsys):
    (tmp_path / "f").write_text("a file")
    with pytest.raises(SystemExit) as e:
        cli.main(["run", *TOY, "--out", str(tmp_path / "f")])
    assert "[Errno" not in e.value.code and "is not a folder" in e.value.code


# -- Trust: a joint study killed at every write resumes to the same bytes -----------
class _Killed(BaseException):
    """What a kill -9 at a write point leaves: the process stops there."""


def _arrays(folder):
    out = {}
    for name in ("results.npz", "checkpoint.npz"):
        with np.load(folder / name) as z:
            out.update({f"{name}:{k}": z[k] for k in z.files if k != "meta_json"})
    return out


@pytest.mark.parametrize(
    "kill_points",
    # (2, 6): the second write of the first run, the sixth of the resumed one;
    # "every-write": the k-th write of the k-th run, k = 1, 2, ..., until a run
    # has fewer writes left than k and finishes
    [(2, 6), pytest.param(None, marks=pytest.mark.slow)],
    ids=["two-kills", "every-write"],
)
def test_a_joint_study_killed_at_write_points_ends_byte_identical(
    kill_points, tmp_path, monkeypatch
):
    from aicsm_jax.results import folder

    spec = StudySpec(
        task="toy", learner=CFG, n_seeds=2, chunk=2, learners=("active", "random")
    )
    run_study(spec, tmp_path / "ref", progress=None)
    ref = {k: _arrays(tmp_path / "ref" / k) for k in ("active", "random")}

    real_npz, real_json = folder._write_npz, folder._write_json
    count = {"n": 0, "kill_at": 0}

    def counted(real):
        def write(path, obj):
            count["n"] += 1
            if count["n"] == count["kill_at"]:
                raise _Killed  # before this write: the file keeps its old bytes
            real(path, obj)

        return write

    monkeypatch.setattr(folder, "_write_npz", counted(real_npz))
    monkeypatch.setattr(folder, "_write_json", counted(real_json))
    d = tmp_path / "joint"
    kills = 0
    points = (*kill_points, 0) if kill_points else range(1, 100)
    for kill_at in points:  # 0: the last run is not killed
        count.update(n=0, kill_at=kill_at)
        resume = (d / "active" / "config.json").exists()
        try:
            run_study(spec, d, resume=resume, force=True, progress=None)
        except _Killed:
            kills += 1
            continue
        break
    if kill_points:
        assert kills == len(kill_points)
    else:  # killed at each write point of a run in turn, then finished
        assert 3 <= kills == kill_at - 1 < 98, kills
    for k in ("active", "random"):
        got = _arrays(d / k)
        assert got.keys() == ref[k].keys()
        for name, a in ref[k].items():
            assert got[name].dtype == a.dtype and got[name].tobytes() == a.tobytes(), (
                name
            )
        assert load_results(d / k)["meta"]["complete"]


@pytest.mark.slow
def test_a_joint_cli_study_killed_with_sigkill_resumes_byte_identical(tmp_path):
    """kill -9 of the console script after each of its first chunks, resumed each
    time, ends with the files of an uninterrupted run."""
    import os
    import subprocess
    import sys
    import time

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    joint = ["run", *TOY, "--learner", "active,random", "--chunk", "1"]

    def start(out, *extra):
        cmd = [sys.executable, "-m", "aicsm_jax.cli", *joint, "--out", str(out)]
        return subprocess.Popen(
            [*cmd, *extra],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

    assert start(tmp_path / "ref").wait(timeout=600) == 0
    d, kills = tmp_path / "k", 0
    for _ in range(6):
        extra = ["--resume"] if (d / "random" / "config.json").exists() else []
        p = start(d, *extra)
        done0 = _done(d)
        while p.poll() is None and _done(d) <= done0:
            time.sleep(0.02)
        if p.poll() is not None:
            break
        p.kill()  # SIGKILL, right after a chunk's files
        p.wait()
        kills += 1
    else:
        assert start(d, "--resume").wait(timeout=600) == 0
    assert kills >= 2
    for k in ("active", "random"):
        ref, got = _arrays(tmp_path / "ref" / k), _arrays(d / k)
        assert got.keys() == ref.keys()
        assert all(got[n].tobytes() == a.tobytes() for n, a in ref.items())


def _done(folder) -> int:
    """The updates the random learner's config records (0 if none)."""
    try:
        return json.loads((folder / "random" / "config.json").read_text())[
            "updates_done"
        ]
    except (OSError, ValueError, KeyError):
        return 0


# == Trust, second pass: readers safe and strict, writes only where named ==========
def _refit(d, spec_edit=None, meta_edit=None, arrays_edit=None):
    """Edits a study copy's config (spec), then re-fingerprints config and
    results consistently, so that only the edited content is wrong."""
    from aicsm_jax.spec import fingerprint

    meta = json.loads((d / "config.json").read_text())
    if spec_edit:
        spec_edit(meta["spec"])
        meta["fingerprint"] = fingerprint(meta["spec"])
    if meta_edit:
        meta_edit(meta)
    (d / "config.json").write_text(json.dumps(meta))
    with np.load(d / "results.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["fingerprint"] = np.str_(meta["fingerprint"])
    if arrays_edit:
        arrays_edit(arrays)
    np.savez(d / "results.npz", **arrays)
    return d


def _every_reader(d, tmp_path, capsys):
    """Runs every subcommand that reads a study folder and every public loader
    on ``d``; returns what each did (its one-line error, or 'ok')."""
    from aicsm_jax import export, plots
    from aicsm_jax.study import load_config

    seen = {}
    argvs = {
        "plot": ["plot", str(d), "--out", str(tmp_path / "figs")],
        "plot --partial": ["plot", str(d), "--partial", "--out", str(tmp_path / "f2")],
        "export": ["export", str(d)],
        "export --out": ["export", str(d), "--out", str(tmp_path / "x.csv")],
        "render --study": ["render", "--study", str(d), "--tau", "35"]
        + ["--out", str(tmp_path / "r.gif")],
        "run --resume": ["run", *TOY, "--out", str(d), "--resume"],
        "run --resume --force": ["run", *TOY, "--out", str(d), "--resume", "--force"],
    }
    for name, argv in argvs.items():
        try:
            seen[name] = cli.main(argv)
        except SystemExit as e:
            seen[name] = e.code
        except Exception as e:  # noqa: BLE001 - recorded, asserted by the caller
            seen[name] = e
    loaders = {
        "load_config": lambda: load_config(d),
        "load_results": lambda: load_results(d, allow_incomplete=True),
        "as_frame": lambda: load_results(d, allow_incomplete=True, as_frame=True),
        "csm_policy": lambda: export.csm_policy(load_results(d), 0, 35.0),
        "to_csv": lambda: export.to_csv(load_results(d)),
        "from_json": lambda: StudySpec.from_json(load_config(d)["spec"]).check(),
        "plot_studies": lambda: plots.plot_studies([load_results(d)], tmp_path / "p"),
    }
    for name, f in loaders.items():
        try:
            f()
            seen[name] = "ok"
        except Exception as e:  # noqa: BLE001
            seen[name] = e
    capsys.readouterr()
    return seen


# class 1: a reader runs code --------------------------------------------------------
def test_a_planted_os_system_folder_runs_nothing_in_any_command_or_loader(
    studies, tmp_path, capsys
):
    out, _, _, _ = studies
    marker = tmp_path / "PWNED"

    def plant(spec):
        spec["task"] = "os:system"
        spec["task_kwargs"] = {"command": f"touch {marker}"}

    d = _refit(_copy(out, tmp_path / "evil"), spec_edit=plant)
    seen = _every_reader(d, tmp_path, capsys)
    assert not marker.exists(), seen
    # and nothing crashed on the way: each refused in words or worked
    assert not [k for k, v in seen.items() if isinstance(v, AttributeError | KeyError)]


# class 2: written where the user did not say ----------------------------------------
ESCAPE_MOD = """
from aicsm_jax.tasks import make_task

def make(**kw):
    t = make_task("toy")
    t.name = NAME
    return t
"""


@pytest.mark.parametrize("name", ["../../escaped", "/abs/escaped", ".."])
def test_experiment_folders_of_a_user_tasks_name_stay_one_component(
    name, tmp_path, monkeypatch
):
    from aicsm_jax.experiments.task_cache import TaskCache
    from aicsm_jax.task_options import TaskOptions

    mod = f"trust_escape_{abs(hash(name))}"
    (tmp_path / f"{mod}.py").write_text(ESCAPE_MOD.replace("NAME", repr(name)))
    monkeypatch.syspath_prepend(str(tmp_path))
    tasks = TaskCache()
    tasks.get(f"{mod}:make", TaskOptions())
    folder = tasks.folder(f"{mod}:make")
    assert (
        "/" not in folder and folder not in (".", "..") and not folder.startswith(".")
    )
    assert (tmp_path / "out" / "exp" / folder).resolve().parent == (
        tmp_path / "out" / "exp"
    ).resolve()


def test_render_out_is_used_as_given_or_refused(tmp_path, capsys):
    gif = tmp_path / "r2.gif"
    gif.write_bytes(b"mine")
    argv = ["render", "--task", "ball_in_cup", "--tau", "35"]
    _one_line_error(capsys, [*argv, "--out", str(tmp_path / "r2.txt")], ".gif or .mp4")
    assert gif.read_bytes() == b"mine" and not (tmp_path / "r2.png").exists()


@pytest.mark.parametrize("name", ["results.npz", "config.json", "checkpoint.npz"])
def test_export_never_overwrites_a_studys_own_files(name, studies, tmp_path, capsys):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    before = (d / name).read_bytes()
    _one_line_error(capsys, ["export", str(d), "--out", str(d / name)], "a file of")
    assert (d / name).read_bytes() == before


# class 3: readers trust what they read ----------------------------------------------
def _edit_learner_seed(meta):
    meta["spec"]["seed"] = 5  # the fingerprint no longer matches


def _shift_taus(a):
    a["tau_values"] = a["tau_values"] + 100.0


def _nan_db(a):
    a["db_thetas"] = np.full_like(a["db_thetas"], np.nan)


def _task_out_of_range(a):
    a["task"] = a["task"] + 100.0


@pytest.mark.parametrize(
    "meta_edit, arrays_edit, match",
    [
        (_edit_learner_seed, None, "edited by hand"),
        (lambda m: m["spec"]["learner"].update(n_rollouts=5), None, "edited by hand"),
        (lambda m: m.update(updates_done=2, complete=True), None, "complete"),
        (None, _shift_taus, "tau_values"),
        (  # both grids shifted alike: the practised taus are then outside
            lambda m: m.update(tau_values=[t + 100 for t in m["tau_values"]]),
            _shift_taus,
            "outside",
        ),
        (None, _task_out_of_range, "outside"),
        (None, _nan_db, "NaN"),
    ],
    ids=["seed", "learner", "complete", "tau-grid", "config-grid", "task", "nan-db"],
)
def test_tampered_study_files_are_refused_by_every_reader(
    meta_edit, arrays_edit, match, studies, tmp_path, capsys
):
    out, _, _, _ = studies
    d = _refit(_copy(out, tmp_path / "d"), meta_edit=meta_edit, arrays_edit=arrays_edit)
    with pytest.raises(ResultsError, match=match):
        load_results(d, allow_incomplete=True)
    _one_line_error(
        capsys, ["plot", str(d), "--partial", "--out", str(tmp_path)], match
    )
    _one_line_error(capsys, ["export", str(d), "--partial"], match)


# class 4: sizes from the file, not from the spec ------------------------------------
def test_an_extra_deflated_member_is_refused_unread(studies, tmp_path):
    import zipfile

    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    with (
        zipfile.ZipFile(d / "results.npz", "a", zipfile.ZIP_DEFLATED) as z,
        z.open("bomb.npy", "w", force_zip64=True) as f,
    ):
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": (2**23,)}
        )
        f.write(bytes(8 * 2**23))  # 64 MiB of zeros, a few kB deflated
    with pytest.raises(ResultsError, match="unknown member 'bomb.npy'"):
        load_results(d)


def test_a_member_declaring_more_than_the_file_holds_is_refused(studies, tmp_path):
    import zipfile

    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    with np.load(d / "results.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays.pop("sp_exp")
    np.savez(d / "results.npz", **arrays)
    with (
        zipfile.ZipFile(d / "results.npz", "a") as z,
        z.open("sp_exp.npy", "w") as f,
    ):
        np.lib.format.write_array_header_2_0(
            f, {"descr": "<f4", "fortran_order": False, "shape": (50_000_000_000,)}
        )
        f.write(bytes(64))
    with pytest.raises(ResultsError, match="declares shape"):
        load_results(d)


def test_a_deeply_nested_config_is_one_line(studies, tmp_path, capsys):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    (d / "config.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ResultsError, match="nests deeper"):
        load_results(d)
    _one_line_error(capsys, ["plot", str(d)], "nests deeper")


# class 5: special files -------------------------------------------------------------
def _unblock_fifo(path, stop):
    """What keeps an old reader from hanging for ever: a writer that opens the
    FIFO (without blocking) whenever a reader waits on it, then closes it."""
    import os
    import time

    while not stop:
        with contextlib.suppress(OSError):
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        time.sleep(0.2)


@pytest.mark.parametrize("name", ["checkpoint.npz", "results.npz", "config.json"])
def test_a_fifo_in_a_study_folder_is_refused_without_hanging(name, studies, tmp_path):
    import os
    import threading

    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    (d / name).unlink()
    os.mkfifo(d / name)
    stop = []
    threading.Thread(target=_unblock_fifo, args=(d / name, stop), daemon=True).start()
    try:
        with pytest.raises(ResultsError, match="not a regular file"):
            run_study(SPEC, d, resume=True, progress=None)
    finally:
        stop.append(True)


# class 6: environment mistakes --------------------------------------------------------
@pytest.mark.parametrize(
    "env, match",
    [
        ({"JAX_ENABLE_X64": "1"}, "JAX_ENABLE_X64"),
        ({"MUJOCO_GL": "bogus"}, "MUJOCO_GL"),
        ({"JAX_PLATFORMS": "cuda"}, "JAX_PLATFORMS"),
    ],
    ids=["x64", "mujoco-gl", "cuda"],
)
def test_environment_mistakes_are_one_line_and_leave_nothing(env, match, tmp_path):
    import os
    import subprocess
    import sys

    if "JAX_PLATFORMS" in env:
        import jax

        if any(d.platform == "gpu" for d in jax.devices()):
            pytest.skip("this machine has a GPU: JAX_PLATFORMS=cuda is right here")
    out = tmp_path / "s"
    r = subprocess.run(
        [sys.executable, "-m", "aicsm_jax.cli", "run", *TOY, "--out", str(out)],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr[-2000:]
    assert lines[0].startswith("error: ") and match in lines[0], lines
    assert not out.exists()  # nothing left that blocks the next run


def test_run_study_refuses_x64_before_writing(tmp_path):
    import jax

    with jax.enable_x64(True), pytest.raises(ValueError, match="float32"):
        run_study(SPEC, tmp_path / "s", progress=None)
    assert not (tmp_path / "s").exists()


# class 7: files of ours that break us -----------------------------------------------
@pytest.mark.parametrize("kind", ["bad-row", "binary", "folder", "ragged"])
def test_a_broken_log_csv_on_resume_is_one_line(kind, studies, tmp_path, capsys):
    out, _, _, _ = studies
    d = _copy(out, tmp_path / "d")
    log = d / "log.csv"
    if kind == "bad-row":
        log.write_text("update,sp_exp\nabc,0.5\n")
    elif kind == "binary":
        log.write_bytes(b"\xff\xfe\x00\x81garbage")
    elif kind == "ragged":
        log.write_text("update,sp_exp\n1,0.5,7,8\n")
    else:
        log.mkdir()
    _one_line_error(
        capsys, ["run", *TOY, "--out", str(d), "--resume", "--log", "csv"], "log.csv"
    )


def test_export_scene_bad_out_and_tau_are_one_line(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    base = ["export-scene", "--task", "ball_in_cup"]
    _one_line_error(
        capsys,
        [*base, "--tau", "35", "--out", str(tmp_path / "afile" / "x.mjb")],
        "afile",
    )
    _one_line_error(
        capsys,
        [*base, "--tau", "35", "36", "--out", str(tmp_path / "x.mjb")],
        "--tau takes 1 number",
    )
    assert not (tmp_path / "x.mjb").exists()


def test_plot_removes_what_a_killed_plot_left(studies, tmp_path, capsys):
    import os
    import time

    out, _, _, _ = studies
    figs = tmp_path / "figs"
    figs.mkdir()
    stale = figs / ".skill_performance.png.abcd1234.tmp"
    fresh = figs / ".success_rate.png.efgh5678.tmp"  # a running plot's
    for p in (stale, fresh):
        p.write_bytes(b"half a png")
    old = time.time() - 3600
    os.utime(stale, (old, old))
    cli.main(["plot", str(out), "--out", str(figs)])
    assert not stale.exists() and fresh.exists()


# class 8: the public API --------------------------------------------------------------
def _api_cases(res):
    from aicsm_jax import export
    from aicsm_jax.learners import Learner
    from aicsm_jax.tasks import make_task

    return {
        "StudySpec.learner": (
            lambda: StudySpec(task="toy", learner="active").check(),
            ValueError,
            "StudySpec.learner must be a LearnerConfig",
        ),
        "run_study.spec": (
            lambda: run_study({"task": "toy"}),
            TypeError,
            "spec must be a StudySpec",
        ),
        "run_study.out_dir": (lambda: run_study(SPEC, 3), TypeError, "out_dir"),
        "run_study.resume": (
            lambda: run_study(SPEC, None, resume="yes"),
            TypeError,
            "resume",
        ),
        "Learner.cfg": (
            lambda: Learner("toy", {"n_updates": 4}),
            TypeError,
            "cfg must be a LearnerConfig",
        ),
        "make_task.horizon": (
            lambda: make_task("ball_in_cup", horizon="1"),
            TypeError,
            "horizon must be a number",
        ),
        "make_task.name": (lambda: make_task(3), TypeError, "name"),
        "load_results.out_dir": (lambda: load_results(3), TypeError, "out_dir"),
        "csm_policy.seed": (
            lambda: export.csm_policy(res, 1.5, 35.0),
            TypeError,
            "seed must be an integer",
        ),
        "csm_policy.tau": (
            lambda: export.csm_policy(res, 0, "35"),
            TypeError,
            "tau must be",
        ),
        "to_csv.results": (lambda: export.to_csv([]), TypeError, "results must be"),
        "columns.results": (lambda: export.columns(3), TypeError, "results must be"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "StudySpec.learner",
        "run_study.spec",
        "run_study.out_dir",
        "run_study.resume",
        "Learner.cfg",
        "make_task.horizon",
        "make_task.name",
        "load_results.out_dir",
        "csm_policy.seed",
        "csm_policy.tau",
        "to_csv.results",
        "columns.results",
    ],
)
def test_public_api_types_are_checked_at_the_boundary(case, studies):
    out, _, _, _ = studies
    f, exc, match = _api_cases(load_results(out))[case]
    with pytest.raises(exc, match=match) as e:
        f()
    assert "\n" not in str(e.value)


def test_learner_takes_a_task_name_as_run_study_does():
    from aicsm_jax.learners import Learner

    assert Learner("toy", CFG).task.name == "toy"


def test_export_of_a_data_frame_says_so(studies):
    from aicsm_jax import export

    out, _, _, _ = studies
    frame = load_results(out, as_frame=True)
    for f in (lambda: export.to_csv(frame), lambda: export.csm_policy(frame, 0, 35.0)):
        with pytest.raises(TypeError, match="DataFrame"):
            f()


# class 9: misleading messages -------------------------------------------------------
def test_resuming_another_tasks_folder_says_so(studies, tmp_path, capsys):
    out, _, _, _ = studies

    def as_ball_in_cup(spec):
        spec["task"] = "ball_in_cup"
        spec["task_kwargs"] = {"backend": "c"}

    d = _refit(_copy(out, tmp_path / "bic"), spec_edit=as_ball_in_cup)
    _one_line_error(
        capsys,
        ["run", *TOY, "--out", str(d), "--resume"],
        "holds a study of another task",
    )
