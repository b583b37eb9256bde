"""Writes docs/results.md from the folders of scripts/thesis_experiments.py.

    python scripts/results_report.py [--results RUN [RUN ...]] [--docs docs]

Each RUN is one ``--out`` folder of scripts/thesis_experiments.py (by default
the committed runs that docs/results.md reports, in ``DEFAULT_RUNS``; the
tree is described in results/README.md). For every
``RUN/<experiment>/<task>/result.json``: the thesis's numbers
next to ours (with 95 % bootstrap intervals), one generated sentence per number
saying whether they agree, the thesis's qualitative claims with our evidence,
the device and the command that produced it, and its figures (copied to
``DOCS/figures/`` and linked relative to ``DOCS``). Experiments without a
result are listed as not run. The sentences are templates filled from the
numbers: edit the prose after the GPU run, not the numbers.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import math
import re
import sys
from pathlib import Path

try:
    import aicsm_jax  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicsm_jax.io import atomic_write, write_text

EXPERIMENTS = (
    ("csm-optima", "5.1.1", "CSM learned from PoWER optima: GPDMP vs RBF"),
    ("random-optima", "5.1.2", "CSM learned with a random task order"),
    ("dasilva", "5.1.3", "CSM learned with da Silva et al.'s spatio-temporal kernel"),
    ("learning-rate", "5.2", "Learning-rate model"),
    ("reward-model", "5.3", "Reward model"),
    ("active-vs-random", "5.4", "Active incremental learning vs random task order"),
    ("ablation", "5.4 / 6", "Ablation of the hand-made choices"),
)
# The committed runs docs/results.md reports, in its order: results of the first
# are labelled by task alone, those of the others with their seeds and folder.
DEFAULT_RUNS = (
    "results/5.1-5.3_ball_in_cup+basketball_seed0",
    "results/5.4_basketball2d_seed0",
    "results/5.4+ablation_ball_in_cup+basketball_seed3000",
    "results/5.4_ball_in_cup+basketball_seed4000_gpu",
)
# A run that repeats another on other seeds and another machine, by folder
# name: each of its tasks is set beside the other run's same task, number by
# number, with whether the two agree within their intervals.
REPLICATES = {
    "5.4_ball_in_cup+basketball_seed4000_gpu": (
        "5.4+ablation_ball_in_cup+basketball_seed3000"
    ),
}
CLOSE = 0.10  # relative gap below which a number counts as close to the thesis's


def _fmt(v, unit: str = "") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) >= 2):
        s = f"{v:g}"
    else:
        s = f"{v:.3g}"
    return f"{s} %" if unit == "%" else (f"{s} {unit}" if unit else s)


def _ci(ci, unit: str = "") -> str:
    if not ci:
        return ""
    lo, hi = ci
    if lo is None and hi is None:
        return "beyond the budget"
    return f"[{_fmt(lo)}, {_fmt(hi) if hi is not None else 'beyond the budget'}]" + (
        f" {unit}" if unit and unit != "%" else (" %" if unit == "%" else "")
    )


def _in_ci(v: float, ci, budget: int | None = None) -> bool:
    """Whether ``v`` lies in ``ci``; an end of None lies beyond the budget.

    An open upper end reaches to infinity; an interval whose both ends lie
    beyond the budget holds only numbers beyond it (never one, without a budget).
    """
    if not ci:
        return False
    lo, hi = ci
    if lo is None:
        return budget is not None and v > budget
    return lo <= v and (hi is None or v <= hi)


def verdict(row: dict, n_updates: int | None = None) -> str:
    """``consistent`` | ``close`` | ``differs`` | ``not reached`` |
    ``no thesis number``."""
    th, ours, ci = row.get("thesis"), row.get("ours"), row.get("ci")
    if th is None:
        return "no thesis number"
    if ours is None:
        return "not reached"
    if _in_ci(th, ci, n_updates):
        return "consistent"
    if th == 0:
        return "close" if abs(ours) <= 1e-9 else "differs"
    return "close" if abs(ours - th) / abs(th) <= CLOSE else "differs"


# Records write None where a number lies beyond the budget or the thesis gives
# none; the text says so in words.
_NONE_WORDS = (
    (re.compile(r"\(thesis None\)"), "(no thesis number)"),
    (re.compile(r"'None' is beyond the budget; "), ""),
    (re.compile(r"\[None, None\]"), "beyond the budget"),
    (re.compile(r"\[([^\[\],]+), None\]"), r"[\1, beyond the budget]"),
    (re.compile(r"median None updates"), "median beyond the budget"),
    (re.compile(r"\bNone\b"), "beyond the budget"),
)


def words(text: str) -> str:
    """``text`` of a record with its Python ``None`` said in words."""
    for pattern, repl in _NONE_WORDS:
        text = pattern.sub(repl, text)
    return text


_MEDIAN_ROW = re.compile(
    r"^active: median updates to success on every tau \((\d+) seeds\)$"
)


def km_rows(res: dict) -> list[dict]:
    """The comparison rows, a median of updates to success as the Kaplan-Meier
    median (and its interval) of the same seeds, as the claims and tests use.

    Records of 5.4 compare the plain median (the mean of the middle two for an
    even count); where the record has the Kaplan-Meier median it replaces it.
    """
    by_k = res.get("numbers", {}).get("by_seed_count", {})
    rows = []
    for row in res.get("comparisons", []):
        m = _MEDIAN_ROW.match(row["quantity"])
        km = by_k.get(m.group(1), {}).get("km_median", {}).get("active") if m else None
        rows.append({**row, "ours": km["median"], "ci": km["ci"]} if km else row)
    return rows


def summary(res: dict) -> str:
    """The record's summary; for 5.4, written from its numbers with the
    Kaplan-Meier medians and the log-rank test of its tables and claims."""
    n = res.get("numbers", {})
    by_k = n.get("by_seed_count")
    if res.get("experiment") != "active-vs-random" or not by_k:
        return words(res.get("summary", ""))
    k = max(by_k, key=int)
    big = by_k[k]
    km, at = big.get("km_median"), big.get("at_update")
    if not km or "logrank" not in big:
        return words(res.get("summary", ""))
    u = n.get("n_updates")

    def med(name: str) -> str:
        m = km[name]["median"]
        return (
            f"median {_fmt(m)} updates" if m is not None else "median beyond the budget"
        ) + f", {_fmt(big[name]['succeeded_pct'], '%')} of seeds"

    th_u = next(
        (
            r.get("thesis")
            for r in res.get("comparisons", [])
            if _MEDIAN_ROW.match(r["quantity"])
        ),
        None,
    )
    thesis = f"thesis {_fmt(th_u)}" if th_u is not None else "no thesis number"
    return (
        f"{k} seeds, {u} updates: active {med('active')} ({thesis}); random "
        f"{med('random')}; random at update {at}: "
        f"{_fmt(big['random_success_rate_pct'], '%')} of tau; log-rank p = "
        f"{big['logrank']['p']:.2g}"
    )


def sentence(row: dict, n_updates: int | None = None) -> str:
    """One honest sentence comparing our number with the thesis's."""
    q, th, ours, unit = row["quantity"], row.get("thesis"), row.get("ours"), row["unit"]
    ci = _ci(row.get("ci"), unit)
    ci_txt = f" (95 % CI {ci})" if ci else ""
    v = verdict(row, n_updates)
    if v == "no thesis number":
        return f"{q}: ours {_fmt(ours, unit)}{ci_txt}; the thesis gives no number here."
    if v == "not reached":
        budget = f" within the budget of {n_updates} updates" if n_updates else ""
        return (
            f"{q}: not reached in our runs{budget}; the thesis reports "
            f"{_fmt(th, unit)}."
        )
    if v == "consistent":
        return (
            f"{q}: ours {_fmt(ours, unit)}{ci_txt} is consistent with the thesis's "
            f"{_fmt(th, unit)}."
        )
    gap = ours - th
    rel = abs(gap) / abs(th) if th else math.inf
    direction = "higher" if gap > 0 else "lower"
    better = row.get("better", "neutral")
    judge = ""
    if better != "neutral":
        good = (gap > 0) == (better == "higher")
        judge = " (better than the thesis)" if good else " (worse than the thesis)"
    if v == "close":
        return (
            f"{q}: ours {_fmt(ours, unit)}{ci_txt} is within {100 * CLOSE:.0f} % of "
            f"the thesis's {_fmt(th, unit)}, although the interval excludes it."
        )
    return (
        f"{q}: ours {_fmt(ours, unit)}{ci_txt} is {100 * rel:.0f} % {direction} than "
        f"the thesis's {_fmt(th, unit)}{judge}; the thesis reports one run or a few, "
        "on its own simulator and demonstration, so the gap is ours to explain."
    )


