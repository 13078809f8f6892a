#!/usr/bin/env bash
# Set up, build and run every test: an address/undefined-sanitizer build with warnings as
# errors, then an optimised build for the allocation-counting and end-to-end tests.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jobs="${TAGTRUTH_JOBS:-$(nproc)}"
bash "$here/scripts/setup.sh"
# Test-only JS tool: node-mavlink, the independent MAVLink decoder (tests/node).
npm ci --prefix "$here/tests/node" --no-audit --no-fund

echo "== sanitizer build (address, undefined), warnings as errors =="
cmake -S "$here" -B "$here/build/asan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTAGTRUTH_SANITIZE=ON -DTAGTRUTH_WERROR=ON -DTAGTRUTH_BUILD_BENCH=OFF
cmake --build "$here/build/asan" -j "$jobs"
(cd "$here/build/asan" && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j "$jobs" -L unit)

echo "== release build, warnings as errors =="
cmake -S "$here" -B "$here/build/release" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DTAGTRUTH_WERROR=ON -DTAGTRUTH_BUILD_TESTS=ON
cmake --build "$here/build/release" -j "$jobs"
(cd "$here/build/release" && ctest --output-on-failure -j "$jobs" -L "alloc|e2e")

# The aarch64 cross build and qemu test run is opt-in (TAGTRUTH_CROSS=1). It leaves the
# host's packages alone (arm64 libraries go to a sysroot in its build folder) but does not
# fit CI's 30 min on 2 cores next to the host stages' ~20 min: from a clean folder it took
# 18.6 and 25.6 min on a shared, loaded 2-core machine (build 14 and 23 min, ~300 unit
# tests under QEMU 2.5-3.7 min); its build alone is 12-17 CPU-minutes, 6+ min on 2 cores.
if [ "${TAGTRUTH_CROSS:-0}" = 1 ]; then
  echo "== aarch64 cross build, unit tests under qemu-aarch64 =="
  TAGTRUTH_JOBS="$jobs" bash "$here/scripts/cross-aarch64.sh"
fi
