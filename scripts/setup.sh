#!/usr/bin/env bash
# Installs every Debian package the build, the tests and the tools need. Idempotent:
# packages already present are left alone, and apt-get runs only when something is missing.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libapriltag-dev libtomlplusplus-dev libturbojpeg0-dev libpng-dev zlib1g-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libyaml-cpp-dev nlohmann-json3-dev
  python3 iproute2
  # The format check (scripts/test.sh) and the .deb's check (scripts/package-check.sh).
  clang-format lintian
  libcpp-httplib-dev chromium ffmpeg
  libcamera-dev
  # The fuzz targets (tests/fuzz, scripts/fuzz.sh): clang and its libFuzzer runtime.
  clang libclang-rt-14-dev
  # The Octave client's end-to-end test (clients/octave, tests/e2e/test_clients_e2e.cpp):
  # Octave and its UDP sockets package. 42 s to install here (2026-12-16).
  octave octave-sockets
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all ${#packages[@]} packages present"
fi

# Node.js for the test-only MAVLink cross-check (tests/node, node-mavlink from npm): only
# when no node is on the machine already.
if ! command -v node >/dev/null 2>&1; then
  echo "setup: installing nodejs npm"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends nodejs npm
fi
