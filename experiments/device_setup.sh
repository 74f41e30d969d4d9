# Sourced by every experiments/gpu_*.sh: install the carried wheels (.whl/, see README.md) into
# .site and put it and the checkout on PYTHONPATH. LOCAL=1 skips it (a smoke run here, in the
# installed venv). --upgrade: a warm machine may still hold .site from an earlier call.
if [ -z "${LOCAL:-}" ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target "$PWD/.site" .whl/*.whl 2>&1 | grep -v "already exists" \
    ; export PYTHONPATH="$PWD/.site:$PWD" PYTHONUNBUFFERED=1
  python3 -c "import mujoco, mujoco.mjx" || { echo "wheels did not install"; exit 1; }
  # XLA's persistent cache in the checkout (git-ignored): a later call on the same warm machine
  # (or on one that got the folder back through carry) skips the compiles of the first.
  # NO_COMPILE_CACHE=1 (the benchmarks): compile times are the compiler's, with no cache hits
  # and no serialisation of each executable into the cache (seconds for a big program).
  [ -n "${NO_COMPILE_CACHE:-}" ] || export JAX_COMPILATION_CACHE_DIR="$PWD/.jax_cache"
fi
