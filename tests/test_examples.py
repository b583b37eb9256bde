"""The user-task example (examples/reach_task.py): it meets the task protocol,
runs through the active learner and random order, and the command line takes it
as ``--task examples.reach_task:make_task`` from the repository root."""

import dataclasses
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from aicsm_jax import cli, export
from aicsm_jax.experiments import command as experiments_command
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import (
    ResultsError,
    StudySpec,
    fingerprint,
    load_results,
    run_study,
)
from aicsm_jax.tasks import TaskError, check_task, load_task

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
    # the spec's factory string rebuilds the task, with the user's consent (a
    # results folder never runs code by itself): the learned CSM's policy
    with pytest.raises(TaskError, match="allow_code=True"):
        export.csm_policy(load_results(out / "active"), 0, 60.0)
    theta = export.csm_policy(load_results(out / "active"), 0, 60.0, allow_code=True)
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
    p = experiments_command.build_parser()
    assert p.parse_args(["active-vs-random", "--task", FACTORY]).task == [FACTORY]


# ------------------------------------------------ examples/quickstart.ipynb
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"


def test_the_quickstart_notebook_runs_at_a_toy_size(tmp_path, monkeypatch):
    """Every cell runs (AICSM_NOTEBOOK_TOY=1: 2 seeds, 3 updates, 0.5 s episodes)
    and shows what it says: the study, its curves, the table, the rendered
    skill and the user task's study."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("AICSM_NOTEBOOK_TOY", "1")
    # The compile is the cost at this size; XLA's cheapest CPU passes halve it.
    flags = (
        "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
    )
    monkeypatch.setenv("XLA_FLAGS", f"{os.environ.get('XLA_FLAGS', '')} {flags}")
    path = [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(path))  # this checkout's package
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": tmp_path}},
    )
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as e:
        if "MUJOCO_GL" in str(e):  # the render cell, on a machine without GL
            pytest.skip(f"no offscreen OpenGL here: {str(e).splitlines()[-1]}")
        raise
    out = tmp_path / "runs" / "quickstart_toy"
    for name in ("active", "random"):
        res = load_results(out / name)
        assert res["sp_exp"].shape == (2, 3) and np.all(np.isfinite(res["sp_exp"]))
    code = [c for c in nb.cells if c.cell_type == "code"]
    mimes = [{k for o in c.outputs for k in o.get("data", {})} for c in code]
    text = ["".join(_text(o) for o in c.outputs) for c in code]
    assert "(2, 3)" in text[2]  # the study cell: (seeds, updates) per learner
    assert sum("image/png" in m for m in mimes[3:4]) == 1  # the curves' figures
    assert sum(o.get("output_type") == "display_data" for o in code[3].outputs) == 2
    assert "sp_exp" in text[4] and "success_rate" in text[4]  # the table
    assert {"image/gif", "image/png"} <= mimes[5]  # the learned skill
    assert (out / "learned_39cm.gif").read_bytes()[:6] == b"GIF89a"
    assert "array(" in text[6]  # the user task's success rate per update


def _text(output) -> str:
    return output.get("text", "") + output.get("data", {}).get("text/plain", "")


def test_the_saved_quickstart_notebook_reads_well():
    """Saved with the outputs of a real run, small, without errors or machine paths."""
    nbformat = pytest.importorskip("nbformat")
    raw = NOTEBOOK.read_text()
    assert len(raw.encode()) < 1_000_000
    assert re.search(r"/(work|home|tmp)/", raw) is None  # no machine paths
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.outputs for c in code[1:]), "a code cell without its output"
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
    # the outputs of the 8-seed, 20-update study the notebook describes
    assert "(8, 20)" in "".join(_text(o) for o in code[2].outputs)


def test_the_readme_is_a_front_page_with_the_ci_commands():
    """At most about 200 lines (a page with CPU and GPU install blocks, two
    Python examples and a BibTeX block, as evosax's and brax's have); it starts
    with two commands, which install as .ci/run does and run the tests as
    .ci/run does."""
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    assert readme.split("\n\n")[1].startswith("```bash\n")  # the first thing
    block = readme.split("```bash\n", 1)[1].split("```", 1)[0].splitlines()
    assert len(block) == 2, block
    ci = (ROOT / ".ci" / "run").read_text()
    install = 'pip install -q -c constraints.txt -e ".[test,video]"'
    assert install in ci and install.replace("-q ", "") in block[0]
    assert "aicsm-jax run" in block[0] and "--out runs/" in block[0]
    assert block[1] == ".venv/bin/python -m pytest"
    assert ".venv/bin/python -m pytest\n" in ci


def _python_blocks() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    return [b.split("```", 1)[0] for b in readme.split("```python\n")[1:]]


def test_the_readme_rollout_prints_what_its_comments_say(capsys):
    """The first Python block of the front page, as written: its output is the
    one its comments give."""
    code = _python_blocks()[0]
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    said = [
        ln.split("# ")[-1].split(": ")[-1] for ln in code.splitlines() if "print(" in ln
    ]
    assert printed == said


def test_the_readme_study_runs_again_without_an_error(tmp_path, monkeypatch):
    """The front page's study, at a toy size: a second run loads what the first
    wrote instead of stopping with FileExistsError."""
    code = _python_blocks()[1]
    for old, new in (
        ('task="ball_in_cup", task_kwargs={"backend": backend}', 'task="toy"'),
        ("n_updates=20", "n_updates=3, n_init_updates=2, n_rollouts=2, gp_steps=5"),
        ("n_seeds=8", "n_seeds=2"),
        (
            'run_study(spec, "runs/bic", resume=done)',
            'run_study(spec, "runs/bic", resume=done, progress=None)',
        ),
    ):
        assert old in code, old
        code = code.replace(old, new)
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "runs" / "bic" / "random" / "results.npz").is_file()
