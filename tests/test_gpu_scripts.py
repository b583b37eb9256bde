"""The GPU measurement scripts, at CPU sizes: what they write, not how fast.

scripts/latency.py, scripts/learning_check.py and scripts/scene_capacity.py run
their measurements on a GPU machine; here each runs at a tiny size on the CPU
(MuJoCo C, the toy task) and the test reads back what it wrote.
"""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_latency_writes_rows_per_configuration(tmp_path):
    """One subprocess per configuration; every row has the latency columns."""
    out = tmp_path / "lat"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "latency.py"),
            "--out",
            str(out),
            "--configs",
            "c",
            "--batches",
            "2,3",
            "--horizon",
            "0.05",
            "--quick",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env={**__import__("os").environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.returncode == 0, r.stderr[-2000:]
    merged = json.loads((out / "latency.json").read_text())["configs"]
    c = merged["c"]
    assert c["status"] == "ok" and [row["worlds"] for row in c["rows"]] == [2, 3]
    n = c["physics_steps_per_rollout"]
    assert n == 25  # 0.05 s of 2 ms steps
    for row in c["rows"]:
        assert row["ms_per_batched_step"] == pytest.approx(1e3 * row["median_s"] / n)
        assert row["ns_per_world_step"] == pytest.approx(
            1e9 * row["median_s"] / (n * row["worlds"])
        )
        assert row["finite_worlds"] == row["worlds"]
    assert c["device"]["backend"] == "cpu" and c["versions"]["mujoco"]


def test_latency_refuses_bad_flags(capsys):
    lat = _script("latency")
    for argv in (["--configs", "nosuch"], ["--batches", "0"], ["--batches", "x"]):
        with pytest.raises(SystemExit):
            lat.main(["--out", "unused", *argv])
        assert "error" in capsys.readouterr().err


def test_learning_check_criterion_and_its_refusals(tmp_path):
    """Within 1.96 SE at every update: a study against itself holds; shifted
    far enough it fails, at the updates it is shifted; studies of different
    learners or seeds are refused (made-up histories: the criterion is tested,
    not a study)."""
    lc = _script("learning_check")
    rng = np.random.default_rng(0)
    a = rng.normal(0.5, 0.1, size=(32, 40))
    ratio, ok = lc.within(a, a.copy())
    assert ok.all() and np.all(ratio == 0)
    b = a.copy()
    b[:, 30:] += 0.2  # about 5 standard errors of the difference
    ratio, ok = lc.within(a, b)
    assert ok[:30].all() and not ok[30:].any()

    def study(learner=None, keys=None, shift=0.0):
        spec = {
            "learner": learner or {"learner": "active", "c_d": -0.1},
            "task_kwargs": {},
        }
        meta = {"spec": spec, "seeds": {"keys": keys or [[0, i] for i in range(32)]}}
        return {"meta": meta, "sp_exp": a + shift, "success_rate": a * 0 + 0.5}

    res = lc.compare_results(study(), study())
    assert res["holds"] and res["sp_exp"]["max_ratio"] == 0 and res["updates"] == 40
    res = lc.compare_results(study(), study(shift=0.2))
    assert not res["holds"] and res["sp_exp"]["failing_updates"] == list(range(1, 41))
    with pytest.raises(SystemExit, match="learner settings differ in \\['c_d'\\]"):
        lc.compare_results(study(), study({"learner": "active", "c_d": -0.01}))
    with pytest.raises(SystemExit, match="different keys"):
        lc.compare_results(study(), study(keys=[[1, i] for i in range(32)]))


def test_scene_capacity_counts_contacts(tmp_path):
    cap = _script("scene_capacity")
    out = tmp_path / "cap.json"
    cap.main(["--tasks", "basketball", "--policies", "1", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    # The ball rests on its holder from the start: a contact in every world.
    assert row["policies"] == 2 and row["max_ncon"] >= 1 and row["max_nefc"] >= 4
    assert row["worlds_with_contact"] == 2
