"""Tiny studies of every learner on the MJX tasks: they run, write, and plot.

Short horizons and 2 seeds keep this CPU-sized; the physics is the real scene.
Each study compiles an MJX learner, about 10 minutes on a 2-core CPU, so they
are ``slow`` (``pytest -m slow``). The default run covers the same learners on
MuJoCo C (tests/test_c_backend.py) and MJX against MuJoCo C
(tests/test_mjx_parity.py).
"""

import numpy as np
import pytest

from aicsm_jax import cli
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.study import StudySpec, load_results, run_study

TINY = LearnerConfig(
    n_updates=3,
    n_init_updates=2,
    delta=1,
    dasilva_task_updates=1,
    n_rollouts=3,
    n_best=3,
    gp_steps=10,
    gp_restarts=1,
)


@pytest.mark.slow
@pytest.mark.parametrize(
    "task,learner",
    [
        ("ball_in_cup", "active"),
        ("ball_in_cup", "random"),
        ("ball_in_cup", "dasilva"),
        ("basketball", "active"),
    ],
)
def test_tiny_study_writes_results_that_plot_draws(tmp_path, task, learner):
    spec = StudySpec(
        task=task,
        learner=TINY.replace(learner=learner),
        n_seeds=2,
        chunk=3,
        task_kwargs={"horizon": 0.2},
    )
    out = tmp_path / f"{task}_{learner}"
    hist = run_study(spec, out, progress=None)
    res = load_results(out)
    assert res["sp_exp"].shape == (2, TINY.n_updates)
    np.testing.assert_allclose(res["sp_lin"], hist["sp_lin"])
    assert np.all(np.isfinite(res["reward_lin"]))
    assert np.all((res["reward_exp"] >= 0) & (res["reward_exp"] <= 1))
    assert res["meta"]["spec"]["task"] == task
    assert cli.main(["plot", str(out)]) == 0
    assert (out / "skill_performance.png").stat().st_size > 5000