def diverged_text(res: dict) -> str:
    """The studies' diverged rollouts (result.json's ``divergence``) in words."""
    div = res.get("divergence")
    if not div:
        return (
            "not recorded (the run predates the count, or ran no study)"
            if "studies" in res or div is None
            else "none counted"
        )
    parts = []
    for name, d in div.items():
        if d.get("diverged") is None:
            parts.append(f"{name}: not recorded")
            continue
        where = (
            f"; first at update {d['first_update']}, at tau "
            + ", ".join(f"{t}" for t in d["taus"][:6])
            + f"; at most {_fmt(100 * d['max_update_share'], '%')} of one "
            "update's rollouts"
            if d["diverged"]
            else ""
        )
        parts.append(
            f"{name}: {d['diverged']:,} of {d['rollouts']:,} (PoWER "
            f"{d['diverged_power']:,}, evaluation {d['diverged_eval']:,}{where})"
        )
    return "; ".join(parts)


def fresh_out(res: dict) -> str:
    """The record's single equivalent command, writing to ``runs/<run folder>``
    (ignored by git) instead of the folder it wrote, so that it recomputes
    rather than finding the committed run and reusing it."""
    cmd = res["equivalent_command"]
    run = Path(res["_dir"]).parent.parent.name
    return re.sub(r"--out \S+", lambda _: f"--out runs/{run}", cmd)


