"""The choice of a learner beyond the thesis's (scripts/choose_learner.py): its
stages at toy size (stage 1 -> stage 2 -> rule on the summaries, resume, the
refusal of mismatched summaries), the amendment's pass rule and the rule on
hand-made outcomes, the real stages' steps by the H200 rate, and ``--preset``
on both CLIs."""

from __future__ import annotations

import copy
import importlib.util
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from aicsm_jax import learners
from aicsm_jax.experiments import choice_stages as cs
from aicsm_jax.experiments import choice_study
from aicsm_jax.learners import LearnerConfig

ROOT = Path(__file__).resolve().parents[1]
# Two learners (the thesis's, A) as one joint program, 2 seeds per block, two
# chunks of 3 updates: one compiled program serves every toy run below.
TOY = ["--task", "toy", "--seeds", "2", "--updates", "6", "--init-updates", "3"]
TOY += ["--rollouts", "4", "--gp-steps", "10", "--gp-restarts", "1"]
TOY += ["--chunk", "3", "--factors", "A"]


def _script():
    spec = importlib.util.spec_from_file_location(
        "choose_learner", ROOT / "scripts" / "choose_learner.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["choose_learner"] = mod
    spec.loader.exec_module(mod)
    return mod


def _args(tmp, *more):
    return [*TOY, "--summaries", str(tmp / "sum"), "--out", str(tmp / "runs"), *more]


@pytest.fixture(scope="module")
def stage1(tmp_path_factory):
    """Stage 1 at toy size, run once: its folder and its one step's summary."""
    tmp = tmp_path_factory.mktemp("stage1")
    assert _script().main(_args(tmp, "--stage", "1", "--step", "1")) == 0
    return tmp, json.loads((tmp / "sum" / "stage1_step1.json").read_text())


def _force(summary, name, first, sp):
    """A copy of ``summary`` whose learner ``name`` has these outcomes."""
    s = copy.deepcopy(summary)
    for prog in s["programs"]:
        o = prog["outcomes"][name]
        o["updates_to_success"] = [first] * len(o["updates_to_success"])
        o["final_sp"] = [sp] * len(o["final_sp"])
    return s


def test_toy_stage1_stage2_and_the_rule_on_summaries(stage1, tmp_path, capsys):
    from aicsm_jax import study

    tmp1, s1 = stage1
    # the summary: per seed and learner, from the studies themselves
    assert s1["physics"] == cs.PHYSICS and s1["plan"]["physics"] == cs.PHYSICS
    assert (s1["stage"], s1["step"], s1["n_steps"]) == (1, 1, 1)
    assert s1["commit"] and s1["versions"]["jax"] and s1["device"]["backend"]
    assert [(p["task"], p["block"]) for p in s1["programs"]] == [
        ("toy", 0),
        ("toy", 1000),
    ]
    for p in s1["programs"]:
        d = tmp1 / "runs" / "toy" / f"seed{p['block']}" / "schedule"
        for part, name in (("active", "thesis"), ("active_1", "c_d=-0.01")):
            got = choice_study.outcomes(study.load_results(d / part))
            want = cs.decode(p["outcomes"][name])
            np.testing.assert_array_equal(want["final_sp"], got["final_sp"])
            np.testing.assert_array_equal(
                want["updates_to_success"], got["updates_to_success"]
            )
        assert (
            p["fingerprint"]
            == s1["plan"]["programs"][0 if p["block"] == 0 else 1]["fingerprint"]
        )
    # stage 1's summary made to let A pass: earlier on every seed, SP as high
    tmp = tmp_path
    (tmp / "sum").mkdir()
    forced = _force(s1, "c_d=-0.01", 1, 1.0)
    (tmp / "sum" / "stage1_step1.json").write_text(json.dumps(forced))
    script = _script()
    assert script.main(_args(tmp, "--stage", "1", "--decide")) == 0
    rec = json.loads((tmp / "sum" / "stage1.json").read_text())
    scr = rec["decision"]["screening"]
    assert scr["passing"] == ["c_d=-0.01"] and scr["combination"] == "c_d=-0.01"
    assert scr["stage2"] == ["thesis", "c_d=-0.01"]  # the combination runs once
    assert "Passing stage 1: c_d=-0.01" in (tmp / "sum" / "stage1.md").read_text()
    capsys.readouterr()
    assert script.main(_args(tmp, "--stage", "2", "--dry-run")) == 0
    assert "stage 2: 2 learners (thesis, c_d=-0.01)" in capsys.readouterr().out
    # stage 2 on blocks 2000 and 3000, then the rule on its summary alone
    assert script.main(_args(tmp, "--stage", "2", "--step", "1")) == 0
    s2 = json.loads((tmp / "sum" / "stage2_step1.json").read_text())
    assert [p["block"] for p in s2["programs"]] == [2000, 3000]
    assert s2["plan"]["settings"]["stage1_passing"] == ["c_d=-0.01"]
    assert script.main(_args(tmp, "--stage", "2", "--decide")) == 0
    rec2 = json.loads((tmp / "sum" / "stage2.json").read_text())
    assert list(rec2["table"]["rows"]) == ["thesis", "c_d=-0.01"]
    assert rec2["decision"] == choice_study.choose(rec2["table"])
    assert rec2["table"]["rows"]["thesis"]["tasks"]["toy"]["km"]["n"] == 4
    assert "Winner by the rule" in (tmp / "sum" / "stage2.md").read_text()


def test_no_factor_passes_no_stage_2(stage1, tmp_path, capsys):
    _, s1 = stage1
    (tmp_path / "sum").mkdir()
    # A later than the thesis's learner on every seed: nothing passes
    worse = _force(s1, "c_d=-0.01", None, 1.0)
    (tmp_path / "sum" / "stage1_step1.json").write_text(json.dumps(worse))
    script = _script()
    assert script.main(_args(tmp_path, "--stage", "1", "--decide")) == 0
    assert "stage 2 is not run" in capsys.readouterr().out
    assert script.main(_args(tmp_path, "--stage", "2", "--step", "1")) == 0
    assert "stage 2 is not run" in capsys.readouterr().out
    assert not list((tmp_path / "sum").glob("stage2_step*"))


def test_an_interrupted_step_resumes_without_losing_chunks(
    stage1, tmp_path, monkeypatch
):
    from aicsm_jax import study

    real = study.run_study
    seen = []

    def interrupted(*a, **kw):  # a time limit's kill after the first chunk
        def stop(update, metrics):
            if update == 3:
                raise KeyboardInterrupt

        return real(*a, callback=stop, **kw)

    monkeypatch.setattr(study, "run_study", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _script().main(_args(tmp_path, "--stage", "1", "--step", "1"))
    d = tmp_path / "runs" / "toy" / "seed0" / "schedule" / "active"
    meta = study.load_config(d)
    assert (meta["updates_done"], meta.get("complete")) == (3, False)
    assert not (tmp_path / "sum" / "stage1_step1.json").exists()

    def spy(*a, **kw):
        seen.append(kw["resume"])
        return real(*a, callback=lambda u, m: seen.append(u), **kw)

    monkeypatch.setattr(study, "run_study", spy)
    assert _script().main(_args(tmp_path, "--stage", "1", "--step", "1")) == 0
    # block 0 resumed at update 4; block 1000 ran from the start
    assert seen == [True, 4, 5, 6, False, 1, 2, 3, 4, 5, 6]
    got = json.loads((tmp_path / "sum" / "stage1_step1.json").read_text())
    want = stage1[1]
    assert [p["outcomes"] for p in got["programs"]] == [
        p["outcomes"] for p in want["programs"]
    ]


def test_summaries_of_another_plan_are_refused(stage1, tmp_path):
    _, s1 = stage1
    data = cs.merge([s1])
    assert data["toy"]["thesis"]["final_sp"].shape == (4,)  # two blocks stacked
    other = copy.deepcopy(s1)
    other["plan"]["physics"]["impl"] = "warp"
    other["plan_id"] = cs.plan_id(other["plan"])
    spec = copy.deepcopy(s1)
    spec["plan"]["programs"][1]["fingerprint"] = "0" * 16
    spec["plan_id"] = cs.plan_id(spec["plan"])
    vers = copy.deepcopy(s1)
    vers["versions"]["jax"] = "0.0.1"
    twice = copy.deepcopy(s1)
    two_steps = copy.deepcopy(s1)
    two_steps["plan"]["steps"] = [[0], [1]]
    two_steps["plan_id"] = cs.plan_id(two_steps["plan"])
    cases = [
        ([s1, other], "physics"),
        ([s1, spec], "programs"),
        ([s1, vers], "package versions"),
        ([s1, twice], "given twice"),
        ([two_steps], "no summary"),
        ([], "no summaries"),
    ]
    for group, msg in cases:
        if len(group) == 2 and group[1] is not twice:
            group[1]["step"] = 2
        with pytest.raises(cs.SummaryError, match=msg):
            cs.merge(group)
    # the script: one line, and none for summaries of other settings
    (tmp_path / "sum").mkdir()
    (tmp_path / "sum" / "stage1_step1.json").write_text(json.dumps(s1))
    (tmp_path / "sum" / "stage1_step2.json").write_text(json.dumps(other))
    with pytest.raises(SystemExit, match="^error: step 2's summary is of another"):
        _script().main(_args(tmp_path, "--stage", "1", "--decide"))
    (tmp_path / "sum" / "stage1_step2.json").unlink()
    args = _args(tmp_path, "--stage", "1", "--decide")
    args[args.index("--seeds") + 1] = "3"
    with pytest.raises(SystemExit, match="ran with other settings"):
        _script().main(args)
    # a step whose --out holds finished studies of other settings
    tmp1 = stage1[0]
    args = _args(tmp1, "--stage", "1", "--step", "1", "--gp-steps", "11")
    args[args.index("--summaries") + 1] = str(tmp_path / "other")
    with pytest.raises(
        SystemExit, match="^error: .* holds finished studies of another"
    ):
        _script().main(args)


def test_confirmation_decides_from_its_summaries(tmp_path, monkeypatch, capsys):
    script = _script()
    args = _args(tmp_path, "--confirm", "--decide")
    with pytest.raises(SystemExit, match='no preset "chosen"'):
        script.main(args)
    monkeypatch.setitem(learners.PRESETS, "chosen", {"c_d": -0.01})
    plan = script.plan_of(script.parse(args), "confirm")
    assert list(plan["learners"]) == ["chosen", "thesis", "random"]
    assert plan["blocks"] == [cs.CONFIRM_BLOCK] and len(plan["steps"]) == 1
    first = {"chosen": [2, 3, 4, None], "thesis": [5, 6, None, None]}
    first["random"] = [None] * 4
    progs = []
    for _i, p in enumerate(plan["programs"]):
        names = [n for ns in p["learners"] for n in ns]
        out = {
            n: {
                "updates_to_success": first[n],
                "rollouts_to_success": [
                    None if f is None else 10 * f for f in first[n]
                ],
                "final_sp": [0.5, 0.6, 0.7, 0.8],
            }
            for n in names
        }
        progs.append({"task": p["task"], "block": p["block"], "outcomes": out})
    summary = {
        "format": cs.FORMAT,
        "stage": "confirm",
        "step": 1,
        "plan_id": cs.plan_id(plan),
        "versions": {},
        "programs": progs,
        "plan": plan,
    }
    (tmp_path / "sum").mkdir()
    (tmp_path / "sum" / "confirm_step1.json").write_text(json.dumps(summary))
    assert script.main(args) == 0
    rec = json.loads((tmp_path / "sum" / "confirm.json").read_text())
    chosen = rec["table"]["toy"]["chosen"]
    assert chosen["km"]["median"] == 3.0 and chosen["success_by_last_pct"] == 75.0
    assert chosen["median_rollouts_to_success"] == 30.0
    assert 0 < chosen["logrank_vs_random"]["p"] < chosen["logrank_vs_thesis"]["p"]
    assert rec["table"]["toy"]["random"]["km"]["median"] is None
    assert "| toy | chosen | 3 [" in (tmp_path / "sum" / "confirm.md").read_text()


def _outcomes(first, sp):
    return {"updates_to_success": np.asarray(first, float), "final_sp": np.asarray(sp)}


def test_pass_rule_on_constructed_outcomes():
    n = 20
    sp = np.linspace(0.8, 0.9, n)
    thesis = _outcomes([20] * n, sp)
    data = {
        "thesis": thesis,
        "c_d=-0.01": _outcomes([12] * n, sp),  # earlier: passes
        "search=per_task": _outcomes([12] * n, sp - 0.5),  # earlier, SP lower: out
        "streak=3": _outcomes([10] + [20] * (n - 1), sp),  # same median, lower mean
        "bonus=0.5": _outcomes([20] * n, sp),  # same median and mean: no
        "lr=refit": _outcomes([20] * (n - 1) + [np.inf], sp),  # later mean: no
        "parallel=2": _outcomes([25] * n, sp + 0.05),  # later: no
    }
    levels = cs.stage1_levels()
    assert [choice_study.combo_name(lv) for lv in levels] == list(data)
    table = choice_study.outcome_table({"x": data, "y": data}, 40)
    scr = cs.screen(table, levels)
    assert scr["passing"] == ["c_d=-0.01", "streak=3"]
    assert not scr["rows"]["search=per_task"]["passes"]
    assert "not eligible" in scr["rows"]["search=per_task"]["why"]
    assert scr["combination"] == "c_d=-0.01+streak=3"
    assert scr["stage2"] == ["thesis", "c_d=-0.01", "streak=3", "c_d=-0.01+streak=3"]
    # both C levels pass: the combination takes the one that ranked first
    data["bonus=0.5"] = _outcomes([11] * n, sp)
    scr = cs.screen(choice_study.outcome_table({"x": data, "y": data}, 40), levels)
    assert scr["passing"] == ["c_d=-0.01", "streak=3", "bonus=0.5"]
    assert scr["combination"] == "c_d=-0.01+bonus=0.5"
    assert scr["stage2"][-1] == "c_d=-0.01+bonus=0.5" and len(scr["stage2"]) == 5
    # nothing earlier than the thesis's learner: no stage 2
    for k in ("c_d=-0.01", "streak=3", "bonus=0.5"):
        data[k] = thesis
    scr = cs.screen(choice_study.outcome_table({"x": data, "y": data}, 40), levels)
    assert scr["passing"] == [] and scr["stage2"] == [] and scr["combination"] is None


def test_real_stages_steps_fit_a_gpu_call(capsys, monkeypatch):
    assert _script().main(["--stage", "1", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "stage 1: 7 learners" in out and "2,600 runs in 10 programs" in out
    est = [float(x) for x in re.findall(r"step \d+: ~(\d+) s", out)]
    assert len(est) >= 2 and max(est) < cs.STEP_LIMIT_S
    # stage 2 at its largest (every factor passes) and the confirmation
    s = _script().settings_of(_script().parse(["--stage", "2", "--dry-run"]), False)
    every = cs.stage1_levels()
    worst = [every[0], *every[1:], (1, 1, 1, 1, 1)]
    plan2 = cs.make_plan(2, cs.stage_learners(worst, cs.TASKS), s, (2000, 3000))
    monkeypatch.setitem(
        learners.PRESETS,
        "chosen",
        {"c_d": -0.01, "max_region_streak": 3, "lr_refit": True, "n_parallel": 2},
    )
    plan3 = _script().plan_of(_script().parse(["--confirm", "--dry-run"]), "confirm")
    assert [p["task"] for p in plan3["programs"]][-1] == "basketball2d"
    for plan in (plan2, plan3):
        assert max(cs.step_estimates(plan)) < cs.STEP_LIMIT_S
        steps = sorted(i for st in plan["steps"] for i in st)
        assert steps == list(range(len(plan["programs"])))  # each program once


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
    got = choice_study.choose({"rows": rows})
    assert (got["winner"], got["preset"]) == ("c", "c")
    rows["c"]["pooled_censored_mean"] = rows["b"]["pooled_censored_mean"]
    rows["b"]["n_changed"] = 2
    assert choice_study.choose({"rows": rows})["winner"] == "c"  # fewer factors
    # no combination earlier than the thesis's learner: no preset
    for n in ("b", "c"):
        rows[n]["pooled_km_median"] = 20.0
        rows[n]["pooled_censored_mean"] = 25.0
    got = choice_study.choose({"rows": rows})
    assert got["winner"] == "thesis" and got["preset"] is None
    rows["b"]["pooled_km_median"] = None  # never: beyond the budget
    assert choice_study.choose({"rows": rows})["winner"] == "thesis"


def test_factorial_and_grouping_follow_the_design():
    levels = choice_study.combos()
    assert len(levels) == 48 and choice_study.combo_name(levels[0]) == "thesis"
    assert choice_study.combo_overrides(levels[0], "ball_in_cup") == {}
    bic = choice_study.choice_groups("ball_in_cup", levels)
    bb = choice_study.choice_groups("basketball", levels)
    # per-task search: Sep-CMA-ES on ball-in-a-cup only; on basketball level B
    # is PoWER, the same runs as level A's
    assert len(bic) == 4 and len(bb) == 2
    assert sum(len(m) for m in bb.values()) == 24
    for groups in (bic, bb):
        for members in groups.values():
            assert len(members) == 12  # A x C x D run jointly


def test_preset_on_the_run_command(monkeypatch):
    from aicsm_jax import cli, learners
    from aicsm_jax.console import options

    monkeypatch.setitem(learners.PRESETS, "test", {"c_d": -0.01, "delta": 4})
    p = cli.build_parser()
    thesis = options.learner_config(
        p.parse_args(["run", "--out", "x", "--preset", "thesis"])
    )
    assert thesis == LearnerConfig()
    got = options.learner_config(
        p.parse_args(["run", "--out", "x", "--preset", "test", "--delta", "3"])
    )
    assert (got.c_d, got.delta) == (-0.01, 3)  # a flag given overrides the preset
    with pytest.raises(SystemExit):
        p.parse_args(["run", "--out", "x", "--preset", "chosen"])


def test_preset_on_the_experiments(monkeypatch):
    from aicsm_jax import learners
    from aicsm_jax.experiments import command as ecli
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
