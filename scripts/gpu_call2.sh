#!/usr/bin/env bash
# GPU call B: the basketball study (issues 4, 6), PoWER on tau0, the model bench.
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"; export PYTHONUNBUFFERED=1
bash scripts/gpu_run.sh info
timeout "${STUDY_TIMEOUT:-300}" python3 scripts/thesis_experiments.py active-vs-random \
  --task basketball --scale full --seeds "${SEEDS:-128}" --updates "${UPDATES:-30}" \
  --chunk 10 --out results_gpu 2>&1 | grep -v -i "prefix\|warp" | tee -a "$OUT/log.txt"
tar czf "$OUT/results_b.tar.gz" results_gpu
bash scripts/gpu_run.sh power model