def _device(res: dict) -> str:
    d = res.get("device", {})
    kinds = d.get("devices") or []
    kind = kinds[0] if kinds else "unknown"
    n = d.get("n_devices", len(kinds))
    return f"{d.get('backend', '?')}: {kind} x{n}"


def load_results(results_dirs) -> dict[str, list[dict]]:
    """Every finished result, by experiment (folders in the order given, tasks
    in name order). Accepts one folder or a list of them."""
    if isinstance(results_dirs, (str, Path)):
        results_dirs = [results_dirs]
    roots: list[Path] = []
    for d in results_dirs:  # a folder given twice counts once
        if Path(d).resolve() not in [r.resolve() for r in roots]:
            roots.append(Path(d))
    # Folder tags for labels and figure names: the base name, or the whole
    # path where two folders share a base name.
    names = [r.name for r in roots]
    tags = [
        r.name if names.count(r.name) == 1 else str(r).strip("/").replace("/", "_")
        for r in roots
    ]
    out: dict[str, list[dict]] = {}
    for i, root in enumerate(roots):
        for path in sorted(root.glob("*/*/result.json")):
            try:
                res = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as e:
                raise SystemExit(f"error: {path} is unreadable: {e}") from None
            res["_dir"] = str(path.parent)
            res["_root"] = tags[i]
            res["_root_index"] = i
            out.setdefault(res["experiment"], []).append(res)
    return out


def _label(res: dict) -> str:
    """The task, and for a result from a second or later folder, its seeds and
    folder."""
    if not res.get("_root_index"):
        return res["task"]
    seeds = res.get("config", {}).get("seeds")
    return f"{res['task']}, {seeds} seeds ({res['_root']})"


def _p(test: dict | None) -> str:
    return "-" if not test or test.get("p") is None else f"{test['p']:.2g}"


