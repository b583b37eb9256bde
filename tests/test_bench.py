"""The benchmark script at its CI size: it runs and writes what it reports."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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
    assert rep["model"]["speedup"] > 1  # jitted vmapped GP+EISP beats sklearn + loop
    assert 0 < rep["profile"]["model_share"] < 1
    assert {r["learner"] for r in rep["study"]} == {"active", "random"}
