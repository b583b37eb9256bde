"""Scripts: thesis_experiments.py and results_report.py at tiny sizes (toy task,
CPU)."""

import dataclasses
import importlib.util
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import experiments_regression as REG
import jax
import numpy as np
import pytest

from aicsm_jax import cli as aicsm_cli
from aicsm_jax import experiments as X
from aicsm_jax import learning_rate, power_curves
from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import ablation, common, reward_model, runner, stats
from aicsm_jax.experiments import lr_curves as lr_exp
from aicsm_jax.experiments.power_runs import power_runs
from aicsm_jax.experiments.studies import learner_config
from aicsm_jax.experiments.task_cache import TaskCache
from aicsm_jax.study import load_results

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RESULT_KEYS = {
    "experiment",
    "thesis_section",
    "task",
    "command",
    "equivalent_command",
    "config",
    "seeds",
    "versions",
    "device",
    "wall_time_s",
    "numbers",
    "comparisons",
    "claims",
    "figures",
    "rollouts",
    "summary",
}


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


TE = _load("thesis_experiments")
RR = _load("results_report")
# The regression records' arguments (PoWER's best 4 of the small preset, as
# when they were made): every test here runs or reuses that one folder.
SMALL = REG.SMALL


def _small(exp: str):
    return X.get(exp).presets["small"]


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """Every subcommand once, at the small preset, into one folder, and the
    regression records of their numbers, read before a test here adds to that
    folder."""
    out = tmp_path_factory.mktemp("thesis")
    return out, REG.run_all(out, TE)


@pytest.fixture(scope="module")
def results(ran):
    return ran[0]


@pytest.mark.parametrize("exp", REG.EXPERIMENTS)
def test_experiment_numbers_unchanged(ran, exp):
    """The numbers and histories of each experiment equal its record
    (tests/data/experiments_regression/, tolerances in experiments_regression)."""
    assert set(REG.EXPERIMENTS) == set(X.EXPERIMENTS)
    old = json.loads((REG.DATA / f"{exp}.json").read_text())
    errors: list[str] = []
    REG.compare(ran[1][exp], old, exp, errors)
    assert not errors, "\n".join(errors[:20])


def _result(out: Path, exp: str) -> dict:
    return json.loads((out / exp / "toy" / "result.json").read_text())


