#!/usr/bin/env bash
# The layer rule (DESIGN.md, layers), checked on the sources: what each layer may include.
#   hal/       interfaces only: the C++ standard library and other hal headers.
#   core/      pure algorithms: hal, Eigen, the AprilTag library, no platform or firmware
#              header and no OS header.
#   platform/  may include hal and core, never firmware.
#   firmware/  may include hal and core; only the composition root (firmware/src/app/system*
#              and app/output_links.*) includes platform headers.
# The build holds the same rule for the tests (tests/core links only tagtruth::core).
# Usage: scripts/check-layers.sh [SOURCE_DIR]; prints each violation, exits 1 if any.
set -euo pipefail
root="${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"
cd "$root"
status=0
violation() {
  echo "layers: $1" >&2
  status=1
}
# includes FILES...: "file:line:header" for every #include of a header.
includes() { grep -HnoE '^[[:space:]]*#[[:space:]]*include[[:space:]]*[<"][^>"]+[>"]' "$@" |
  sed -E 's/#[[:space:]]*include[[:space:]]*[<"]([^>"]+)[>"]/\1/; s/:[[:space:]]*/:/2'; }
sources() { git ls-files -- "$@" | grep -E '\.(cpp|hpp|h)$' || true; }

mapfile -t files < <(sources hal)
while IFS=: read -r file line header; do
  case "$header" in tagtruth/hal/*) ;; */* | *.h | *.hpp) violation "$file:$line: hal includes $header (interfaces only: the standard library)" ;; esac
done < <([ ${#files[@]} -eq 0 ] || includes "${files[@]}")

mapfile -t files < <(sources core)
while IFS=: read -r file line header; do
  case "$header" in
    tagtruth/core/* | tagtruth/hal/* | Eigen/* | apriltag/* | apriltag.h) ;;
    tagtruth/*) violation "$file:$line: core includes $header (only hal and core)" ;;
    sys/* | unistd.h | fcntl.h | linux/* | pthread.h | poll.h | termios.h | netinet/* | arpa/* | dlfcn.h)
      violation "$file:$line: core includes the OS header $header" ;;
  esac
done < <([ ${#files[@]} -eq 0 ] || includes "${files[@]}")

mapfile -t files < <(sources platform)
while IFS=: read -r file line header; do
  case "$header" in
    tagtruth/platform/* | tagtruth/core/* | tagtruth/hal/* | tagtruth/posix/*) ;;
    tagtruth/*) violation "$file:$line: platform includes $header (only hal, core and posix)" ;;
  esac
done < <([ ${#files[@]} -eq 0 ] || includes "${files[@]}")

mapfile -t files < <(sources firmware | grep -vE '^firmware/src/app/(system[a-z_]*|output_links)\.(cpp|hpp)$')
while IFS=: read -r file line header; do
  case "$header" in
    tagtruth/platform/*)
      violation "$file:$line: $header outside the composition root (firmware/src/app/system*)" ;;
  esac
done < <([ ${#files[@]} -eq 0 ] || includes "${files[@]}")

[ "$status" = 0 ] && echo "layers: hal, core, platform and firmware keep the include rule"
exit "$status"
