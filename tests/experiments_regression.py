"""The regression records of the thesis experiments and how a run is compared
with them: every experiment gives the numbers it gave before the move into
``aicsm_jax/experiments/`` (toy task, ``--scale small``, seed 0). The check
itself is ``test_scripts.test_experiment_numbers_unchanged``, on the run of
every experiment that test file's other checks read too (one run, not two).

The records in ``tests/data/experiments_regression/`` were written by this file
(``python tests/experiments_regression.py``) from the code as it was
before the move, and written again when the reward GP's defaults changed
(normalised targets, 8 restarts): against the records made before the move,
the da Silva learner's choices changed, every other history moved by at most
1.2e-7 (one float32 ulp). The active-vs-random record was written again when
5.4 gained its censored statistics (Kaplan-Meier, log-rank) and a claim; every
value of the record before it was unchanged. When the importance sampler's
default went from the best 10 to the best 3, the runs here pinned the old one
(``--n-best 4``, the small preset's min(rollouts, 10)) and the records were
written again: every value was unchanged, and four experiments' configs gained
the ``n_best`` they now record. When the reward GP's fit changed (16
restarts from lengthscale 0.3 and noise 0.1, step 0.2; da Silva's GP takes the
restart count), the records of dasilva and reward-model were written again
(da Silva's choices and the reward-model's GP numbers changed); in the other
records only ``gp_restarts`` in the config changed (8 to 16, edited by hand),
every number came out the same. When 5.4's "earlier at every update" claim
came to say how it is judged and where the curves cross, and the ablation
gained a log-rank test, those strings and keys were patched into the records
from a new run; every other value of that run equalled the records. The fitted
numbers are compared at the tolerances ``CROSS_CPU_RTOL`` gives, measured
between two x86-64 CPUs. The computed numbers (rewards, success rates, updates,
fitted
parameters, rollout counts) must agree to float tolerance; the statistics that
moved to ``scipy.stats`` are compared as ``_tolerance`` says: the bootstrap
intervals and the Mann-Whitney p-values came out the same (scipy resamples with
the same generator and uses the same normal approximation); the permutation
p-values were a Monte Carlo estimate of 5000 permutations and are now the exact
test where the samples have fewer splits than that, so they may move by the
Monte Carlo error (3 standard errors at p = 0.5: 0.02).
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path

from aicsm_jax.study import load_results

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "experiments_regression"
# PoWER's importance sampler as it was when the records were made: the best
# min(rollouts, 10) = 4 of the small preset's rollouts (the default is now 3).
SMALL = ["--task", "toy", "--scale", "small", "--n-best", "4"]
# Fields of result.json that differ from run to run or machine to machine.
VOLATILE = {
    "command",
    "equivalent_command",
    "versions",
    "device",
    "wall_time_s",
    "earlier_runs",
    "figures",
}
HISTORY_KEYS = ("sp_exp", "sp_lin", "success_rate", "task", "rollouts")
EXPERIMENTS = (
    "csm-optima",
    "learning-rate",
    "random-optima",
    "dasilva",
    "active-vs-random",
    "reward-model",
    "ablation",
)


def _driver():
    spec = importlib.util.spec_from_file_location(
        "thesis_experiments_reg", ROOT / "scripts" / "thesis_experiments.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["thesis_experiments_reg"] = mod
    spec.loader.exec_module(mod)
    return mod


def _strip(x, out: str):
    """The record without run-specific fields; output paths relative to OUT."""
    if isinstance(x, dict):
        return {k: _strip(v, out) for k, v in x.items() if k not in VOLATILE}
    if isinstance(x, list):
        return [_strip(v, out) for v in x]
    if isinstance(x, str):
        return x.replace(out, "OUT")
    return x


def run_all(out: Path, te=None) -> dict[str, dict]:
    """Every experiment at ``SMALL`` into ``out`` (by ``te``, the loaded
    thesis_experiments script, else one loaded here); their records."""
    te = te or _driver()
    for exp in EXPERIMENTS:
        assert te.main([exp, *SMALL, "--out", str(out)]) == 0
    recs = {}
    for exp in EXPERIMENTS:
        res = json.loads((out / exp / "toy" / "result.json").read_text())
        # Recorded since the records were made (not in them): the toy task
        # never diverges, so every study's count is 0.
        div = res.pop("divergence", {})
        want = set(res.get("studies", {})) or {"power_runs"}  # a study or PoWER's
        assert set(div) == want, (exp, sorted(div))
        for name, d in div.items():
            assert d["diverged"] == 0 and d["rollouts"] > 0, (exp, name, d)
        rec = _strip(res, str(out))
        # The studies' histories too: the learners' own numbers per seed.
        rec["histories"] = {}
        for name, folder in sorted(res.get("studies", {}).items()):
            h = load_results(folder)
            rec["histories"][name] = {k: h[k].tolist() for k in HISTORY_KEYS}
        recs[exp] = rec
    return recs


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        for exp, rec in run_all(Path(tmp)).items():
            (DATA / f"{exp}.json").write_text(json.dumps(rec, indent=1) + "\n")
            print("wrote", DATA / f"{exp}.json")


def compare(new, old, path: str, errors: list[str]) -> None:
    """Appends to ``errors`` where ``new`` differs from the record ``old``."""
    if isinstance(old, dict):
        if not isinstance(new, dict) or set(new) != set(old):
            errors.append(f"{path}: keys {sorted(new)} != {sorted(old)}")
            return
        for k in old:
            compare(new[k], old[k], f"{path}.{k}", errors)
    elif isinstance(old, list):
        if not isinstance(new, list) or len(new) != len(old):
            errors.append(f"{path}: {new!r} != {old!r}")
            return
        for i, (a, b) in enumerate(zip(new, old, strict=True)):
            compare(a, b, f"{path}[{i}]", errors)
    elif isinstance(old, float) or isinstance(new, float):
        ok = (
            isinstance(new, (int, float))
            and isinstance(old, (int, float))
            and math.isclose(new, old, rel_tol=_rtol(path), abs_tol=_tolerance(path))
        )
        if not ok:
            errors.append(f"{path}: {new!r} != {old!r}")
    elif isinstance(old, str) and isinstance(new, str):
        if _mask(new) != _mask(old):
            errors.append(f"{path}: {new!r} != {old!r}")
    elif new != old:
        errors.append(f"{path}: {new!r} != {old!r}")


PERMUTATION_P = 0.02  # Monte Carlo (5000) -> exact: 3 standard errors at p = 0.5


def _tolerance(path: str) -> float:
    if "permutation" in path and path.endswith(".p"):
        return PERMUTATION_P
    return ATOL


# Fitted quantities of reward-model: the learning-rate fit and the reward GP are
# iterative optimisations on the history's rewards. When the learner's physics
# calls were fused (the same rewards, rounded differently at about 1e-7), their
# results moved by up to 1.2e-4 relative (measured; every reward, success rate,
# task and rollout count still agrees to RTOL), so they are compared at 1e-3.
FITTED = ("gp_mean", "gp_std", "delta_r", "eisp", "learner_eisp", "lr_params")
FIT_RTOL = 1e-3


# Across x86-64 CPUs (the records' machine and another, measured for the code
# that wrote the records too): the iterative fits move by up to 8.6e-4
# relative (learning-rate's fit_* and translation_*), the reward-model's GP,
# EISP and Delta R by up to 3.3e-3, its learning-rate parameters by up to
# 4.7e-2 (a three-parameter fit to a handful of rewards, ill-conditioned), and
# da Silva's histories, which sit downstream of its GP fits, by up to 4e-4.
# Every other number agreed to RTOL on both machines.
CROSS_CPU_RTOL = {
    "learning-rate.numbers.fit_": 3e-3,
    "learning-rate.numbers.translation_": 3e-3,
    "reward-model.numbers.lr_params": 0.15,
    "reward-model.numbers.rmse_eq38": 1e-3,  # 6e-5: from the fits above
    "reward-model.numbers.gain_predicted": 1e-3,  # 3e-5: likewise
    "dasilva.": 2e-3,
}
CROSS_CPU_FIT_RTOL = 1e-2  # reward-model's FITTED


def _rtol(path: str) -> float:
    head = path.split("[")[0]
    for prefix, rtol in CROSS_CPU_RTOL.items():
        if head.startswith(prefix):
            return rtol
    if head.startswith("reward-model.numbers.") and head.rsplit(".", 1)[1] in FITTED:
        return CROSS_CPU_FIT_RTOL
    return RTOL


def _mask(text: str) -> str:
    """Text with the printed permutation p-values masked (see the docstring)."""
    return re.sub(r"permutation p = [0-9.e+-]+", "permutation p = *", text)


# Computed numbers agree to float32 round-off.
RTOL, ATOL = 1e-5, 1e-6