def variants_table(res: dict) -> list[str]:
    """An ablation's variants, one row each: how many seeds succeed on every
    task parameter and when, the final skill performance, and the tests
    against the reference and (for an evolution strategy) against PoWER."""
    rows = res.get("numbers", {}).get("variants")
    if not rows:
        return []
    lines = [
        (
            "| Variant | Seeds at full success | Median updates (95 % CI) | Final SP "
            "(95 % CI) | Final success | p vs default (updates; SP) | "
            "p vs PoWER (updates; SP) |"
        ),
        "|---|---|---|---|---|---|---|",
    ]
    for v, r in rows.items():
        u = r["updates_to_success"]
        med = _fmt(u["median"]) if u["median"] is not None else "beyond the budget"
        ci = _ci(u["median_ci"])
        if u["median"] is None and ci == "beyond the budget":
            ci = ""  # said once
        vp = r.get("vs_power")
        lines.append(
            f"| {'default' if v == 'baseline' else v} | "
            f"{_fmt(u['succeeded_pct'], '%')} | "
            f"{med} {ci} | {r['final_sp_mean']:.3f} "
            f"{_ci(r['final_sp_ci'])} | {_fmt(r['final_success_pct'], '%')} | "
            f"{_p(r.get('logrank_vs_baseline', r.get('mann_whitney_vs_baseline')))}; "
            f"{_p(r.get('permutation_final_sp_vs_baseline'))} | "
            + (
                f"{_p(vp.get('logrank', vp['mann_whitney']))}; "
                f"{_p(vp['permutation_final_sp'])} "
                f"(vs {'default' if vp['variant'] == 'baseline' else vp['variant']})"
                if vp
                else "-"
            )
            + " |"
        )
    return lines + [
        "",
        (
            "A seed that never succeeds within the budget is censored there; as "
            "every seed is censored at the same update, the median is the "
            "Kaplan-Meier median (its interval a bootstrap one). p values: "
            + (
                "Mann-Whitney on updates to success (a record made before the "
                "log-rank test was added)"
                if any(
                    "logrank_vs_baseline" not in r
                    for v, r in rows.items()
                    if v != "baseline"
                )
                else "log-rank on updates to success"
            )
            + ", permutation test on the final skill performance."
        ),
        "",
    ]


def _histories(res: dict) -> dict[str, dict]:
    """The histories of a 5.4 record's two studies, read from its folder."""
    from aicsm_jax import load_results

    return {k: load_results(Path(res["_dir"]) / k) for k in ("active", "random")}


def _mean_ci(x) -> tuple[float, list[float]]:
    """The mean of per-seed numbers x (n,) and its 95 % bootstrap interval."""
    import numpy as np

    from aicsm_jax.experiments import stats

    x = np.asarray(x, float)
    return float(x.mean()), list(stats.bootstrap_ci(x, np.mean))


def replication_numbers(res: dict, at: int) -> dict:
    """5.4's numbers of one record, each ``(value, 95 % interval)``, from its
    histories: Kaplan-Meier medians of updates to success, and means over seeds
    (bootstrap intervals) of success and skill performance; ``at`` is the
    update at which the success rates over tau are read."""
    import numpy as np

    from aicsm_jax.analysis import km_median, updates_to_success

    U = int(res["numbers"]["n_updates"])
    h = _histories(res)
    out = {}
    for k in ("active", "random"):
        sr, sp = np.asarray(h[k]["success_rate"]), np.asarray(h[k]["sp_exp"])
        first = updates_to_success(sr)
        km = km_median(first, U)
        out[f"{k}: Kaplan-Meier median updates to success on every tau"] = (
            km["median"],
            km["ci"],
            "updates",
        )
        out[f"{k}: seeds at full success within {U} updates"] = (
            *_mean_ci(100.0 * np.isfinite(first)),
            "%",
        )
        out[f"{k}: success rate over tau at update {at}"] = (
            *_mean_ci(100.0 * sr[:, at - 1]),
            "%",
        )
        out[f"{k}: seeds at full success at update {U}"] = (
            *_mean_ci(100.0 * (sr[:, -1] >= 1.0 - 1e-6)),
            "%",
        )
        out[f"{k}: skill performance at update {U}"] = (*_mean_ci(sp[:, -1]), "")
    return out


