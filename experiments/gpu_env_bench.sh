#!/usr/bin/env bash
# The one scripted GPU call of the env-throughput benchmark (experiments/bench_env.py).
#
# Runs on the device machine from the repository root (Python 3.12, JAX with CUDA, no internet,
# no mujoco/brax/playground: those come as wheels in .whl/, made by
# `bash ../shared/tools/device_wheels.sh <specs>`, see experiments/README.md). Call it with
# carry [".whl"], e.g.
#   GHOST_JAX_COMMIT=<short sha> bash experiments/gpu_env_bench.sh
# It writes env_throughput.json (+ the log) into $OUT/ (what comes back) and a copy into
# experiments/results/ (the JSON is rewritten after every measurement, so a cut run keeps what
# it measured). Stages: ours and playground at 1024 compiled and timed alone (their compile
# times are the uncontended ones); then both envs at 4096 and 8192 compiled at once in 8
# threads and timed one by one; then the same for the extras at 8192 (the raw-physics
# variants of experiments/raw_physics.py, ours with XLA autotuning off).
# BENCH_TIME_BUDGET (s, default 300): no compile stage starts after it;
# BENCH_TIMEOUT (s, default 540) kills the benchmark, keeping the call under the 10 min cap.
# BENCH_NUM_ENVS (default "1024 4096 8192"): the sizes, the first one compiled alone.
# BENCH_EXTRAS_ONLY=1: only the extras at the largest size, into env_throughput_extras.json.
# BENCH_RAW_VARIANTS: the raw-physics variants (default: the MJX-JAX ones). Any *_warp one
#   needs MJX-Warp: carry .warp_parts/b after a call that carried .warp_parts/a on the same
#   warm machine (experiments/warp_parts.sh); BENCH_NAME then names the record. With
#   BENCH_RAW_VARIANTS set, the no-autotune variant of the full env is not timed.
# BENCH_OURS_WARP=1: also our env on MJX-Warp at every size (ours_warp_* columns; warp as above).
# BENCH_NO_OURS=1: without our MJX-JAX env, its no-autotune variant and (unless
#   BENCH_RAW_VARIANTS names some) the raw-physics variants: a short call of ours_warp
#   against Playground.
set -uo pipefail

NO_COMPILE_CACHE=1 source experiments/device_setup.sh  # timed compiles: no XLA cache
export XLA_PYTHON_CLIENT_MEM_FRACTION="${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.90}"

raw=(--raw-physics) autotune=(--no-autotune-variant) ours=()
if [ -n "${BENCH_RAW_VARIANTS:-}" ]; then
  # shellcheck disable=SC2206  # a word list
  raw=(--raw-physics --raw-variants $BENCH_RAW_VARIANTS) autotune=()
fi
[ -n "${BENCH_OURS_WARP:-}" ] && ours+=(--ours-warp)
if [ -n "${BENCH_NO_OURS:-}" ]; then
  ours+=(--no-ours) autotune=()
  [ -n "${BENCH_RAW_VARIANTS:-}" ] || raw=()
fi
case "${BENCH_RAW_VARIANTS:-} ${ours[*]}" in
  *warp*) source experiments/warp_parts.sh assemble || exit 1 ;;
esac

OUT="${OUT:-$PWD/experiments/results}"
mkdir -p "$OUT" experiments/results
nvidia-smi -L
python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"

name=env_throughput extra=()
if [ -n "${BENCH_EXTRAS_ONLY:-}" ]; then name=env_throughput_extras extra=(--extras-only); fi
name="${BENCH_NAME:-$name}"
timeout -s INT "${BENCH_TIMEOUT:-540}" python3 -m experiments.bench_env "${extra[@]}" \
  --num-envs ${BENCH_NUM_ENVS:-1024 4096 8192} --steps 50 --repeats 5 --playground --playground-no-dr \
  --no-ours-nodr "${raw[@]}" "${autotune[@]}" "${ours[@]}" --compile-workers 8 --time-budget "${BENCH_TIME_BUDGET:-300}" \
  --out "$OUT/$name.json" 2>&1 | tee "$OUT/bench_env.log"
rc=${PIPESTATUS[0]}

if [ -f "$OUT/$name.json" ] && ! [ "$OUT/$name.json" -ef "experiments/results/$name.json" ]; then
  cp "$OUT/$name.json" "experiments/results/$name.json"
fi
exit "$rc"
