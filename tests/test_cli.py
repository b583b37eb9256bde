"""The console script: clean stdout, --version, every LearnerConfig field as a flag,
and the persistent compilation cache."""

import argparse
import dataclasses
import json
import os
import subprocess
import sys

import pytest

from aicsm_jax import cli
from aicsm_jax.console import cmd_results, cmd_run, options
from aicsm_jax.learners import LearnerConfig

TINY_RUN = ["run", "--task", "toy", "--seeds", "1", "--updates", "2"]
TINY_RUN += ["--init-updates", "2", "--rollouts", "2", "--chunk", "2"]
TINY_RUN += ["--gp-steps", "5", "--gp-restarts", "1"]


def _script(*args, env=None, timeout=600):
    code = "import sys; from aicsm_jax.cli import main; sys.exit(main())"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        check=False,
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=timeout,
    )


def test_importing_the_mjx_tasks_prints_nothing_on_stdout():
    code = "import aicsm_jax.tasks.ball_in_cup, aicsm_jax.tasks.basketball"
    p = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""


def test_rollout_prints_only_json():
    p = _script("rollout", "--task", "toy", "--tau", "35")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)  # the whole of stdout is one JSON document
    assert out["task"] == "toy" and 0.0 <= out["reward_exp"] <= 1.0


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("aicsm-jax 0.1.0") and "jax" in out and "mujoco" in out


@pytest.mark.parametrize("flag", ["--version", "--help"])
def test_version_and_help_answer_from_package_metadata_without_jax(flag):
    """A fresh process: --version and --help read metadata only, never JAX."""
    code = (
        "import sys\nfrom aicsm_jax.cli import main\ntry:\n    main(sys.argv[1:])\n"
        "except SystemExit as e:\n    assert e.code == 0, e.code\n"
        "heavy = sorted({'jax', 'mujoco', 'matplotlib'} & set(sys.modules))\n"
        "print('imported:', heavy)"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, flag],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == "imported: []"
    if flag == "--version":
        assert p.stdout.startswith("aicsm-jax 0.1.0 (jax ")
    else:
        assert all(name in p.stdout for name in cli.COMMANDS)


def test_the_flag_table_is_in_step_with_the_modules_that_define_the_flags():
    """The parsers read LearnerConfig's and the experiments' fields from
    aicsm_jax/flags_table.json; after a change, write it again."""
    from aicsm_jax import _flags
    from aicsm_jax.experiments import flag_table

    again = "python -m aicsm_jax.experiments.flag_table"
    fresh = json.loads(flag_table.dumps(flag_table.collect()))  # tuples as lists
    assert _flags.table() == fresh, f"run: {again}"


HEAVY = ("jax", "jaxlib", "mujoco", "scipy", "matplotlib", "optax")


@pytest.mark.parametrize(
    "argv",
    [[c] for c in cli.COMMANDS]
    + [["experiment", "all"], ["experiment", "active-vs-random"]],
    ids=lambda a: "-".join(a),
)
def test_help_of_every_subcommand_imports_no_jax(argv):
    """Parsing comes first: a subcommand's --help loads none of JAX, MuJoCo,
    scipy or matplotlib (seconds to import); the time is measured by
    scripts/startup_time.py, not here."""
    code = (
        "import sys\nfrom aicsm_jax.cli import main\ntry:\n    main(sys.argv[1:])\n"
        "except SystemExit as e:\n    assert e.code == 0, e.code\n"
        f"heavy = sorted(set({HEAVY!r}) & set(sys.modules))\n"
        "print('imported:', heavy)"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, *argv, "--help"],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == "imported: []"
    assert "usage: aicsm-jax " + " ".join(argv) in p.stdout


def _subparsers(parser):
    """(name, parser) of every subcommand, the experiments' included."""
    for name, sub in parser._subparsers._group_actions[0].choices.items():
        yield name, sub
        if sub._subparsers is not None:
            for inner, p in sub._subparsers._group_actions[0].choices.items():
                yield f"{name} {inner}", p


def test_every_flag_and_positional_of_every_subcommand_has_help():
    """No bare 'dirs', no --tau without its units: every argument says what
    it takes."""
    seen = 0
    for name, sub in _subparsers(cli.build_parser()):
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name}: {action.option_strings or action.dest}"
            seen += 1
            if action.dest == "tau" and name in ("rollout", "render", "export-scene"):
                assert "cm" in action.help, name
            if action.dest == "horizon":
                assert "second" in action.help or ", s" in action.help, name
        if name in ("plot", "export"):
            assert "STUDY [STUDY ...]" in sub.format_usage()
    assert seen > 200