def agreement(a, ci_a, b, ci_b, budget: int) -> str:
    """``agree`` (each number in the other's interval) | ``intervals overlap``
    | ``differ`` (disjoint intervals). None is a number beyond the budget."""

    def num(v, hi=False):
        return (math.inf if hi else budget + 1.0) if v is None else float(v)

    (la, ha), (lb, hb) = ci_a, ci_b
    va, vb = num(a), num(b)
    la, lb = num(la), num(lb)
    ha, hb = num(ha, hi=True), num(hb, hi=True)
    if la <= vb <= ha and lb <= va <= hb:
        return "agree"
    return "intervals overlap" if la <= hb and lb <= ha else "differ"


def _seeds(res: dict) -> str:
    s = res.get("seeds", {})
    b, n = s.get("base_seed"), s.get("n_seeds")
    return f"seeds {b}-{b + n - 1}" if b is not None and n else "seeds ?"


def _physics(res: dict) -> str:
    cfg = res.get("config", {})
    if cfg.get("backend") == "c":
        return "MuJoCo C"
    if cfg.get("backend") == "mjx":
        impl = cfg.get("impl") or cfg.get("task_kwargs", {}).get("impl") or "jax"
        return {"jax": "MJX-JAX", "warp": "MJX-Warp"}.get(impl, f"MJX ({impl})")
    return str(cfg.get("backend"))


def _with_ci(v, ci, unit: str) -> str:
    """A number and its interval, the unit said once."""
    if v is None and ci and ci[0] is None:
        return "beyond the budget"
    num = "beyond the budget" if v is None else _fmt(v)
    inner = _ci(ci)
    end = {"": "", "%": " %"}.get(unit, f" {unit}")
    return f"{num} {inner}{end}" if inner else f"{num}{end}"


def replication_block(res: dict, ref: dict) -> list[str]:
    """A 5.4 record beside the record it repeats: one row per number, and the
    tests' and claims' verdicts in both."""
    U = int(ref["numbers"]["n_updates"])
    big_ref = ref["numbers"]["by_seed_count"][
        str(max(map(int, ref["numbers"]["by_seed_count"])))
    ]
    big_new = res["numbers"]["by_seed_count"][
        str(max(map(int, res["numbers"]["by_seed_count"])))
    ]
    at = int(big_ref["at_update"])
    a, b = replication_numbers(ref, at), replication_numbers(res, at)
    col_ref, col_new = (
        f"{_physics(r)}, {_device(r)}, jax {r['versions'].get('jax')}, {_seeds(r)}"
        for r in (ref, res)
    )
    n_ref, n_new = (r["seeds"]["n_seeds"] for r in (ref, res))
    lines = [
        (
            f"### {res['task']}: {n_new} seeds ({res['_root']}) beside {n_ref} "
            f"seeds ({ref['_root']})"
        ),
        "",
        (
            f"The same experiment on other seeds, with other physics, on another "
            f"machine: `{ref['_root']}` ({col_ref}) and `{res['_root']}` "
            f"({col_new}). Each number is computed from the two runs' histories "
            "by the project's analysis: Kaplan-Meier medians with their 95 % "
            "intervals (Brookmeyer-Crowley), and means over seeds with 95 % "
            "percentile-bootstrap intervals; the success rates over tau are read "
            f"at update {at}, the first run's active median. *agree*: each run's "
            "number lies in the other's interval; *intervals overlap*: the "
            "intervals overlap but a number lies outside the other's interval; "
            "*differ*: the intervals are disjoint."
        ),
        "",
        f"| Quantity | {ref['_root']} | {res['_root']} | Within the intervals |",
        "|---|---|---|---|",
    ]
    verdicts = []
    for q, (va, ca, unit) in a.items():
        vb, cb, _ = b[q]
        v = agreement(va, ca, vb, cb, U)
        verdicts.append(v)
        lines.append(
            f"| {q} | {_with_ci(va, ca, unit)} | {_with_ci(vb, cb, unit)} | {v} |"
        )
    lines.append("")
    same = []
    for name, key in (
        ("log-rank", "logrank"),
        ("Mann-Whitney", "mann_whitney_updates"),
    ):
        pa, pb = big_ref[key]["p"], big_new[key]["p"]
        same.append((pa < 0.01) == (pb < 0.01))
        lines.append(
            f"- {name} test of active against random on updates to success: "
            f"p = {pa:.2g} and {pb:.2g}: "
            + (
                "both below 0.01."
                if pa < 0.01 and pb < 0.01
                else "not both below 0.01."
            )
        )
    holds = {True: "supported", False: "not supported", None: "undecided"}
    for ca, cb in zip(ref.get("claims", []), res.get("claims", []), strict=False):
        same.append(ca["holds"] == cb["holds"])
        lines.append(
            f"- Thesis: *{ca['claim']}*: {holds[ca['holds']]} and "
            f"{holds[cb['holds']]}"
            + (
                ", the same verdict."
                if ca["holds"] == cb["holds"]
                else ": they differ."
            )
        )
    n_agree = verdicts.count("agree")
    lines += [
        "",
        (
            f"In all: {n_agree} of {len(verdicts)} numbers agree within their "
            f"intervals ({verdicts.count('intervals overlap')} overlap only, "
            f"{verdicts.count('differ')} differ); {sum(same)} of {len(same)} tests "
            "and claims get the same verdict."
        ),
        "",
    ]
    return lines


