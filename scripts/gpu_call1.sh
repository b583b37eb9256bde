#!/usr/bin/env bash
# GPU call 1: the ball-in-a-cup study (issue 4/6), PoWER on tau0, model and sim benches.
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"; export PYTHONUNBUFFERED=1
bash scripts/gpu_run.sh info
python3 scripts/thesis_experiments.py active-vs-random --task ball_in_cup --scale full \
  --seeds "${SEEDS:-256}" --out results 2>&1 | grep -v -i "prefix\|warp" | tee -a "$OUT/log.txt"
tar czf "$OUT/results_call1.tar.gz" results
bash scripts/gpu_run.sh power model
BATCHES=1024,8192,32768 bash scripts/gpu_run.sh sim