def test_every_learner_config_field_is_a_flag_with_help_and_default():
    parser = cli.build_parser()
    run = parser._subparsers._group_actions[0].choices["run"]
    by_dest = {a.dest: a for a in run._actions}
    docs = cli.docstring_attributes(LearnerConfig)
    for f in dataclasses.fields(LearnerConfig):
        action = by_dest[f.name]
        assert f"--{f.name.replace('_', '-')}" in action.option_strings
        assert action.help and "(default: " in action.help
        assert docs[f.name].split()[0].strip('`"') in action.help.replace('"', "")
    help_text = run.format_help()
    assert "--gp-restarts" in help_text and "(default: 2)" in help_text


def test_flags_map_onto_the_config_and_old_names_still_work():
    parser = cli.build_parser()
    args = parser.parse_args(
        ["run", "--out", "x", "--updates", "12", "--kernel", "rbf", "--rollouts", "4"]
        + ["--sigma-decay", "0.9", "--fit-csm-hyper", "--lr-model", "logistic"]
        + ["--selection", "all", "--n-init-updates", "3"]
    )
    cfg = options.learner_config(args)
    want = LearnerConfig(
        n_updates=12,
        n_init_updates=3,
        csm_kernel="rbf",
        n_rollouts=4,
        n_best=3,  # min(n_rollouts, power.DEFAULT_N_BEST)
        sigma_decay=0.9,
        fit_csm_hyper=True,
        lr_model="logistic",
        csm_selection="all",
    )
    assert cfg == want
    defaults = options.learner_config(parser.parse_args(["run", "--out", "x"]))
    assert defaults == LearnerConfig()


def test_run_keeps_compiled_programs_and_a_second_process_reads_them(tmp_path):
    cache = tmp_path / "xla"
    env = {"AICSM_JAX_CACHE_DIR": str(cache), "JAX_PLATFORMS": "cpu"}
    p = _script(*TINY_RUN, "--out", str(tmp_path / "a"), env=env)
    assert p.returncode == 0, p.stderr
    first = {f.name for f in cache.iterdir()}
    assert any(name.startswith("jit_local") for name in first), first
    env["JAX_LOG_COMPILES"] = "1"  # logs cache hits
    p = _script(*TINY_RUN, "--out", str(tmp_path / "b"), env=env)
    assert p.returncode == 0, p.stderr
    assert "Persistent compilation cache hit for 'jit_local" in p.stderr
    json.loads(p.stdout)


@pytest.mark.parametrize(
    ("first", "median", "succeeded"),
    [((3, 5, None, None), 5.0, 2), ((3, None, None, None), None, 1)],
)
def test_run_summary_gives_the_kaplan_meier_median(
    first, median, succeeded, tmp_path, monkeypatch, capsys
):
    """Seeds that never succeeded are censored at the budget, not left out: two
    of four seeds at 3 and 5 updates give 5 (the median of the two is 4); one
    of four gives none within the budget (not 3)."""
    import numpy as np

    from aicsm_jax import study

    budget = 10
    success = np.zeros((len(first), budget))
    for i, t in enumerate(first):
        if t is not None:
            success[i, t - 1 :] = 1.0
    hist = {"success_rate": success, "sp_exp": success}
    monkeypatch.setattr(study, "run_study", lambda *a, **k: hist)
    # no study folder is written here; the divergence totals are
    # tests/test_divergence.py's
    monkeypatch.setattr(cmd_run, "_divergence_summary", lambda *a: {})
    argv = [*TINY_RUN, "--out", str(tmp_path / "s"), "--no-compile-cache"]
    assert cli.main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["median_updates_to_all_success"] == median
    assert summary["seeds_all_success"] == succeeded
    assert summary["seeds"] == len(first)
    lo, hi = summary["median_updates_to_all_success_ci95"]
    assert lo is None or lo <= (median or budget)


@pytest.mark.parametrize(
    ("platform", "task", "flag", "want"),
    [
        ("cpu", "ball_in_cup", [], "c"),
        ("cpu", "basketball", ["--backend", "mjx"], "mjx"),
        ("gpu", "ball_in_cup", [], "mjx"),
        ("cpu", "toy", [], "mjx"),  # no backend choice: nothing is passed
    ],
)
def test_run_picks_mujoco_c_without_a_gpu_and_says_so(
    platform, task, flag, want, tmp_path, monkeypatch, capsys
):
    import jax

    from aicsm_jax import study

    seen = {}

    def stop(spec, *a, **k):
        seen["spec"] = spec
        raise KeyboardInterrupt

    monkeypatch.setattr(jax, "default_backend", lambda: platform)
    monkeypatch.setattr(study, "run_study", stop)
    argv = ["run", "--task", task, "--out", str(tmp_path / "s"), *flag]
    with pytest.raises(SystemExit):
        cli.main([*argv, "--no-compile-cache"])
    spec = seen["spec"]
    assert spec.task_kwargs.get("backend", "mjx") == want  # recorded in the spec
    assert spec.batch_mode == ("vmap" if want == "c" else "auto")
    said = "no GPU found: physics on MuJoCo C" in capsys.readouterr().err
    assert said == (want == "c")