def build_report(results: dict[str, list[dict]], docs: Path, results_dir) -> str:
    """Returns the Markdown text; copies the figures into ``docs/figures``."""
    if isinstance(results_dir, (list, tuple)):
        roots = " ".join(str(d) for d in results_dir)
        results_dir = results_dir[0]
    else:
        roots = str(results_dir)
    fig_dir = docs / "figures"
    lines = [
        "# Results: the thesis's chapter 5, regenerated",
        "",
        (
            f"Generated by `python scripts/results_report.py --results {roots}` "
            "from the folders `scripts/thesis_experiments.py` wrote. Each section "
            "gives the command and device that produced it, the thesis's numbers next "
            "to ours (95 % bootstrap intervals over seeds), a generated sentence per "
            "number, the thesis's qualitative claims with our evidence, and the "
            "figures. The thesis reports one run per setting (5 for Section 5.4); we "
            "report many seeds, so an interval that excludes the thesis's number means "
            "our setup differs from it, not that either run is wrong."
        ),
        "",
        "## Summary",
        "",
        "| Section | Experiment | Task | Quantity | Thesis | Ours | Verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for exp, sec, _title in EXPERIMENTS:
        for res in results.get(exp, []):
            n_upd = res.get("numbers", {}).get("n_updates")
            for row in km_rows(res):
                if row.get("thesis") is None:
                    continue
                lines.append(
                    f"| {sec} | {exp} | {_label(res)} | {row['quantity']} | "
                    f"{_fmt(row['thesis'], row['unit'])} | "
                    f"{_fmt(row['ours'], row['unit'])} "
                    f"| {verdict(row, n_upd)} |"
                )
            for c in res.get("claims", []):
                holds = {True: "supported", False: "not supported", None: "undecided"}
                lines.append(
                    f"| {sec} | {exp} | {_label(res)} | claim: {c['claim']} | stated | "
                    f"- | {holds[c['holds']]} |"
                )
    lines.append("")
    for exp, sec, title in EXPERIMENTS:
        lines += [f"## {sec} {title} (`{exp}`)", ""]
        runs = results.get(exp, [])
        if not runs:
            lines += [
                (
                    f"Not run yet: `python scripts/thesis_experiments.py {exp} --out "
                    f"{results_dir}`."
                ),
                "",
            ]
            continue
        for res in runs:
            task = res["task"]
            n_upd = res.get("numbers", {}).get("n_updates")
            # A --reanalyse record: its studies ran in the first earlier run.
            made = (res.get("earlier_runs") or [res])[0]
            again = (
                f" (analysed again on {_device(res)}: `{res['command']}`)"
                if made is not res
                else ""
            )
            lines += [
                f"### {_label(res)}",
                "",
                (
                    f"- Device: {_device(made)}; wall time "
                    f"{res.get('wall_time_s', 0):.0f} s; "
                    f"{res.get('rollouts', 0):,} rollouts of "
                    f"{res.get('physics_steps_per_rollout', 0):,} physics steps."
                ),
                (
                    f"- Ran as: `{made['command']}`{again}; its folder is now "
                    f"`{Path(res['_dir']).parent.parent}`."
                ),
                f"- To recompute it (into a fresh folder): `{fresh_out(res)}`",
                (
                    f"- Versions: jax {made['versions'].get('jax')}, mujoco "
                    f"{made['versions'].get('mujoco')}, mujoco-mjx "
                    f"{made['versions'].get('mujoco_mjx')}, aicsm_jax "
                    f"{made['versions'].get('aicsm_jax')}."
                ),
                f"- Summary: {summary(res)}",
                f"- Diverged rollouts: {diverged_text(res)}",
                "",
            ]
            if task == "toy":
                lines += [
                    (
                        "The toy task is an analytic stand-in with the same interface: "
                        "these numbers check the pipeline and are not comparable with "
                        "the thesis's."
                    ),
                    "",
                ]
            lines += variants_table(res)
            rows = km_rows(res)
            if rows:
                lines += [
                    "| Quantity | Thesis | Ours | 95 % CI | Verdict |",
                    "|---|---|---|---|---|",
                ]
                for row in rows:
                    lines.append(
                        f"| {row['quantity']} | {_fmt(row['thesis'], row['unit'])} | "
                        f"{_fmt(row['ours'], row['unit'])} | "
                        f"{_ci(row.get('ci'), row['unit']) or '-'} | "
                        f"{verdict(row, n_upd)} |"
                    )
                lines.append("")
                for row in rows:
                    lines.append(f"- {sentence(row, n_upd)}")
                lines.append("")
            for c in res.get("claims", []):
                mark = {True: "Supported", False: "Not supported", None: "Undecided"}[
                    c["holds"]
                ]
                lines.append(
                    f"- Thesis: *{c['claim']}*. {mark} by our numbers: "
                    f"{words(c['evidence'])}."
                )
            if res.get("claims"):
                lines.append("")
            for fig, name in res.get("figures", {}).items():
                src = Path(res["_dir"]) / name
                tag = f"{res['_root']}_" if res.get("_root_index") else ""
                dst_name = f"{exp}_{task}_{tag}{name}"
                if src.is_file():
                    fig_dir.mkdir(parents=True, exist_ok=True)
                    data = src.read_bytes()
                    atomic_write(fig_dir / dst_name, lambda f, d=data: f.write(d))
                    lines += [f"![{fig} ({task})](figures/{dst_name})", ""]
                else:
                    lines += [f"{fig}: figure file {src} is missing.", ""]
            ref = next(
                (
                    r
                    for r in runs
                    if r["_root"] == REPLICATES.get(res["_root"]) and r["task"] == task
                ),
                None,
            )
            if ref is not None:
                lines += replication_block(res, ref)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--results",
        nargs="+",
        default=list(DEFAULT_RUNS),
        help="thesis_experiments.py --out folders (default: the committed runs); "
        "results of the second and later ones are labelled with their folder",
    )
    p.add_argument("--docs", default="docs", help="folder of results.md and figures/")
    args = p.parse_args(argv)
    dirs, docs = [Path(d) for d in args.results], Path(args.docs)
    for d in dirs:
        if not d.is_dir():
            raise SystemExit(f"error: no results folder {d}")
    results = load_results(dirs)
    text = build_report(results, docs, dirs if len(dirs) > 1 else dirs[0])
    # A hand-written note before the summary (what the runs predate), if any.
    preface = docs / "results_preface.md"
    if preface.is_file() and "\n## Summary" in text:
        head, tail = text.split("\n## Summary", 1)
        text = head + "\n" + preface.read_text().strip() + "\n\n## Summary" + tail
    # Hand-written reading of the numbers, kept across regenerations.
    notes = docs / "results_discussion.md"
    if notes.is_file():
        text = text.rstrip("\n") + "\n\n" + notes.read_text()
    write_text(docs / "results.md", text)
    n = sum(len(v) for v in results.values())
    print(f"wrote {docs / 'results.md'} ({n} results)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
