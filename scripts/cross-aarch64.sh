#!/usr/bin/env bash
# Cross-builds tagtruth for aarch64 (Raspberry Pi 4/5 class boards) with Debian's cross
# compiler, runs the unit tests under qemu-aarch64, and prints the size of the tagtruth
# binary (stripped and not). Idempotent; meant for Debian 12 (bookworm), amd64.
#
# The host's packages are never replaced or upgraded: the only host packages installed are
# the cross compiler and QEMU (and only if apt says that removes and upgrades nothing).
# The arm64 libraries are NOT installed: Debian's arm64 -dev packages are not all
# Multi-Arch: same (libyaml-cpp-dev and libapriltag-dev replace the host's). Instead they
# are fetched with a private apt state (arm64 package lists in the build folder, no
# `dpkg --add-architecture`) and unpacked with `dpkg -x` into a sysroot folder,
# $build/sysroot, which the toolchain file and QEMU (-L) use.
#
# Environment: TAGTRUTH_CROSS_BUILD (build folder, default build/aarch64), TAGTRUTH_JOBS,
# TAGTRUTH_CROSS_WERROR (ON), TAGTRUTH_CROSS_TEST_JOBS (parallel tests under QEMU).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${TAGTRUTH_CROSS_BUILD:-$here/build/aarch64}"
jobs="${TAGTRUTH_JOBS:-$(nproc)}"
test_jobs="${TAGTRUTH_CROSS_TEST_JOBS:-$jobs}"
sysroot="$build/sysroot"
aptdir="$build/apt"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
apt_get=("${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600)
t0=$SECONDS
phase() { echo "cross: $1 took $((SECONDS - $2)) s"; }

# --- 1. Host tools (amd64) -------------------------------------------------------------
host_packages=(g++-aarch64-linux-gnu binutils-aarch64-linux-gnu qemu-user)
installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }
missing=()
for p in "${host_packages[@]}"; do installed "$p" || missing+=("$p"); done
if ((${#missing[@]})); then
  if ! apt-cache policy "${missing[@]}" | grep -q 'Candidate: [0-9]'; then
    "${apt_get[@]}" update -qq
  fi
  # Refuse anything that would remove or upgrade a host package ("Inst pkg [oldversion]").
  plan="$("${apt_get[@]}" install -s --no-install-recommends "${missing[@]}")"
  if grep -E '^Remv |^Inst [^ ]+ \[' <<<"$plan"; then
    echo "cross: installing ${missing[*]} would change the host packages above; stopping" >&2
    exit 1
  fi
  echo "cross: installing ${missing[*]}"
  "${apt_get[@]}" install -y -qq --no-install-recommends "${missing[@]}"
fi
phase "host tools" "$t0"

# --- 2. arm64 sysroot --------------------------------------------------------------------
# What the project links (CMakeLists.txt) plus the target's runtime for QEMU; apt adds
# the dependencies. libcamera is left out (Raspberry Pi OS ships a different one).
arm64_packages=(libc6 libstdc++6 libgcc-s1 libapriltag-dev libeigen3-dev libtomlplusplus-dev
  libturbojpeg0-dev libpng-dev zlib1g-dev libcpp-httplib-dev libyaml-cpp-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev)
stamp="$sysroot/.tagtruth-sysroot"
want="packages: ${arm64_packages[*]}"
t1=$SECONDS
if [ -f "$stamp" ] && [ "$(head -n 1 "$stamp")" = "$want" ]; then
  echo "cross: reusing the sysroot $sysroot"
else
  echo "cross: making the arm64 sysroot $sysroot"
  rm -rf "$sysroot" "$aptdir"
  mkdir -p "$aptdir/state/lists/partial" "$aptdir/cache/archives/partial" "$sysroot"
  : >"$aptdir/state/status" # empty: apt resolves every dependency, installs nothing
  apt_arm64=(apt-get -o APT::Architecture=arm64 -o APT::Architectures::=arm64
    -o Dir::State="$aptdir/state" -o Dir::State::status="$aptdir/state/status"
    -o Dir::Cache="$aptdir/cache" -o Debug::NoLocking=1 -o Acquire::Languages=none
    -o APT::Sandbox::User=root)
  "${apt_arm64[@]}" -qq update
  "${apt_arm64[@]}" -qq -y --no-install-recommends install --download-only "${arm64_packages[@]}"
  debs=("$aptdir"/cache/archives/*.deb)
  for deb in "${debs[@]}"; do dpkg -x "$deb" "$sysroot"; done
  # Absolute symbolic links would point into the host: make them relative.
  while IFS= read -r link; do
    target="$(readlink "$link")"
    ln -sfn "$(realpath -m --relative-to="$(dirname "$link")" "$sysroot$target")" "$link"
  done < <(find "$sysroot" -type l -lname '/*')
  { echo "$want"; printf '%s\n' "${debs[@]##*/}"; } >"$stamp"
  rm -rf "$aptdir/cache/archives"/*.deb
  echo "cross: sysroot from ${#debs[@]} arm64 packages ($(du -sh "$sysroot" | cut -f1))"
fi
grep -E '^lib(apriltag-dev|stdc\+\+6|c6)_' "$stamp" | sed 's/^/cross:   /'
phase "sysroot" "$t1"

# --- 3. Build ----------------------------------------------------------------------------
# Only what the qemu run needs: the program and the unit tests of the two layers whose
# behaviour can differ on the board: core (the numerics: Eigen's NEON paths, fused
# multiply-add, the estimators) and platform (V4L2, serial, sockets, flash files, the
# renderer). The firmware layer is plain C++ over the HAL; its unit tests run on the host
# under the sanitizers, and the program itself runs under qemu in the arm64 package check
# below. Leaving its test build and qemu run out keeps CI within its budget (they took
# about 4 of CI's 39 minutes). Not the fuzz corpus replay either (the parsers are the same
# code), nor the alloc and e2e tests (the host stages).
exe="$build/firmware/tagtruth"
t2=$SECONDS
echo "== cross build (aarch64), Release, unit tests, no sanitizers, warnings as errors =="
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_TOOLCHAIN_FILE="$here/toolchains/aarch64-linux-gnu.cmake" \
  -DTAGTRUTH_AARCH64_SYSROOT="$sysroot" \
  -DTAGTRUTH_BUILD_TESTS=ON -DTAGTRUTH_BUILD_BENCH=OFF -DTAGTRUTH_SANITIZE=OFF \
  -DCMAKE_INSTALL_PREFIX=/usr \
  -DTAGTRUTH_WERROR="${TAGTRUTH_CROSS_WERROR:-ON}"
cmake --build "$build" -j "$jobs" --target tagtruth unit_core unit_platform
phase "build" "$t2"

# --- 4. Unit tests under QEMU -------------------------------------------------------------
# ctest starts each test binary through qemu-aarch64 (CMAKE_CROSSCOMPILING_EMULATOR). The
# tests that start the program themselves (popen, posix_spawn) start it through the same
# emulator: tests/support/tagtruth_process.cpp has both from CMake (no binfmt_misc needed).
# Not run here, each printed with its reason:
# - qemu-user 7.2 does not emulate IP_MULTICAST_IF and mishandles ip_mreqn (imr_ifindex) for
#   64-bit guests (https://gitlab.com/qemu-project/qemu/-/issues/1837): the multicast test
#   cannot join the group nor pick the interface. An emulator limit, not ours.
qemu_skips=(
  'UdpLink.MulticastGoesToAGroupMemberWithTheConfiguredTtlAndInterface|qemu-user lacks IP_MULTICAST_IF (QEMU issue 1837)'
)
qemu_skip=""
for entry in "${qemu_skips[@]}"; do
  name="${entry%%|*}"
  qemu_skip+="${qemu_skip:+|}^${name//./\\.}\$"
done
# The MAVLink cross-check runs the host's node with node-mavlink (as scripts/test.sh does).
if [ ! -f "$here/tests/node/node_modules/node-mavlink/package.json" ] && command -v npm >/dev/null; then
  npm ci --prefix "$here/tests/node" --no-audit --no-fund
fi
qemu="$(command -v qemu-aarch64)"
t3=$SECONDS
echo "== unit tests under qemu-aarch64 -L $sysroot =="
for entry in "${qemu_skips[@]}"; do echo "cross: SKIPPED ${entry%%|*}: ${entry#*|}"; done
status=0
(cd "$build" && ctest --output-on-failure -j "$test_jobs" -L '^unit_(core|platform)$' \
  -E "$qemu_skip") || status=$?
phase "unit tests under qemu" "$t3"

# --- 5. Size -------------------------------------------------------------------------------
aarch64-linux-gnu-readelf -h "$exe" | grep -E 'Class|Machine'
aarch64-linux-gnu-strip -o "$build/tagtruth.stripped" "$exe"
echo "cross: aarch64 tagtruth: $(stat -c %s "$exe") bytes," \
  "stripped $(stat -c %s "$build/tagtruth.stripped") bytes ($build/tagtruth.stripped)"
echo "cross: needs on the board: $(aarch64-linux-gnu-readelf -d "$build/tagtruth.stripped" |
  sed -n 's/.*Shared library: \[\(.*\)\]/\1/p' | tr '\n' ' ')"
# --- 6. The arm64 .deb: staged install run under QEMU, contents, Depends, lintian ------------
t4=$SECONDS
bash "$here/scripts/package-check.sh" "$build" "$qemu" -L "$sysroot" || status=$?
phase "arm64 package" "$t4"
phase "cross stage in total" "$t0"
exit "$status"
