#!/usr/bin/env bash
# GPU call A: the ball-in-a-cup study (issues 4, 5, 6), then simulation throughput.
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"; export PYTHONUNBUFFERED=1
bash scripts/gpu_run.sh info
timeout "${STUDY_TIMEOUT:-400}" python3 scripts/thesis_experiments.py active-vs-random \
  --task ball_in_cup --scale full --seeds "${SEEDS:-256}" --updates "${UPDATES:-40}" \
  --chunk 10 --out results_gpu 2>&1 | grep -v -i "prefix\|warp" | tee -a "$OUT/log.txt"
tar czf "$OUT/results_a.tar.gz" results_gpu
BATCHES=${BATCHES:-4096,32768} bash scripts/gpu_run.sh sim
