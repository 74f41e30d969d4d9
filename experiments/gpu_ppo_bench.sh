#!/usr/bin/env bash
# The one scripted GPU call of the PPO-throughput benchmark (experiments/bench_ppo.py).
#
# Runs on the device machine from the repository root (Python 3.12, JAX with CUDA, flax, optax
# and orbax there; no internet, no mujoco/brax: those come as wheels in .whl/, made by
# `bash ../shared/tools/device_wheels.sh <specs>`, see experiments/README.md). Call it with
# carry [".whl"], e.g.
#   GHOST_JAX_COMMIT=<short sha> bash experiments/gpu_ppo_bench.sh
# It writes ppo_throughput.json (+ the log) into $OUT/ (what comes back) and a copy into
# experiments/results/. The JSON is rewritten after every row, so a cut run keeps what it
# measured. Stages: ours-MLP and brax-MLP at 4096, compiled and timed alone (their compile
# times are the uncontended ones); then ours' other 5 rows compiled at once in 5 threads and
# timed one by one (ΔMoE at 4096, MLP and ΔMoE at 1024, then MoE at 4096 and 1024); then
# brax-MLP at 1024 alone. BENCH_TIME_BUDGET (s, default 330): no stage starts after it.
# BENCH_TIMEOUT (s, default 450) interrupts the benchmark (SIGINT, then SIGKILL 20 s later),
# so the whole call (wheel install included) stays under 8 minutes. BENCH_NUM_ENVS, BENCH_ITERATIONS, BENCH_REPEATS and
# BENCH_COMPILE_WORKERS override the defaults.
set -uo pipefail

NO_COMPILE_CACHE=1 source experiments/device_setup.sh  # timed compiles: no XLA cache
export XLA_PYTHON_CLIENT_MEM_FRACTION="${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.90}"

OUT="${OUT:-$PWD/experiments/results}"
mkdir -p "$OUT" experiments/results
nvidia-smi -L
python3 -c "import jax, mujoco, brax; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__, 'brax', brax.__version__)"

# shellcheck disable=SC2086  # BENCH_NUM_ENVS is a list of sizes
timeout -s INT -k 20 "${BENCH_TIMEOUT:-450}" python3 -m experiments.bench_ppo \
  --num-envs ${BENCH_NUM_ENVS:-4096 1024} --iterations "${BENCH_ITERATIONS:-5}" \
  --repeats "${BENCH_REPEATS:-3}" --compile-workers "${BENCH_COMPILE_WORKERS:-5}" \
  --time-budget "${BENCH_TIME_BUDGET:-330}" \
  --out "$OUT/ppo_throughput.json" 2>&1 | grep -v "Failed to import" | tee "$OUT/bench_ppo.log"
rc=${PIPESTATUS[0]}

if [ -f "$OUT/ppo_throughput.json" ] && ! [ "$OUT/ppo_throughput.json" -ef experiments/results/ppo_throughput.json ]; then
  cp "$OUT/ppo_throughput.json" experiments/results/ppo_throughput.json
fi
exit "$rc"
