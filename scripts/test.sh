#!/usr/bin/env bash
# Set up, build and run every test: the format check, an address/undefined-sanitizer clang
# build with warnings as errors for the unit tests and a minute of libFuzzer, then an optimised build for the
# allocation-counting and end-to-end tests and the amd64 .deb (installed into a staging
# root and run, its contents, dependencies and lintian checked), then the aarch64 cross
# build with the unit tests under qemu-aarch64 and the arm64 .deb.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jobs="${TAGTRUTH_JOBS:-$(nproc)}"
t0=$SECONDS
bash "$here/scripts/setup.sh"
# Test-only JS tool: node-mavlink, the independent MAVLink decoder (tests/node).
npm ci --prefix "$here/tests/node" --no-audit --no-fund

echo "== format (clang-format --dry-run --Werror over the tracked C/C++ files) =="
t_format=$SECONDS
git -C "$here" ls-files -z -- '*.cpp' '*.hpp' '*.h' '*.c' |
  (cd "$here" && xargs -0 -P "$jobs" -n 50 clang-format --dry-run --Werror)
echo "test: format check took $((SECONDS - t_format)) s"

t_asan=$SECONDS
echo "== sanitizer build (clang; address, undefined), warnings as errors =="
# clang, so that the same instrumented libraries serve the unit tests and the libFuzzer
# targets (-fsanitize=fuzzer-no-link on every project library, tests/fuzz); g++ builds the
# release and aarch64 stages below, also with warnings as errors.
# -O1 -g1 (line tables): what ASan's reports need, and a quicker build than -O2 -g.
CC=clang CXX=clang++ cmake -S "$here" -B "$here/build/asan" -G Ninja \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
  -DTAGTRUTH_SANITIZE=ON -DTAGTRUTH_WERROR=ON -DTAGTRUTH_BUILD_BENCH=OFF -DTAGTRUTH_BUILD_FUZZ=ON
# Only what this stage runs: target tests_unit (tests/CMakeLists.txt), the unit tests, one
# executable per layer (unit_firmware depends on the program, which its CLI tests start),
# and the libFuzzer targets; the e2e tests are built and run by the release stage.
fuzz_targets=()
for f in "$here"/tests/fuzz/fuzz_*.cpp; do
  stem="${f##*/}"
  fuzz_targets+=("${stem%.cpp}")
done
cmake --build "$here/build/asan" -j "$jobs" --target tests_unit "${fuzz_targets[@]}"
echo "test: sanitizer build took $((SECONDS - t_asan)) s"
t_asan=$SECONDS
(cd "$here/build/asan" && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j "$jobs" -L unit)
echo "test: sanitizer tests took $((SECONDS - t_asan)) s"
# The libFuzzer smoke: each target first runs its committed seed corpus, then fuzzes; about
# a minute over all of them. A crash, leak, sanitizer report or hang fails CI with the input
# kept in build/asan/artifacts. Long runs: scripts/fuzz.sh long SECONDS.
t_fuzz=$SECONDS
echo "== fuzz smoke (libFuzzer, seed corpus then fuzzing) =="
TAGTRUTH_FUZZ_DIR="$here/build/asan" TAGTRUTH_FUZZ_BUILD=0 bash "$here/scripts/fuzz.sh" smoke 56
echo "test: fuzz smoke took $((SECONDS - t_fuzz)) s"

t_rel=$SECONDS
echo "== release build, warnings as errors =="
cmake -S "$here" -B "$here/build/release" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DTAGTRUTH_WERROR=ON -DTAGTRUTH_BUILD_TESTS=ON -DCMAKE_INSTALL_PREFIX=/usr
# Only what this stage runs or ships (target tests_release): the program, the alloc and e2e
# tests, the benchmarks (built, not run). The sanitizer stage built and ran the unit tests.
cmake --build "$here/build/release" -j "$jobs" --target tagtruth tests_release
echo "test: release build took $((SECONDS - t_rel)) s"
t_rel=$SECONDS
(cd "$here/build/release" && ctest --output-on-failure -j "$jobs" -L "alloc|e2e")
echo "test: release tests took $((SECONDS - t_rel)) s"

echo "== install into a staging root, the .deb (amd64) =="
bash "$here/scripts/package-check.sh" "$here/build/release"

echo "test: host stages took $((SECONDS - t0)) s"

# The aarch64 cross build, and the unit tests under qemu-aarch64 (TAGTRUTH_CROSS=0 skips
# it). It leaves the host's packages alone: the arm64 libraries go to a sysroot in its
# build folder (scripts/cross-aarch64.sh).
if [ "${TAGTRUTH_CROSS:-1}" = 1 ]; then
  echo "== aarch64 cross build, unit tests under qemu-aarch64 =="
  TAGTRUTH_JOBS="$jobs" bash "$here/scripts/cross-aarch64.sh"
fi
echo "test: all stages took $((SECONDS - t0)) s"
