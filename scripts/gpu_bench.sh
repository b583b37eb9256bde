#!/usr/bin/env bash
# GPU measurements, in named steps; each writes its JSON to $OUT as it goes, so a
# run cut short keeps what it measured. Installs nothing: the packages must be
# importable already (BENCHMARKS.md says how the GPU runs were set up).
#
#   OUT=gpu_out bash scripts/gpu_bench.sh info sim_default sim_fast study_32
#
# Steps (each under its own time limit, STEP_TIMEOUT seconds, default 240):
#   info         GPU, versions, XLA flags                      -> info.json
#   parity       tests/test_mjx_parity.py on this machine        -> parity.txt
#   sim_P        MJX vs strict MuJoCo C with the physics preset P (default, fast,
#                ...: aicsm_jax.tasks.scene.PHYSICS_PRESETS); any preset but
#                default also sets XLA_FLAGS=--xla_gpu_triton_gemm_any=true
#                                                               -> sim_<task>_<P>.json
#   study_N      ball-in-a-cup active and random studies of N
#                seeds each, 40 updates (e.g. study_32)  -> study_<N>_<PHYSICS>.json
#   cstudy_N     the same joint study on MuJoCo C (every host core)
#                                                -> cstudy_<N>.json
#   profile_N    where one update's time goes at N seeds -> profile_<N>_<PHYSICS>.json
#   warp_unpack  unpacks warp-lang from .warp/warp.tar.xz.part* into $SITE
#                (default .warp/site; put it on PYTHONPATH)
#   latency      scripts/latency.py over LAT_CONFIGS at BATCHES  -> lat/*.json
#   learncheck   the learning check's candidate study with PHYSICS_JSON
#                                                               -> learncheck.tar
#   replicate_T  5.4 on task T: active-vs-random, SEEDS (256) per learner from
#                base seed REP_SEED (4000), 40 updates, IMPL    -> replicate_<T>.tar
# Settings by environment: TASK (ball_in_cup), BATCHES (1024,4096,16384,32768),
# PHYSICS (default | fast: the solver settings of the studies and the profile;
# fast also sets XLA_FLAGS=--xla_gpu_triton_gemm_any=true), UPDATES (40),
# CHUNK (10), JOINT (1: active and random as one program; 0: one after the other).
set -uo pipefail
OUT=${OUT:-gpu_out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
PY=${PY:-python3}
TASK=${TASK:-ball_in_cup}
BATCHES=${BATCHES:-1024,4096,16384,32768}
PHYSICS=${PHYSICS:-default}
UPDATES=${UPDATES:-40}
CHUNK=${CHUNK:-10}
FAST_XLA="--xla_gpu_triton_gemm_any=true"
STUDY_XLA=$([ "$PHYSICS" = fast ] && echo "$FAST_XLA")
CACHE=${CACHE:-.xla_cache}  # relative to the repository root
log() { echo "=== $* ($(date -u +%H:%M:%S))" | tee -a "$OUT/log.txt"; }
run() { timeout "${STEP_TIMEOUT:-240}" "$@" 2>&1 | tee -a "$OUT/log.txt"; }
for step in "$@"; do
  log "$step"
  case "$step" in
    info)
      run nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
      run $PY -c "import json, os; from aicsm_jax.study import versions, device_info; \
json.dump({'versions': versions(), 'device': device_info(), \
'xla_flags': os.environ.get('XLA_FLAGS', '')}, open('$OUT/info.json', 'w'), indent=2)" ;;
    parity)
      run $PY -m pytest -q -p no:cacheprovider tests/test_mjx_parity.py > "$OUT/parity.txt" ;;
    sim_*)
      p=${step#sim_}
      run env XLA_FLAGS="$([ "$p" = default ] || echo "$FAST_XLA")" $PY scripts/bench.py \
        --parts sim --tasks "$TASK" --batches "$BATCHES" --repeat 1 --no-c-path \
        --physics "$p" --out "$OUT/sim_${TASK}_${p}.json" ;;
    study_*)
      n=${step#study_}
      run env XLA_FLAGS="$STUDY_XLA" $PY scripts/bench.py --parts study --tasks "$TASK" \
        --study-seeds "$n" --updates "$UPDATES" --study-chunk "$CHUNK" \
        --physics "$PHYSICS" --compile-cache "$CACHE" \
        $([ "${JOINT:-1}" = 1 ] && echo --study-joint) --out "$OUT/study_${n}_${PHYSICS}.json" ;;
    cstudy_*)
      n=${step#cstudy_}
      run $PY scripts/bench.py --parts study --tasks "$TASK" --study-seeds "$n" \
        --updates "$UPDATES" --study-chunk "$CHUNK" --study-joint --study-backend c \
        --out "$OUT/cstudy_${n}.json" ;;
    profile_*)
      n=${step#profile_}
      run env XLA_FLAGS="$STUDY_XLA" $PY scripts/bench.py --parts profile --tasks "$TASK" \
        --profile-seeds "$n" --physics "$PHYSICS" --out "$OUT/profile_${n}_${PHYSICS}.json" ;;
    warp_unpack)
      SITE=${SITE:-.warp/site}  # inside the checkout unless named
      mkdir -p "$SITE"
      cat .warp/warp.tar.xz.part* | xz -dc | tar x -C "$SITE" ;;
    latency)
      run $PY scripts/latency.py --out "$OUT/lat" --configs "${LAT_CONFIGS:-c,jax_default}" \
        --batches "${LAT_BATCHES:-64,256,1024,4096,16384,32768}" \
        --budget-s "${LAT_BUDGET:-200}" ;;
    learncheck)
      run $PY scripts/learning_check.py run --physics "${PHYSICS_JSON:-default}" --out lc
      tar cf "$OUT/learncheck.tar" lc ;;
    replicate_*)
      t=${step#replicate_}
      run $PY scripts/thesis_experiments.py active-vs-random --task "$t" --scale full \
        --seeds "${SEEDS:-256}" --seed "${REP_SEED:-4000}" --batch-mode vmap \
        $([ -n "${IMPL:-}" ] && echo --impl "$IMPL") --out rep
      tar cf "$OUT/replicate_$t.tar" --exclude=checkpoint.npz rep ;;
    *) echo "unknown step $step" | tee -a "$OUT/log.txt" ;;
  esac
done
log done
