"""The benchmark script at its CI size: it runs and writes what it reports."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # compiles MJX and the learners: about 3 minutes on 2 cores
def test_bench_quick_writes_every_part(tmp_path):
    out = tmp_path / "bench.json"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "bench.py"),
            "--quick",
            "--out",
            str(out),
        ],
        check=True,
        timeout=600,
        cwd=tmp_path,
    )
    rep = json.loads(out.read_text())
    assert rep["device"]["backend"] == "cpu"
    row = rep["sim"][0]["rows"][0]
    assert row["mjx_steps_per_s"] > 0 and row["c_steps_per_s"] > 0 and row["finite"]
    # No timing is asserted here (speed is the benchmark's business, not a test's):
    # only that every part ran, reported finite figures, and agrees with sklearn.
    model = rep["model"]
    assert model["jax_s"] > 0 and model["sklearn_numpy_s"] > 0
    assert model["argmax_agreement"] >= 0.5
    prof = rep["profile"]
    for k in (
        "whole_update_s",
        "rollouts_s",
        "reward_gp_and_eisp_s",
        "csm_fit_predict_s",
    ):
        assert np.isfinite(prof[k]) and prof[k] > 0, k
    assert np.isfinite(prof["model_share"]) and prof["model_share"] > 0
    assert {r["learner"] for r in rep["study"]} == {"active", "random"}
    # The report's structure, as it was when the script computed these parts.
    assert set(model) == {
        "seeds",
        "jax_s",
        "jax_compile_s",
        "sklearn_numpy_s",
        "speedup",
        "argmax_agreement",
    }
    assert set(prof) == {
        "seeds",
        "backend",
        "delta",
        "block_s",
        "whole_update_s",
        "physics_calls_s",
        "rollouts_s",
        "reward_gp_and_eisp_per_block_s",
        "reward_gp_and_eisp_s",
        "csm_fit_predict_s",
        "other_s",
        "model_share",
        "gp_eisp_share",
        "notes",
    }
    assert set(prof["physics_calls_s"]) == {"rollouts", "evaluation", "fused"}