def _all_numbers(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _all_numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _all_numbers(v)
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield x


@pytest.mark.parametrize("exp", X.EXPERIMENTS)
def test_each_experiment_writes_result_and_figures(results, exp):
    res = _result(results, exp)
    assert set(res) >= RESULT_KEYS, RESULT_KEYS - set(res)
    assert res["experiment"] == exp and res["task"] == "toy"
    assert res["rollouts"] > 0
    assert res["seeds"]["n_seeds"] == _small(exp).seeds
    assert res["versions"]["jax"] == jax.__version__
    assert res["device"]["backend"] == "cpu"
    assert all(math.isfinite(v) for v in _all_numbers(res["numbers"]))
    assert res["figures"], "no figure written"
    for name in res["figures"].values():
        data = (results / exp / "toy" / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, name
    # the equivalent command reproduces this experiment's config
    args = TE.build_parser().parse_args(res["equivalent_command"].split()[2:])
    o = runner.resolve_options(exp, args)
    assert common.jsonable(runner.config_of(o, "toy")) == res["config"]
    assert res["thesis_section"] == X.get(exp).section


def test_csm_optima_numbers(results):
    n = _result(results, "csm-optima")["numbers"]
    assert set(n["avg_reward"]) == {"gpdmp3", "rbf3", "rbf6"}
    for nm, v in n["avg_reward"].items():
        assert 0.0 <= v <= 1.0
        assert v == pytest.approx(np.mean(n["avg_reward_per_seed"][nm]), rel=1e-6)
        lo, hi = n["avg_reward_ci"][nm]
        assert lo <= v <= hi
    assert n["taus"] == [30.0, 32.0, 35.0, 37.0, 39.0, 41.0]
    assert n["taus3"] == [30.0, 35.0, 41.0]
    # the toy task has no thesis numbers
    rows = _result(results, "csm-optima")["comparisons"]
    assert all(r["thesis"] is None for r in rows)


def test_learning_rate_numbers(results):
    res = _result(results, "learning-rate")
    n = res["numbers"]
    S, T = res["seeds"]["n_seeds"], len(n["taus"])
    assert 35.0 in n["taus"]
    for model in ("fit_eq43", "fit_eq34", "fit_eq45"):
        assert np.asarray(n[model]["a"]).shape == (S, T)
        assert np.all(np.asarray(n[model]["a"]) > 0)
    for key in ("translation_eq34", "translation_eq45"):
        assert set(n[key]) == {
            "a_cv",
            "rms_individual",
            "rms_common",
            "ratio",
            "rel_range",
        }
    U = _small("learning-rate").updates
    conv = np.asarray(n["power_tau0_converged_per_seed"])
    assert conv.shape == (S,) and n["power_tau0_converged_median"] == np.median(conv)
    assert np.asarray(n["reward_exp_mean"]).shape == (T, U + 1)
    assert set(res["figures"]) == {"Fig. 18", "Fig. 19"}


def test_reward_model_numbers(results):
    n = _result(results, "reward-model")["numbers"]
    K = 15
    for key in ("observed", "gp_mean", "gp_std", "delta_r", "eisp"):
        assert np.asarray(n[key]).shape == (2, K), key
    assert np.all(np.asarray(n["delta_r"]) >= 0)  # J is increasing
    # The snapshot is the study's: rewards before the block, the task it chose.
    h = load_results(n["study"])
    u, delta = n["updates_before"], _small("reward-model").delta
    np.testing.assert_allclose(n["observed"], h["reward_lin"][:2, u - 1], rtol=1e-6)
    np.testing.assert_allclose(n["practised_tau"], h["task"][:2, u])
    np.testing.assert_allclose(n["lr_params"], h["lr_params"][:2, u - 1], rtol=1e-6)
    # Both errors, recomputed from the rewards after the block.
    after = h["reward_lin"][:2, u + delta - 1]
    obs = np.asarray(n["observed"])
    assert n["rmse_no_change"] == pytest.approx(np.sqrt(np.mean((obs - after) ** 2)))
    cfg = learner_config(_small("reward-model"), "toy", learner="active")
    taus = np.asarray(n["taus"])
    pred = [
        reward_model.eq38(cfg, m, d, t, taus, taus)
        for m, d, t in zip(
            np.asarray(n["gp_mean"]),
            np.asarray(n["delta_r"]),
            h["task"][:2, u],
            strict=True,
        )
    ]
    want = np.sqrt(np.mean((np.asarray(pred) - after) ** 2))
    assert n["rmse_eq38_prediction"] == pytest.approx(want, rel=1e-5)


def test_optimum_learners_orders(results):
    for exp in ("random-optima", "dasilva"):
        n = _result(results, exp)["numbers"]
        orders = np.asarray(n["task_orders_first_seeds"])
        p = _small(exp)
        assert orders.shape[1] == p.tasks_learned + 1
        np.testing.assert_array_equal(orders[:, 0], 35.0)  # tau0 first
        assert n["n_updates"] == p.init_updates + p.to_optimum * p.tasks_learned


def test_active_vs_random_studies_and_stats(results):
    res = _result(results, "active-vs-random")
    p = _small("active-vs-random")
    for learner in ("active", "random"):
        h = load_results(results / "active-vs-random" / "toy" / learner)
        assert h["sp_exp"].shape == (p.seeds, p.updates)
        assert h["meta"]["spec"]["learner"]["learner"] == learner
    by_n = res["numbers"]["by_seed_count"]
    folder = results / "active-vs-random" / "toy"
    assert set(by_n) == {str(n) for n in (*p.report_seeds, p.seeds)}
    for k, b in by_n.items():
        rand = load_results(results / "active-vs-random" / "toy" / "random")
        at = b["at_update"]
        assert 1 <= at <= p.updates
        # the random learner's success rate at that update, from its study
        want = 100 * rand["success_rate"][: int(k), at - 1].mean()
        assert b["random_success_rate_pct"] == pytest.approx(want)
        # the test on the same seeds' updates to success, "never" = budget + 1
        first = [
            updates_to_success(load_results(folder / lr)["success_rate"][: int(k)])
            for lr in ("active", "random")
        ]
        cens = [np.where(np.isfinite(f), f, p.updates + 1.0) for f in first]
        assert b["mann_whitney_updates"] == pytest.approx(stats.mann_whitney_u(*cens))
        # censored statistics: log-rank and Kaplan-Meier of the same seeds
        assert b["logrank"] == pytest.approx(stats.logrank(*first, p.updates))
        assert b["km_median"]["active"] == stats.km_median(first[0], p.updates)
        after = b["after_init_updates"]["active"]
        assert after["n_seeds"] == int(k)
        assert after["censored_at"] == p.updates - b["n_init_updates"] + 1
    assert "Fig. 22" in res["figures"]
    # how the seeds end, and where each group practised
    oc = res["numbers"]["outcomes"]
    for learner in ("active", "random"):
        h = load_results(results / "active-vs-random" / "toy" / learner)
        fin = h["success_rate"][:, -1]
        np.testing.assert_allclose(oc[learner]["final_success_per_seed"], fin)
        assert oc[learner]["stuck_pct"] == pytest.approx(100 * np.mean(fin < 0.2))
        share = np.asarray(oc[learner]["practised_share"]["all"])
        assert share.shape == (len(h["tau_values"]),)
        assert share.sum() == pytest.approx(1.0)
    for fig in ("outcomes", "kaplan_meier"):
        png = results / "active-vs-random" / "toy" / res["figures"][fig]
        assert png.read_bytes()[:8] == PNG_MAGIC


def test_reanalyse_reuses_the_studies_and_keeps_the_record(results, capsys):
    folder = results / "active-vs-random" / "toy" / "active"
    before = (folder / "results.npz").stat().st_mtime_ns
    old = _result(results, "active-vs-random")
    argv = ["active-vs-random", *SMALL, "--reanalyse", "--out", str(results)]
    assert TE.main(argv) == 0
    assert "--reanalyse: analysing again" in capsys.readouterr().out
    assert (folder / "results.npz").stat().st_mtime_ns == before  # not rerun
    new = _result(results, "active-vs-random")
    assert new["numbers"]["by_seed_count"] == old["numbers"]["by_seed_count"]
    assert new["earlier_runs"][-1]["command"] == old["command"]
    # --reanalyse does not open a folder to other settings
    with pytest.raises(SystemExit, match="other settings"):
        TE.main([*argv[:-2], "--seeds", "4", "--out", str(results)])


def test_ablation_reuses_the_active_study(results):
    res = _result(results, "ablation")
    assert res["studies"]["baseline"] == str(
        results / "active-vs-random" / "toy" / "active"
    )
    rows = res["numbers"]["variants"]
    assert set(rows) == {"baseline", "delta=1"}
    assert "mann_whitney_vs_baseline" in rows["delta=1"]
    lr = rows["delta=1"]["logrank_vs_baseline"]
    assert 0 <= lr["p"] <= 1
    # the reused baseline is the active study's numbers
    avr = _result(results, "active-vs-random")["numbers"]["by_seed_count"]
    big = avr[str(_small("active-vs-random").seeds)]
    assert rows["baseline"]["final_sp_mean"] == pytest.approx(
        big["final_sp"]["active"][0]
    )


def test_all_loads_finished_experiments(results, capsys):
    before = {p: p.stat().st_mtime_ns for p in results.glob("*/toy/result.json")}
    assert TE.main(["all", *SMALL, "--out", str(results)]) == 0
    text = capsys.readouterr().out
    assert text.count("already done") == len(X.EXPERIMENTS)
    after = {p: p.stat().st_mtime_ns for p in results.glob("*/toy/result.json")}
    assert before == after


def test_all_gives_the_options_every_experiment_has_to_each():
    """``all --seeds/--rollouts/--n-best``: every experiment's options take
    them; the rest stay the --scale preset's."""
    args = TE.build_parser().parse_args(
        ["all", "--task", "toy", "--scale", "small", "--n-seeds", "3", "--n-best", "2"]
    )
    for name, o in runner.resolve_all(args).items():
        assert (o.seeds, o.n_best) == (3, 2), name
        assert o.rollouts == _small(name).rollouts, name


def test_other_settings_in_the_same_folder_are_refused(results):
    with pytest.raises(SystemExit, match="other settings"):
        TE.main(["csm-optima", *SMALL, "--seeds", "3", "--out", str(results)])


def test_more_ablation_variants_reuse_the_finished_ones(results, capsys):
    folder = results / "ablation" / "toy" / "delta_1"
    before = (folder / "results.npz").stat().st_mtime_ns
    argv = ["ablation", *SMALL, "--variants", "baseline", "delta=1", "delta=4"]
    assert TE.main([*argv, "--out", str(results)]) == 0
    assert "variants changed: analysing again" in capsys.readouterr().out
    assert (folder / "results.npz").stat().st_mtime_ns == before  # not rerun
    res = _result(results, "ablation")
    assert set(res["numbers"]["variants"]) == {"baseline", "delta=1", "delta=4"}
    # the earlier run's record is kept, and its time counted in
    (earlier,) = res["earlier_runs"]
    assert earlier["config"]["variants"] == ["baseline", "delta=1"]
    assert res["wall_time_s"] > earlier["wall_time_s"]


def test_dry_run_estimates_match_the_runs(results, tmp_path, capsys):
    out = tmp_path / "plan"
    assert TE.main(["all", *SMALL, "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "total:" in text and not out.exists()
    args = TE.build_parser().parse_args(["all", *SMALL])
    task = TaskCache().get("toy", runner.resolve_options("csm-optima", args))
    for exp in ("csm-optima", "learning-rate", "reward-model", "random-optima"):
        est = runner.estimate(exp, task, runner.resolve_options(exp, args))
        assert est["rollouts"] == _result(results, exp)["rollouts"], exp
    assert TE.main(["all", "--task", "toy", "--dry-run", "--out", str(out)]) == 0
    assert "rollouts" in capsys.readouterr().out


def test_dry_run_says_which_runs_the_out_folder_would_reuse(results, tmp_path, capsys):
    """A reproduce command into a folder that holds the result computes nothing;
    --dry-run says so, per experiment and in the total."""
    argv = ["csm-optima", *SMALL, "--dry-run"]
    assert TE.main([*argv, "--out", str(results)]) == 0
    text = capsys.readouterr().out
    assert "REUSED: " in text and "nothing is computed" in text
    assert "1 of 1 would reuse what --out" in text
    assert TE.main([*argv, "--out", str(results), "--updates", "3"]) == 0
    assert "REFUSED: " in capsys.readouterr().out  # other settings: the run refuses
    for other in (["--out", str(results), "--force"], ["--out", str(tmp_path)]):
        assert TE.main([*argv, *other]) == 0
        text = capsys.readouterr().out
        assert "REUSED" not in text and "would reuse" not in text


def test_results_report_mentions_every_experiment(results, tmp_path):
    docs = tmp_path / "docs"
    assert RR.main(["--results", str(results), "--docs", str(docs)]) == 0
    text = (docs / "results.md").read_text()
    for exp in X.EXPERIMENTS:
        assert f"`{exp}`" in text, exp
        assert "Not run yet" not in text
    links = [
        ln[ln.index("](") + 2 : -1] for ln in text.splitlines() if ln.startswith("![")
    ]
    assert len(links) >= len(X.EXPERIMENTS)
    for link in links:
        assert link.startswith("figures/")
        assert (docs / link).read_bytes()[:8] == PNG_MAGIC
    assert "cpu" in text and "python scripts/thesis_experiments.py" in text


def test_results_report_tables_the_ablation_variants(results, tmp_path):
    """One row per variant, with the numbers of its result.json."""
    docs = tmp_path / "docs"
    assert RR.main(["--results", str(results), "--docs", str(docs)]) == 0
    text = (docs / "results.md").read_text()
    rows = _result(results, "ablation")["numbers"]["variants"]
    table = [ln for ln in text.splitlines() if ln.startswith("| ") and "SP" not in ln]
    for v, r in rows.items():
        name = "default" if v == "baseline" else v
        row = next(ln for ln in table if ln.startswith(f"| {name} |"))
        assert f"{r['final_sp_mean']:.3f}" in row, row
        if v != "baseline":  # the log-rank p, not Mann-Whitney's
            assert f"| {RR._p(r['logrank_vs_baseline'])}; " in row, row
    assert "p values: log-rank on updates to success" in text


def test_results_report_lists_missing_experiments(results, tmp_path):
    part = tmp_path / "part"
    (part / "csm-optima").mkdir(parents=True)
    src = results / "csm-optima" / "toy"
    dst = part / "csm-optima" / "toy"
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    docs = tmp_path / "docs"
    RR.main(["--results", str(part), "--docs", str(docs)])
    text = (docs / "results.md").read_text()
    assert text.count("Not run yet") == len(X.EXPERIMENTS) - 1


def test_results_report_labels_a_second_results_folder(results, tmp_path):
    more = tmp_path / "results_more"
    src = results / "active-vs-random" / "toy"
    dst = more / "active-vs-random" / "toy"
    dst.mkdir(parents=True)
    for f in src.iterdir():
        if f.is_file():
            (dst / f.name).write_bytes(f.read_bytes())
    docs = tmp_path / "docs"
    assert RR.main(["--results", str(results), str(more), "--docs", str(docs)]) == 0
    text = (docs / "results.md").read_text()
    seeds = _small("active-vs-random").seeds
    assert f"### toy, {seeds} seeds (results_more)" in text
    assert f"--results {results} {more}" in text
    tagged = [ln for ln in text.splitlines() if "results_more_" in ln and "![" in ln]
    assert tagged and all(
        (docs / ln[ln.index("](") + 2 : -1]).is_file() for ln in tagged
    )


def test_results_report_reads_an_open_interval_as_reaching_beyond_the_budget():
    row = {"quantity": "q", "thesis": 20, "ours": 26, "unit": "updates"}
    assert RR.verdict({**row, "ci": [19, None]}, 40) == "consistent"
    assert RR.verdict({**row, "ci": [21, None]}, 40) == "differs"
    # Both ends beyond the budget: only a number beyond it lies inside.
    assert RR.verdict({**row, "ci": [None, None]}, 40) == "differs"
    assert RR.verdict({**row, "thesis": 45, "ci": [None, None]}, 40) == "consistent"
    assert "is consistent with" in RR.sentence({**row, "ci": [19, None]}, 40)


def test_results_report_says_none_in_words():
    text = RR.words(
        "median 21.5 vs None; random None (95 % CI [None, None]); 'None' is beyond "
        "the budget; random 54.0 (95 % CI [44.0, None]); active: median None "
        "updates (thesis None)"
    )
    assert "None" not in text
    assert "[44.0, beyond the budget]" in text and "(no thesis number)" in text
    assert "median beyond the budget" in text


def test_results_report_gives_the_kaplan_meier_median_of_5_4():
    """Table, sentence and summary give the median the claims and tests use."""
    km = {"active": {"median": 34.0, "ci": [27.0, 39.0]}, "random": {}}
    res = {
        "experiment": "active-vs-random",
        "comparisons": [
            {
                "quantity": "active: median updates to success on every tau (32 seeds)",
                "thesis": None,
                "ours": 34.5,
                "ci": [28.5, 38.5],
                "unit": "updates",
            }
        ],
        "numbers": {"by_seed_count": {"32": {"km_median": km}}},
    }
    (row,) = RR.km_rows(res)
    assert (row["ours"], row["ci"]) == (34.0, [27.0, 39.0])
    assert res["comparisons"][0]["ours"] == 34.5  # the record is left as it is


def test_results_report_agreement_of_two_runs():
    """Each number in the other's interval, overlap only, or disjoint; None is
    a number beyond the budget, an open end reaches beyond it."""
    assert RR.agreement(20, [19, 22], 20, [19, 20], 40) == "agree"
    assert RR.agreement(30, [21, 39], 38.7, [32.8, 44.5], 40) == "intervals overlap"
    assert RR.agreement(30, [21, 33], 38.7, [34, 44.5], 40) == "differ"
    assert RR.agreement(None, [None, None], None, [None, None], 40) == "agree"
    assert RR.agreement(None, [38, None], 20, [19, 22], 40) == "differ"
    assert RR.agreement(36, [35, None], None, [37, None], 40) == "intervals overlap"


def test_results_manifest_names_the_folders_in_the_tree():
    """Every run results/README.md lists as in the tree is there, and the GPU
    replication is the run its entry says (card, seeds, physics)."""
    text = (ROOT / "results" / "README.md").read_text()
    listed = text.split("## Runs no longer in the tree")[0]
    folders = [ln.split("`")[1] for ln in listed.splitlines() if ln.startswith("| `")]
    assert "5.4_ball_in_cup+basketball_seed4000_gpu/" in folders
    for f in folders:
        assert (ROOT / "results" / f).is_dir(), f
    gpu = ROOT / "results" / "5.4_ball_in_cup+basketball_seed4000_gpu"
    for task in ("ball_in_cup", "basketball"):
        res = json.loads((gpu / "active-vs-random" / task / "result.json").read_text())
        assert res["device"]["devices"] == ["NVIDIA H200"]
        assert res["seeds"]["base_seed"] == 4000 and res["seeds"]["n_seeds"] == 256
        assert res["config"]["backend"] == "mjx"
        for k in ("active", "random"):
            assert (gpu / "active-vs-random" / task / k / "results.npz").is_file()
    assert not list(gpu.rglob("checkpoint*"))


def test_committed_results_regenerate_docs_results_md(tmp_path):
    """docs/results.md is what the report makes of the committed runs."""
    docs = tmp_path / "docs"
    docs.mkdir()
    for name in ("results_preface.md", "results_discussion.md"):
        (docs / name).write_bytes((ROOT / "docs" / name).read_bytes())
    runs = [str(ROOT / d) for d in RR.DEFAULT_RUNS]
    assert RR.main(["--results", *runs, "--docs", str(docs)]) == 0
    made = (docs / "results.md").read_text().replace(f"{ROOT}/", "")
    assert made == (ROOT / "docs" / "results.md").read_text()
    for fig in (docs / "figures").iterdir():
        assert fig.read_bytes() == (ROOT / "docs" / "figures" / fig.name).read_bytes()


# --------------------------------------------------------------- the pieces
def test_power_runs_batched_equals_alone_and_eager():
    """A (seed, tau) curve does not depend on what runs beside it; jit == eager."""
    args = TE.build_parser().parse_args(["csm-optima", *SMALL, "--updates", "3"])
    o = runner.resolve_options("csm-optima", args)
    task = TaskCache().get("toy", o)
    both, _ = power_runs(task, np.array([30.0, 35.0], np.float32), o)
    alone, _ = power_runs(
        task, np.array([35.0], np.float32), dataclasses.replace(o, seeds=1)
    )
    np.testing.assert_allclose(
        both.reward_exp[:, :1, 1], alone.reward_exp[:, :, 0], rtol=1e-5, atol=1e-6
    )
    np.testing.assert_allclose(both.theta[:, 0, 1], alone.theta[:, 0, 0], atol=1e-5)
    assert both.reward_exp.shape == (4, 2, 2)
    # PoWER from the demo improves the mean policy's reward
    assert np.all(both.reward_exp.max(axis=0) >= both.reward_exp[0])
    assert np.any(both.reward_exp[-1] > both.reward_exp[0])
    run = power_curves.make_power_curves(task, power_curves.config(task, 1, 2, 2))
    keys = power_curves.fold_in_keys(jax.random.split(jax.random.PRNGKey(0), 2), 1)
    taus = jax.numpy.asarray([30.0, 41.0])
    jitted = run(keys, taus)
    with jax.disable_jit():
        eager = run(keys, taus)
    np.testing.assert_allclose(
        np.asarray(eager.reward_lin), np.asarray(jitted.reward_lin), rtol=1e-4
    )


def test_all_runs_the_power_experiments_of_a_task_as_one_batch(tmp_path, monkeypatch):
    """all: the driver runs csm-optima's and learning-rate's PoWER of the first
    task as one batch into its PowerRunCache, hands that cache to both
    experiments, and their taus come from it without another batch; without
    a cache power_runs keeps nothing."""
    from aicsm_jax.experiments import csm_optima

    args = TE.build_parser().parse_args(["all", *SMALL, "--out", str(tmp_path)])
    args.argv = []
    options = runner.resolve_all(args)
    lr = options[lr_exp.NAME]  # the small presets differ in updates: make them share
    options[lr_exp.NAME] = dataclasses.replace(lr, updates=_small("csm-optima").updates)
    drv = runner.Driver(options, runner.driver_options(args))
    batches = []
    make = power_curves.make_power_curves
    monkeypatch.setattr(
        power_curves, "make_power_curves", lambda *a: batches.append(a) or make(*a)
    )
    drv.run_shared_power("toy")
    assert len(batches) == 1
    task = drv.task(csm_optima.NAME, "toy")
    for mod in (csm_optima, lr_exp):
        o = drv.options[mod.NAME]
        taus = mod.power_taus(task, o)
        cur, _ = power_runs(task, taus, o, drv.power)
        assert cur.reward_exp.shape == (o.updates + 1, o.seeds, len(taus))
    assert len(batches) == 1  # both from the shared batch
    o = drv.options[csm_optima.NAME]
    power_runs(task, csm_optima.power_taus(task, o), o)
    assert len(batches) == 2  # no cache: nothing kept between calls
    handed = {}

    def run(name):
        def fake(task, o, out, source=None, **shared):
            handed[name] = shared
            return {"summary": "", "rollouts": 0}

        return fake

    for name in X.EXPERIMENTS:
        e = X.REGISTRY[name]
        monkeypatch.setitem(
            runner.REGISTRY, name, dataclasses.replace(e, run=run(name))
        )
        drv.run_experiment(name, "toy")
    assert {n for n, kw in handed.items() if kw} == {"csm-optima", "learning-rate"}
    assert all(kw["power"] is drv.power for kw in handed.values() if kw)


def test_first_reaching_and_task_order():
    curve = np.array([[0.0, 0.5, 0.96, 1.0, 0.99], [0.0, 0.0, 0.0, 0.2, 0.1]])
    np.testing.assert_array_equal(common.first_reaching(curve), [2, 3])
    hist = np.array([[35, 35, 35, 30, 30, 41, 41], [35, 35, 35, 43, 43, 43, 43]])
    np.testing.assert_array_equal(
        common.task_order(hist, n_init=3, block=2), [[35, 30, 41], [35, 43, 43]]
    )


def _curves(rates, shifts, noise, seed=0):
    t = np.arange(16, dtype=np.float32)
    rng = np.random.default_rng(seed)
    J = np.stack(
        [-np.exp(-a * (t - b)) for a, b in zip(rates, shifts, strict=True)]
    ) + noise * rng.normal(size=(len(rates), t.size))
    return t, J[None].astype(np.float32)  # (1, T, n)


def _fit45(t, J):
    cfg = learning_rate.eq45()
    f = jax.vmap(
        jax.vmap(lambda j: learning_rate.fit(cfg, t, j, np.ones(t.size, bool)))
    )
    return f(J)


def test_translation_analysis_tells_shifted_from_different_curves():
    t, J = _curves([0.4, 0.4, 0.4], [-3.0, 0.0, 2.5], noise=0.01)
    tr = lr_exp.translation_analysis(t, J, _fit45(t, J), shift_c=False)
    assert tr.a_cv < 0.05
    assert tr.ratio < 1.5 and tr.rel_range < 0.05
    t, J = _curves([0.15, 0.4, 1.2], [-3.0, 0.0, 2.5], noise=0.01)
    tr2 = lr_exp.translation_analysis(t, J, _fit45(t, J), shift_c=False)
    assert tr2.a_cv > 0.5
    assert tr2.ratio > 3.0


def test_report_verdicts_and_sentences():
    row = common.comparison("x", 0.615, 0.60, (0.58, 0.63), better="higher")
    assert RR.verdict(row) == "consistent"
    assert "consistent" in RR.sentence(row)
    row = common.comparison("x", 0.615, 0.60, (0.599, 0.601), better="higher")
    assert RR.verdict(row) == "close"
    row = common.comparison("u", 20, 31, (29, 33), unit="updates", better="lower")
    assert RR.verdict(row) == "differs"
    s = RR.sentence(row)
    assert "55 % higher" in s and "worse than the thesis" in s
    row = common.comparison("u", 20, None, (None, None), unit="updates", better="lower")
    assert RR.verdict(row) == "not reached"
    assert "40 updates" in RR.sentence(row, 40)
    assert RR.verdict(common.comparison("q", None, 1.0)) == "no thesis number"


def test_aicsm_jax_experiment_reaches_the_same_runs(results, capsys):
    """``aicsm-jax experiment NAME`` parses the same options: it finds the run."""
    before = (results / "csm-optima" / "toy" / "result.json").stat().st_mtime_ns
    argv = ["experiment", "csm-optima", *SMALL, "--out", str(results)]
    assert aicsm_cli.main(argv) == 0
    assert "already done" in capsys.readouterr().out
    after = (results / "csm-optima" / "toy" / "result.json").stat().st_mtime_ns
    assert before == after
    with pytest.raises(SystemExit, match="other settings"):
        aicsm_cli.main([*argv[:-2], "--seeds", "3", "--out", str(results)])


def test_dry_run_time_of_the_c_backend_is_the_median_per_step_of_cpu_records(
    tmp_path,
):
    """The MuJoCo C time model: the median wall time per physics step of the
    finished C records made on a CPU; GPU machines' and borrowed studies' are
    left out."""

    def rec(name, wall, rollouts, backend="c", device="cpu", studies=None):
        r = {
            "experiment": "active-vs-random",
            "task": "ball_in_cup",
            "config": {"backend": backend},
            "device": {"backend": device},
            "physics_steps_per_rollout": 1000,
            "rollouts": rollouts,
            "wall_time_s": wall,
        }
        if studies is not None:
            r["studies"] = studies
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(r))
        return p

    paths = [
        rec("a", 7.0, 1000),  # 7 us per step
        rec("b", 16.0, 2000),  # 8 us
        rec("c", 90.0, 10000),  # 9 us
        rec("gpu", 1.0, 1000, device="gpu"),  # left out
        rec("mjx", 1.0, 1000, backend="mjx"),  # left out
        rec("borrowed", 1.0, 1000, studies={"x": "out/other/task/active"}),
    ]
    assert runner.calibrate_c_step_us(paths) == pytest.approx(8.0)
    assert runner.calibrate_c_step_us(paths[3:5]) is None
    o = _small("active-vs-random")
    task = SimpleNamespace(
        name="toy", tau_values=np.zeros(3), n_control=1000, n_substeps=1
    )
    c = SimpleNamespace(**{**vars(o), "backend": "c"})
    est = runner.estimate("active-vs-random", task, c, c_step_us=8.0)
    assert est["rollout_time_s"] == pytest.approx(8e-6 * 1000 * est["rollouts"])


def test_ablation_variants_each_change_the_learner():
    """Every variant differs from the reference (eisp=as_written no longer did)."""
    o = _small("ablation")
    base = learner_config(o, "toy", learner="active", delta=o.delta)
    for v, kw in ablation.VARIANTS.items():
        cfg = learner_config(o, "toy", **{"learner": "active", "delta": o.delta, **kw})
        assert (cfg == base) == (v == ablation.BASELINE), v
    # The reference is labelled by what its study ran, not by the word "baseline".
    for eisp in ("as_written", "candidate"):
        spec = dataclasses.asdict(base.replace(eisp_variant=eisp))
        label = ablation.label(ablation.BASELINE, {"meta": {"spec": {"learner": spec}}})
        assert f"eq. (38) {eisp.replace('_', ' ')}" in label, label
        assert f"Delta = {o.delta}" in label and "CSM on regions" in label
    assert ablation.label("delta=1", {}) == "delta=1"


def test_physics_option_reaches_the_task_kwargs_and_the_study_spec():
    from aicsm_jax.experiments.power_runs import power_key
    from aicsm_jax.experiments.studies import make_spec
    from aicsm_jax.tasks.scene import PHYSICS_PRESETS

    argv = ["active-vs-random", "--task", "ball_in_cup", "--scale", "small"]
    args = TE.build_parser().parse_args([*argv, "--physics", "fast"])
    o = runner.resolve_options("active-vs-random", args)
    assert o.physics == "fast"
    fast = PHYSICS_PRESETS["fast"]
    assert common.task_kwargs("ball_in_cup", o) == {"physics": fast}
    cfg = learner_config(o, "ball_in_cup", learner="active")
    assert make_spec("ball_in_cup", cfg, o).task_kwargs == {"physics": fast}
    assert "--physics fast" in runner.equivalent_command(
        "active-vs-random", "ball_in_cup", o, "results", "small"
    )
    assert runner.config_of(o, "ball_in_cup")["physics"] == "fast"
    po = runner.resolve_options("csm-optima", args)
    hash(power_key(SimpleNamespace(name="ball_in_cup"), po))  # a cache key
    plain = dataclasses.replace(o, physics=None)
    assert "physics" not in common.task_kwargs("ball_in_cup", plain)
    assert "physics" not in runner.config_of(plain, "ball_in_cup")
    custom = dataclasses.replace(o, physics={"iterations": 2})
    assert common.task_kwargs("basketball", custom) == {"physics": {"iterations": 2}}
    with pytest.raises(ValueError, match="physics preset"):
        common.task_kwargs("ball_in_cup", dataclasses.replace(o, physics="slow"))


@pytest.mark.parametrize(
    "flags, calls",
    [([], [()]), (["--cache-dir", "xla"], [("xla",)]), (["--no-compile-cache"], [])],
)
def test_experiments_turn_the_compile_cache_on_unless_opted_out(
    flags, calls, tmp_path, monkeypatch
):
    from aicsm_jax import _cache

    seen = []
    monkeypatch.setattr(_cache, "enable_compilation_cache", lambda *a: seen.append(a))
    argv = ["csm-optima", *SMALL, "--dry-run", "--out", str(tmp_path / "r"), *flags]
    assert TE.main(argv) == 0
    assert seen == calls


MATH = {"dmp", "power", "gp", "csm", "learning_rate", "acquisition"}


@pytest.mark.parametrize(
    "name", sorted(p.stem for p in (ROOT / "scripts").glob("*.py"))
)
def test_scripts_use_the_package_not_its_math_modules(name):
    """Every script: the package's entry points, never its math modules."""
    import ast

    tree = ast.parse((ROOT / "scripts" / f"{name}.py").read_text())
    used = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split(".")
            if parts[0] == "aicsm_jax":
                used |= set(parts[1:2]) | {a.name for a in node.names}
        elif isinstance(node, ast.Import):
            used |= {a.name.split(".")[1] for a in node.names if "." in a.name}
    assert not used & MATH, used & MATH


def test_reward_forms_judges_cells_and_order_as_the_criteria_say():
    """K1 (>= 75 % of the seeds improve eq. (44) by >= 0.5 or succeed) and K2
    (at each string length every success above every failure) on curves whose
    verdicts are known."""
    rf = _load("reward_forms")
    taus = np.array([29.0, 30.0], np.float32)
    S = 4  # seeds; runs: start x tau x seed
    taus_b = np.tile(np.repeat(taus, S), 2)
    start_b = np.repeat(np.arange(2), 2 * S)
    B = len(taus_b)
    r = np.full((3, B), -10.0)
    ok = np.zeros((3, B), bool)
    # demo at 29: 3 of 4 seeds gain 0.6 -> passes; demo at 30: 2 of 4 -> fails.
    r[-1, :3] = -9.4
    r[-1, 4:6] = -9.4
    # tau0 policy at 29: all succeed at the end, and a success at 29 scores
    # below a failure (-10 < -9.4): one violated string length.
    ok[-1, 8:12] = True
    curves = SimpleNamespace(reward_lin=r, success=ok, distance=np.zeros((3, B)))
    out = rf.judge(curves, taus_b, start_b, taus)
    passes = {(c["start"], c["tau"]): c["passes"] for c in out["cells"]}
    assert passes == {
        ("demo", 29.0): True,
        ("demo", 30.0): False,
        ("tau0_policy", 29.0): True,
        ("tau0_policy", 30.0): False,
    }
    assert out["k1_cells_passing"] == 2 and not out["k1_holds"]
    assert out["k2_taus_compared"] == 1 and out["k2_taus_with_violation"] == 1
    assert out["k2"][0]["tau"] == 29.0


def test_record_reward_vectors_draws_the_gp_targets_with_their_provenance(tmp_path):
    RV = _load("record_reward_vectors")
    study = tmp_path / "study"
    study.mkdir()
    rng = np.random.default_rng(0)
    lin = rng.normal(size=(6, 9, 5))
    np.savez(
        study / "results.npz",
        reward_lin=lin,
        reward_exp=np.exp(lin),
        tau_values=np.linspace(29.0, 43.0, 5),
    )
    out = tmp_path / "v.npz"
    argv = [
        "--study",
        str(study),
        "--per-study",
        "4",
        "--seeds",
        "2-5",
        "--from-update",
        "3",
        "--rng",
        "7",
        "--out",
        str(out),
    ]
    assert RV.main(argv) == 0
    with np.load(out) as z:
        prov = json.loads(str(z["provenance_json"]))
        assert prov["column"] == "reward_lin" and len(prov["vectors"]) == 4
        cells = set()
        for i, v in enumerate(prov["vectors"]):
            s, u = v["seed_index"], v["update"]
            assert 2 <= s <= 5 and 3 <= u < 9
            np.testing.assert_array_equal(z[f"y{i}"], lin[s, u])
            np.testing.assert_array_equal(z[f"tau{i}"], np.linspace(29.0, 43.0, 5))
            cells.add((s, u))
        assert len(cells) == 4  # drawn without replacement
    with np.load(out) as z:
        first = {k: z[k] for k in z.files}
    assert RV.main(argv) == 0  # the same draw again
    with np.load(out) as z:
        assert set(z.files) == set(first)
        assert all(np.array_equal(z[k], first[k]) for k in z.files)
    with pytest.raises(SystemExit, match="seeds"):
        RV.main([*argv[:4], "--seeds", "2-6", *argv[6:]])


def test_ablation_reference_names_its_policy_search_and_sampler():
    from aicsm_jax.spec import StudySpec

    spec = StudySpec(task="toy").to_json()["learner"]  # policy_search omitted
    text = ablation.describe(spec)
    assert "PoWER best 3" in text and "c_d = -0.1" in text
    es = dict(spec, policy_search="sep_cma_es")
    assert ablation.describe(es).endswith(", sep_cma_es")


def test_experiments_that_assume_a_scalar_tau_refuse_a_vector_one_before_running(
    tmp_path, capsys
):
    out = tmp_path / "r"
    base = ["--task", "basketball2d", "--backend", "c", "--no-compile-cache"]
    with pytest.raises(SystemExit, match="csm-optima assumes a scalar task param"):
        TE.main(["csm-optima", *base, "--out", str(out)])
    with pytest.raises(SystemExit, match="on it run active-vs-random"):
        TE.main(["all", *base, "--out", str(out)])
    assert not out.exists()  # refused before anything was written
    assert TE.main(["active-vs-random", *base, "--dry-run", "--out", str(out)]) == 0
    assert "active-vs-random  basketball2d" in capsys.readouterr().out


@pytest.mark.parametrize(
    "platform, flag, said",
    [
        ("cpu", [], True),
        ("cpu", ["--backend", "c"], False),
        ("cpu", ["--backend", "mjx"], False),
        ("gpu", [], False),
    ],
)
def test_experiment_without_backend_on_a_cpu_says_mjx_is_slow(
    platform, flag, said, tmp_path, monkeypatch, capsys
):
    """The experiments keep MJX as their default (the committed runs' specs
    name it); on a machine without a GPU they say so in one line, and how to
    pick MuJoCo C."""
    monkeypatch.setattr(jax, "default_backend", lambda: platform)
    argv = ["csm-optima", "--task", "ball_in_cup", "--dry-run", *flag]
    assert TE.main([*argv, "--out", str(tmp_path / "plan")]) == 0
    err = capsys.readouterr().err
    assert ("pass --backend c" in err) == said
    assert len([x for x in err.splitlines() if "no GPU found" in x]) == int(said)


SCRIPTS = sorted(
    p.name for p in (ROOT / "scripts").glob("*.py") if p.name != "_deps.py"
)


@pytest.mark.parametrize("name", SCRIPTS)
def test_a_script_without_the_dependencies_fails_in_one_line(name):
    """A Python without the package's dependencies (here: without its
    site-packages, -S) gets one line saying what to do, not a traceback."""
    p = subprocess.run(
        [sys.executable, "-S", str(ROOT / "scripts" / name), "--help"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert p.returncode == 1, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {name} needs"), p.stderr
    assert "jax" in lines[0] and ".venv/bin/activate" in lines[0]


def test_the_scripts_dependency_check_names_every_dependency_of_the_package():
    import tomllib

    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import _deps
    finally:
        sys.path.pop(0)
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {re.split(r"[<>=!~\[ ]", d)[0] for d in deps["dependencies"]}
    assert set(_deps.REQUIRED) == names
    assert _deps.missing() == []  # this Python has them all


def test_experiments_write_into_a_folder_of_the_users_unless_told(tmp_path):
    """The default --out is the user's runs/ (ignored by git), never the
    committed results/, which is written only when named."""
    args = TE.build_parser().parse_args(["csm-optima", "--task", "toy"])
    assert args.out == "runs/experiments"
    assert "runs/" in (ROOT / ".gitignore").read_text().split()
    named = TE.build_parser().parse_args(["all", "--out", "results"])
    assert named.out == "results"


BOTH = ["--task", "ball_in_cup", "basketball", "--scale", "small"]


def test_all_says_which_experiments_a_task_is_skipped_for(tmp_path, capsys):
    """all runs five experiments on the first task only: the dry run (stdout,
    with the plan) and the run (stderr) name them, the task left out and why."""
    first_only = {"csm-optima", "random-optima", "dasilva", "reward-model", "ablation"}
    out = str(tmp_path / "plan")
    assert TE.main(["all", *BOTH, "--backend", "c", "--dry-run", "--out", out]) == 0
    printed = capsys.readouterr().out
    note = [x for x in printed.splitlines() if "skipped for basketball" in x]
    assert len(note) == 1 and all(n in note[0] for n in first_only)
    assert "--every-task" in note[0]
    planned = {
        x.split()[0] for x in printed.splitlines() if x.split()[1:2] == ["basketball"]
    }
    assert planned == {"learning-rate", "active-vs-random"}
    argv = ["all", *BOTH, "--backend", "c", "--dry-run", "--every-task", "--out", out]
    assert TE.main(argv) == 0
    printed = capsys.readouterr().out
    assert "skipped" not in printed
    planned = {
        x.split()[0] for x in printed.splitlines() if x.split()[1:2] == ["basketball"]
    }
    assert first_only < planned


def test_all_run_says_which_experiments_a_task_is_skipped_for(
    tmp_path, monkeypatch, capsys
):
    ran = []
    monkeypatch.setattr(runner.Driver, "run_shared_power", lambda self, t: None)
    monkeypatch.setattr(
        runner.Driver, "run_experiment", lambda self, n, t: ran.append((n, t))
    )
    assert TE.main(["all", *BOTH, "--backend", "c", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "skipped for basketball" in err
    assert {n for n, t in ran if t == "basketball"} == {
        "learning-rate",
        "active-vs-random",
    }


def test_dry_run_on_a_cpu_says_its_mjx_time_is_a_gpus(tmp_path, monkeypatch, capsys):
    """Without --backend c on a machine without a GPU, the total's MJX seconds
    come from a model of one GPU, and the dry run says so; with --backend c it
    plans with the CPU's model and says nothing of the kind."""
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    argv = ["csm-optima", "--task", "ball_in_cup", "--dry-run", "--out", str(tmp_path)]
    assert TE.main(argv) == 0
    assert "one H100 GPU" in capsys.readouterr().out
    assert TE.main([*argv, "--backend", "c"]) == 0
    assert "GPU" not in capsys.readouterr().out
