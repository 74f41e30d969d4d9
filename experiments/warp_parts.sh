#!/usr/bin/env bash
# MJX-Warp on the device machine: the warp-lang wheel (149 MB) is larger than the 64 MiB a
# device call carries, and the device image has no warp. So it travels in two parts over two
# calls on one warm machine (ignored paths a call carried stay there while the machine is
# warm, 30 s after a call). Part a is small enough to ride with the wheels and the checkout,
# so the first call does a full job of its own (the MJX-JAX benchmark):
#
#   here:    bash experiments/warp_parts.sh pack path/to/warp_lang-1.18.0-...whl
#            -> .warp_parts/a (WARP_PART_A_BYTES, default 35 MB: the first piece of
#                              bin/warp.so, xz)
#               .warp_parts/b (the rest of warp.so and the package without its binaries)
#   call 1:  carry [".whl", ".head", ".warp_parts/a"], any job without warp
#   call 2:  carry [".head", ".warp_parts/b"] (.whl stays from call 1), command starting with
#            `source experiments/warp_parts.sh assemble`  -> .warp_site/ on PYTHONPATH
#
# warp-clang.so (warp's CPU-kernel compiler, 66 MB) is left out: warp loads it only if the
# file exists, and the GPU run needs only warp.so (CUDA kernels through NVRTC).
set -uo pipefail
PARTS=.warp_parts
SITE=.warp_site
A_BYTES="${WARP_PART_A_BYTES:-35000000}"

case "${1:-}" in
  pack)
    wheel="${2:?usage: warp_parts.sh pack WHEEL}"
    tmp=$(mktemp -d)
    python3 -m pip install -q --no-deps --no-compile --target "$tmp/site" "$wheel" || exit 1
    rm -rf "$PARTS" && mkdir -p "$PARTS/a" "$PARTS/b"
    xz -9e -T0 -c "$tmp/site/warp/bin/warp.so" > "$tmp/warp.so.xz" || exit 1
    head -c "$A_BYTES" "$tmp/warp.so.xz" > "$PARTS/a/warp.so.xz.0"
    tail -c +"$((A_BYTES + 1))" "$tmp/warp.so.xz" > "$PARTS/b/warp.so.xz.1"
    sha256sum "$tmp/site/warp/bin/warp.so" | cut -d' ' -f1 > "$PARTS/b/warp.so.sha256"
    rm "$tmp/site/warp/bin/warp.so" "$tmp/site/warp/bin/warp-clang.so"
    rm -rf "$tmp/site/warp/examples"
    tar -C "$tmp/site" -cJf "$PARTS/b/warp_site.tar.xz" .
    rm -rf "$tmp"
    du -b "$PARTS"/a/* "$PARTS"/b/*
    ;;
  assemble)
    # sourced: exports PYTHONPATH; returns non-zero (and says which) if a part is missing
    if ! [ -f "$SITE/warp/bin/warp.so" ]; then
      for f in "$PARTS/a/warp.so.xz.0" "$PARTS/b/warp.so.xz.1" "$PARTS/b/warp_site.tar.xz"; do
        [ -f "$f" ] || { echo "warp_parts: $f missing (call 1 ran on another machine?)"; return 1 2>/dev/null || exit 1; }
      done
      rm -rf "$SITE" && mkdir -p "$SITE"
      tar -C "$SITE" -xJf "$PARTS/b/warp_site.tar.xz"
      cat "$PARTS/a/warp.so.xz.0" "$PARTS/b/warp.so.xz.1" | xz -d > "$SITE/warp/bin/warp.so"
      if [ "$(sha256sum "$SITE/warp/bin/warp.so" | cut -d' ' -f1)" != "$(cat "$PARTS/b/warp.so.sha256")" ]; then
        echo "warp_parts: warp.so checksum mismatch"; rm -rf "$SITE"; return 1 2>/dev/null || exit 1
      fi
    fi
    export PYTHONPATH="$PWD/$SITE${PYTHONPATH:+:$PYTHONPATH}"
    python3 -c "import warp; warp.init(); print('warp', warp.__version__, warp.get_cuda_device_count(), 'CUDA devices')"
    ;;
  *)
    echo "usage: warp_parts.sh pack WHEEL | source warp_parts.sh assemble"; exit 2 ;;
esac
