#!/usr/bin/env bash
# The libFuzzer targets (tests/fuzz): build, then a short smoke or long runs.
#
#   scripts/fuzz.sh smoke [SECONDS]          every target in turn, SECONDS in all (default
#                                            56: the minute scripts/test.sh spends)
#   scripts/fuzz.sh long SECONDS [TARGET...] each target (default: all) for SECONDS, one at a
#                                            time under nice -n 19; the corpus grows in
#                                            build/fuzz/corpus/TARGET
#
# Built with clang (Debian's clang and libFuzzer, scripts/setup.sh) in build/fuzz, with
# ASan and UBSan; every project library is instrumented for coverage. A crash, a leak, a
# sanitizer report or a timeout stops the run: the input is kept as
# build/fuzz/artifacts/TARGET-crash-* (reproduce: build/fuzz/tests/fuzz/fuzz_TARGET FILE).
# Prints per target: executions, coverage (edges) and features at the end.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# TAGTRUTH_FUZZ_DIR: another clang build that has the targets (scripts/test.sh's sanitizer
# stage, with TAGTRUTH_FUZZ_BUILD=0: already built there).
build="${TAGTRUTH_FUZZ_DIR:-$here/build/fuzz}"
mode="${1:-smoke}"
shift || true
jobs="${TAGTRUTH_JOBS:-$(nproc)}"

# TAGTRUTH_FUZZ_BUILD=0: run the targets as they were last built (e.g. while sources move).
if [ "${TAGTRUTH_FUZZ_BUILD:-1}" = 1 ]; then
  cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1" \
    -DTAGTRUTH_SANITIZE=ON -DTAGTRUTH_BUILD_FUZZ=ON -DTAGTRUTH_BUILD_TESTS=OFF \
    -DTAGTRUTH_BUILD_BENCH=OFF >/dev/null
fi
targets_all=()
for f in "$here"/tests/fuzz/fuzz_*.cpp; do
  stem="${f##*/}"
  targets_all+=("${stem%.cpp}")
done
if [ "${TAGTRUTH_FUZZ_BUILD:-1}" = 1 ]; then
  cmake --build "$build" -j "$jobs" --target "${targets_all[@]}"
fi

case "$mode" in
  smoke)
    total="${1:-56}"
    targets=("${targets_all[@]}")
    per=$((total / ${#targets[@]}))
    [ "$per" -ge 1 ] || per=1
    prefix=()
    unit_timeout=10
    ;;
  long)
    per="${1:?usage: scripts/fuzz.sh long SECONDS [TARGET...]}"
    shift
    if [ $# -gt 0 ]; then targets=("${@/#/fuzz_}"); else targets=("${targets_all[@]}"); fi
    prefix=(nice -n 19)
    # At nice 19 on a busy machine an input can wait seconds for the CPU: a hang must
    # outlast that to count (the smoke keeps 10 s).
    unit_timeout=60
    ;;
  *)
    echo "usage: scripts/fuzz.sh smoke [SECONDS] | long SECONDS [TARGET...]" >&2
    exit 2
    ;;
esac

mkdir -p "$build/artifacts"
status=0
for t in "${targets[@]}"; do
  name="${t#fuzz_}"
  work="$build/corpus/$name"
  mkdir -p "$work"
  log="$build/$t.log"
  options=(-max_total_time="$per" -timeout="$unit_timeout" -rss_limit_mb=4096 -print_final_stats=1
           -artifact_prefix="$build/artifacts/$name-")
  # The live view's threads hold allocations across inputs: leak checks would only see those.
  [ "$name" = http ] && options+=(-detect_leaks=0)
  if ASAN_OPTIONS="${ASAN_OPTIONS:-}" UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
      "${prefix[@]}" "$build/tests/fuzz/$t" "${options[@]}" "$work" \
      "$here/tests/fuzz/corpus/$name" >"$log" 2>&1; then
    result=ok
  else
    result="FAILED (see $log)"
    status=1
  fi
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  secs=$(sed -n 's/.*Done [0-9]* runs in \([0-9]*\) second.*/\1/p' "$log" | tail -1)
  echo "fuzz $name: ${secs:-?} of ${per} s, ${execs:-0} executions, cov ${cov:-?} edges, ft ${ft:-?}, corpus $(ls "$work" | wc -l) files: $result"
done
exit $status