@pytest.mark.parametrize("opt_out", [False, True])
def test_run_turns_the_cache_on_unless_opted_out(opt_out, tmp_path, monkeypatch):
    from aicsm_jax import _cache, study

    calls = []
    monkeypatch.setattr(_cache, "enable_compilation_cache", lambda: calls.append(1))

    def stop(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "run_study", stop)
    argv = [*TINY_RUN, "--out", str(tmp_path / "s")]
    with pytest.raises(SystemExit):
        cli.main(argv + (["--no-compile-cache"] if opt_out else []))
    assert calls == ([] if opt_out else [1])


def test_default_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    from aicsm_jax._cache import default_cache_dir

    monkeypatch.setenv("AICSM_JAX_CACHE_DIR", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("AICSM_JAX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert default_cache_dir() == tmp_path / "x" / "aicsm_jax" / "xla"


@pytest.mark.slow
def test_render_study_renders_the_learned_csm(tmp_path, monkeypatch):
    """A tiny ball-in-a-cup study (MuJoCo C physics), then render --study: the
    policy handed to the renderer is the CSM's, and the GIF is written (skipped
    where no OpenGL context can be made)."""
    import numpy as np

    from aicsm_jax import export, render
    from aicsm_jax.study import StudySpec, load_results, run_study

    cfg = LearnerConfig(
        n_updates=3, n_init_updates=2, delta=1, n_rollouts=3, n_best=3, gp_steps=5
    )
    spec = StudySpec(
        task="ball_in_cup",
        learner=cfg,
        n_seeds=1,
        chunk=3,
        task_kwargs={"horizon": 0.3, "backend": "c"},
        batch_mode="vmap",
    )
    out = tmp_path / "bic"
    run_study(spec, out, progress=None)
    want = export.csm_policy(load_results(out), 0, 40.0)
    seen = {}
    real = render.render_task

    def spy(task, theta, tau, path, **kw):
        seen["theta"], seen["tau"] = np.asarray(theta), tau
        try:
            return real(task, theta, tau, path, **kw)
        except RuntimeError as e:  # no GL context here
            pytest.skip(f"no offscreen OpenGL context: {e}")

    monkeypatch.setattr(render, "render_task", spy)
    gif = tmp_path / "s.gif"
    argv = ["render", "--study", str(out), "--seed", "0", "--tau", "40"]
    assert cli.main([*argv, "--frames", "2", "--out", str(gif)]) == 0
    np.testing.assert_array_equal(seen["theta"], want)
    assert seen["tau"] == 40.0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_task_flags_become_make_task_kwargs_through_the_one_helper():
    from aicsm_jax.experiments.common import TaskOptions, task_kwargs
    from aicsm_jax.tasks.scene import PHYSICS_PRESETS

    p = cli.build_parser()
    a = p.parse_args(
        ["run", "--task", "ball_in_cup", "--backend", "c", "--horizon", "0.5"]
        + ["--physics", "fast", "--out", "x"]
    )
    fast = PHYSICS_PRESETS["fast"]
    assert options.task_kwargs(a) == {"horizon": 0.5, "backend": "c", "physics": fast}
    a = p.parse_args(["rollout", "--task", "basketball", "--tau", "180"])
    assert options.task_kwargs(a) == {}  # the default physics is the scene's own
    a = p.parse_args(["rollout", "--task", "toy", "--tau", "35"])
    assert options.task_kwargs(a) == {}  # the toy task's defaults, as before
    assert task_kwargs("toy", TaskOptions()) == {"n_params": 4, "tau0": 35.0}
    a = p.parse_args(["rollout", "--task", "toy", "--tau", "35", "--backend", "c"])
    assert options.task_kwargs(a) == {"backend": "c"}  # make_task refuses it


def test_learner_flag_takes_several_learners_for_a_joint_study(tmp_path, capsys):
    from aicsm_jax.study import fingerprint, load_results

    p = cli.build_parser()
    base = ["run", "--out", "x"]
    assert p.parse_args(base).learner == ("active",)
    assert p.parse_args([*base, "--learner", "active,random"]).learner == (
        "active",
        "random",
    )
    with pytest.raises(SystemExit):
        p.parse_args([*base, "--learner", "active,greedy"])
    out = tmp_path / "ar"
    argv = [*TINY_RUN, "--learner", "active,random", "--no-compile-cache"]
    assert cli.main([*argv, "--quiet", "--out", str(out)]) == 0
    msg = json.loads(capsys.readouterr().out)
    assert set(msg) == {"active", "random"}
    for k, summary in msg.items():
        res = load_results(out / k)  # each a study folder of its own
        assert summary["out"] == str(out / k)
        assert summary["fingerprint"] == res["meta"]["fingerprint"]
        assert res["meta"]["spec"]["learner"]["learner"] == k
        assert res["meta"]["fingerprint"] == fingerprint(res["meta"]["spec"])
        assert summary["final_sp_exp_mean"] == pytest.approx(
            float(res["sp_exp"][:, -1].mean())
        )


def test_export_scene_writes_the_model_a_study_simulates(tmp_path, capsys):
    """The .mjb holds the scene at --tau (its per-world field set) and loads in
    MuJoCo; a bad --tau or --out is one line, and nothing is written."""
    import mujoco

    out = tmp_path / "bic.mjb"
    assert (
        cli.main(
            ["export-scene", "--task", "ball_in_cup", "--tau", "31", "--out", str(out)]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    m = mujoco.MjModel.from_binary_path(str(out))
    assert m.tendon_range[0, 1] == pytest.approx(0.31)
    assert info["bytes"] == out.stat().st_size and m.opt.timestep == info["timestep"]
    for argv, msg in [
        (["--tau", "99", "--out", str(tmp_path / "x.mjb")], "must lie in"),
        (["--tau", "35", "--out", str(tmp_path / "x.xml")], "must name a .mjb"),
    ]:
        with pytest.raises(SystemExit, match=msg):
            cli.main(["export-scene", "--task", "ball_in_cup", *argv])
    assert not (tmp_path / "x.mjb").exists() and not (tmp_path / "x.xml").exists()


def test_plot_labels_a_user_task_with_the_units_its_study_recorded(
    tmp_path, monkeypatch
):
    (tmp_path / "my_units_task.py").write_text(
        "from aicsm_jax.tasks.toy import ToyTask\n\n"
        "def make():\n    open('IMPORTED', 'w')\n    t = ToyTask()\n"
        "    t.name, t.units = 'mine', 'rad'\n    return t\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)

    def results(task, **meta):
        return [{"meta": {"spec": {"task": task, "task_kwargs": {}}, **meta}}]

    # the unit the study recorded as it ran; the factory is never imported
    assert cmd_results._units(results("my_units_task:make", task_units="rad")) == "rad"
    assert cmd_results._units(results("my_units_task:make")) is None
    assert not (tmp_path / "IMPORTED").exists()
    assert cmd_results._units(results("ball_in_cup")) is None  # plots knows its own
    assert cmd_results._units(results({"name": "obj", "type": "m.C"})) is None


def test_resume_without_backend_keeps_the_backend_the_study_ran_with(
    tmp_path, monkeypatch
):
    """A study begun with MJX, resumed on a machine without a GPU: the CPU
    default would make another spec, which resume refuses."""
    import jax

    from aicsm_jax.spec import FORMAT_VERSION, StudySpec

    spec = StudySpec(task="ball_in_cup", learner=LearnerConfig(), n_seeds=1)
    meta = {"format_version": FORMAT_VERSION, "spec": spec.to_json()}
    (tmp_path / "config.json").write_text(json.dumps({**meta, "updates_done": 0}))
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    argv = ["run", "--task", "ball_in_cup", "--out", str(tmp_path)]
    args = cli.build_parser().parse_args([*argv, "--resume"])
    options.pick_backend(args)
    assert args.backend == "mjx"
    args = cli.build_parser().parse_args(argv)  # a new study: the CPU default
    options.pick_backend(args)
    assert args.backend == "c"


def test_impl_warp_says_in_one_line_that_it_is_not_the_default(tmp_path, capsys):
    """MJX-Warp passes the parity tests on a GPU but is opt-in until its
    learning check has run: asking for it says so, in one line, first."""
    out = tmp_path / "w"
    try:
        rc = cli.main(
            ["rollout", "--task", "ball_in_cup", "--tau", "35", "--backend", "mjx"]
            + ["--impl", "warp"]
        )
    except SystemExit as e:  # where MJX-Warp cannot run: a one-line error
        rc = e.code
    err = capsys.readouterr().err.splitlines()
    assert err and err[0] == cli.WARP_NOTE
    assert "not the default" in cli.WARP_NOTE and "learning check" in cli.WARP_NOTE
    assert not out.exists()
    from aicsm_jax.tasks.physics import warp_available

    if warp_available() is not None:  # this machine: refused in one more line
        msg = str(rc) if not isinstance(rc, int) else err[-1]
        assert msg.startswith("error:") and "cannot run here" in msg
        assert "\n" not in msg
