#!/usr/bin/env bash
# Runs named steps of the GPU measurements; logs and results go to $OUT (or ./gpu_out).
#   bash scripts/gpu_run.sh sim model profile power studies_bic ...
# Each step appends to $OUT/log.txt; study folders are packed into $OUT/runs.tar.gz.
set -uo pipefail
OUT=${OUT:-gpu_out}
mkdir -p "$OUT" runs
export PYTHONUNBUFFERED=1
PY=${PY:-python3}
log() { echo "=== $* ($(date -u +%H:%M:%S))" | tee -a "$OUT/log.txt"; }
run() { "$@" 2>&1 | grep -v -i "prefix\|warp" | tee -a "$OUT/log.txt"; }
SEEDS=${SEEDS:-256}
for step in "$@"; do
  log "$step"
  case "$step" in
    info) run nvidia-smi -L; run $PY -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" ;;
    parity) run $PY -m pytest -q -p no:cacheprovider tests/test_mjx_parity.py ;;
    sim) run $PY scripts/bench.py --parts sim --tasks "${SIM_TASKS:-ball_in_cup}" --batches "${BATCHES:-1024,4096,16384,32768}" --repeat 1 --out "$OUT/bench_sim_${SIM_TASKS:-ball_in_cup}.json" ;;
    model) run $PY scripts/bench.py --parts model --out "$OUT/bench_model.json" ;;
    profile) run $PY scripts/bench.py --parts profile --tasks ball_in_cup --out "$OUT/bench_profile.json" ;;
    power) run $PY scripts/power_tau0.py --task ball_in_cup --seeds 32 --updates 10 --out "$OUT/power_ball_in_cup.json"
           run $PY scripts/power_tau0.py --task basketball --seeds 32 --updates 10 --out "$OUT/power_basketball.json" ;;
    studies_bic) run $PY scripts/bench.py --parts study --tasks ball_in_cup --study-seeds "$SEEDS" --study-out runs --out "$OUT/bench_study_bic_$SEEDS.json"; tar czf "$OUT/runs.tar.gz" runs ;;
    studies_bb) run $PY scripts/bench.py --parts study --tasks basketball --study-seeds "$SEEDS" --study-out runs --out "$OUT/bench_study_bb_$SEEDS.json"; tar czf "$OUT/runs.tar.gz" runs ;;
    scaling) run $PY scripts/bench.py --parts study --tasks ball_in_cup --study-seeds "${SCALING_SEEDS:-32,1024}" --study-learners active --out "$OUT/bench_scaling.json" ;;
    *) echo "unknown step $step" | tee -a "$OUT/log.txt" ;;
  esac
done
tar czf "$OUT/runs.tar.gz" runs 2>/dev/null || true
log done
