"""The choice study of a learner beyond the thesis's (scripts/choose_learner.py)
at toy size, its rule on hand-made tables, and ``--preset`` on both CLIs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from aicsm_jax.experiments import ablation
from aicsm_jax.learners import LearnerConfig

ROOT = Path(__file__).resolve().parents[1]
TOY = ["--task", "toy", "--seeds", "2", "--updates", "7", "--init-updates", "3"]
TOY += ["--rollouts", "4", "--gp-steps", "10", "--gp-restarts", "1"]


def _script():
    spec = importlib.util.spec_from_file_location(
        "choose_learner", ROOT / "scripts" / "choose_learner.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["choose_learner"] = mod
    spec.loader.exec_module(mod)
    return mod


def _row(median, mean, eligible=True, n_changed=1):
    return {
        "pooled_km_median": median,
        "pooled_censored_mean": mean,
        "eligible": eligible,
        "n_changed": n_changed,
        "tasks": {},
    }


def test_rule_skips_ineligible_breaks_ties_and_may_choose_nothing():
    rows = {
        "thesis": _row(20.0, 22.0, n_changed=0),
        "a": _row(14.0, 15.0, eligible=False),  # earliest, but lower final SP
        "b": _row(16.0, 17.5),
        "c": _row(16.0, 17.0),  # ties b on the median, lower mean
    }
    got = ablation.choose({"rows": rows})
    assert (got["winner"], got["preset"]) == ("c", "c")
    rows["c"]["pooled_censored_mean"] = rows["b"]["pooled_censored_mean"]
    rows["b"]["n_changed"] = 2
    assert ablation.choose({"rows": rows})["winner"] == "c"  # fewer factors
    # no combination earlier than the thesis's learner: no preset
    for n in ("b", "c"):
        rows[n]["pooled_km_median"] = 20.0
        rows[n]["pooled_censored_mean"] = 25.0
    got = ablation.choose({"rows": rows})
    assert got["winner"] == "thesis" and got["preset"] is None
    rows["b"]["pooled_km_median"] = None  # never: beyond the budget
    assert ablation.choose({"rows": rows})["winner"] == "thesis"


def test_factorial_and_grouping_follow_the_design():
    levels = ablation.combos()
    assert len(levels) == 48 and ablation.combo_name(levels[0]) == "thesis"
    assert ablation.combo_overrides(levels[0], "ball_in_cup") == {}
    bic = ablation.choice_groups("ball_in_cup", levels)
    bb = ablation.choice_groups("basketball", levels)
    # per-task search: Sep-CMA-ES on ball-in-a-cup only; on basketball level B
    # is PoWER, the same runs as level A's
    assert len(bic) == 4 and len(bb) == 2
    assert sum(len(m) for m in bb.values()) == 24
    for groups in (bic, bb):
        for members in groups.values():
            assert len(members) == 12  # A x C x D run jointly


def test_preset_on_the_run_command(monkeypatch):
    from aicsm_jax import cli, learners

    monkeypatch.setitem(learners.PRESETS, "test", {"c_d": -0.01, "delta": 4})
    p = cli.build_parser()
    thesis = cli._learner_config(
        p.parse_args(["run", "--out", "x", "--preset", "thesis"])
    )
    assert thesis == LearnerConfig()
    got = cli._learner_config(
        p.parse_args(["run", "--out", "x", "--preset", "test", "--delta", "3"])
    )
    assert (got.c_d, got.delta) == (-0.01, 3)  # a flag given overrides the preset
    with pytest.raises(SystemExit):
        p.parse_args(["run", "--out", "x", "--preset", "chosen"])


def test_preset_on_the_experiments(monkeypatch):
    from aicsm_jax import learners
    from aicsm_jax.experiments import cli as ecli
    from aicsm_jax.experiments import runner
    from aicsm_jax.experiments.studies import learner_config

    monkeypatch.setitem(learners.PRESETS, "test", {"c_d": -0.01})
    p = ecli.build_parser()
    small = ["ablation", "--task", "toy", "--scale", "small"]
    base = p.parse_args(small)
    o0 = runner.resolve_options("ablation", base)
    assert "preset" not in runner.config_of(o0, "toy")  # records as before
    for name, c_d in (("thesis", -0.1), ("test", -0.01)):
        args = p.parse_args([*small, "--preset", name])
        o = runner.resolve_options("ablation", args)
        assert runner.config_of(o, "toy")["preset"] == name
        cfg = learner_config(o, "toy", delta=2)
        assert cfg.c_d == c_d
        assert cfg.replace(c_d=-0.1) == learner_config(o0, "toy", delta=2)
