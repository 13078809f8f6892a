#!/usr/bin/env bash
# Installs a configured, built tree into a staging root and runs the staged program, then
# makes the .deb (cpack -G DEB) and checks it: the files dpkg-deb lists, the Depends field,
# lintian's errors (none allowed). Usage: scripts/package-check.sh BUILD_DIR [EMULATOR...]
# (the emulator, e.g. qemu-aarch64 -L SYSROOT, runs a cross-built program).
set -euo pipefail
build="$(cd "$1" && pwd)"
shift
emulator=("$@")
stage="$build/stage"
t0=$SECONDS

rm -rf "$stage"
DESTDIR="$stage" cmake --install "$build" >/dev/null
prefix="$(sed -n 's/^CMAKE_INSTALL_PREFIX:PATH=//p' "$build/CMakeCache.txt")"
exe="$stage$prefix/bin/tagtruth"
version="$("${emulator[@]}" "$exe" --version)"
echo "package: staged $exe: $version"
want_version="tagtruth $(sed -n 's/^CMAKE_PROJECT_VERSION:STATIC=//p' "$build/CMakeCache.txt")"
[ "$version" = "$want_version" ] || { echo "package: wanted '$want_version'" >&2; exit 1; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# Without a configuration: the built-in simulated testbed (the example configuration in
# /etc/tagtruth names a webcam this machine does not have; its unit test parses it).
(cd "$work" && "${emulator[@]}" "$exe" run --frames 30 --no-live >run.log 2>&1) ||
  { cat "$work/run.log" >&2; echo "package: the staged run failed" >&2; exit 1; }
done_line="$(grep -m1 '^done: 30 frames' "$work/run.log")" ||
  { cat "$work/run.log" >&2; echo "package: the staged run did not process 30 frames" >&2; exit 1; }
echo "package: staged run --frames 30 --no-live: $done_line"

rm -f "$build"/tagtruth_*.deb
(cd "$build" && cpack -G DEB >/dev/null)
deb="$(ls "$build"/tagtruth_*.deb)"
echo "package: $deb"
dpkg-deb -c "$deb" | awk '{print "package:   " $1, $6}'
for f in ".$prefix/bin/tagtruth" ./lib/systemd/system/tagtruth.service ./etc/tagtruth/tagtruth.toml \
  ".$prefix/share/doc/tagtruth/README.md" ".$prefix/share/doc/tagtruth/docs/board.md" \
  ".$prefix/share/doc/tagtruth/copyright"; do
  dpkg-deb -c "$deb" | awk '{print $6}' | grep -qx "$f" || { echo "package: $f missing" >&2; exit 1; }
done
echo "package: Architecture: $(dpkg-deb -f "$deb" Architecture)"
depends="$(dpkg-deb -f "$deb" Depends)"
echo "package: Depends: $depends"
for lib in libapriltag3 libc6 libcpp-httplib0.11 libpng16-16 libstdc++6 libtomlplusplus3 \
  libturbojpeg0 libyaml-cpp0.7; do
  grep -q "\b$lib\b" <<<"$depends" || { echo "package: Depends lacks $lib" >&2; exit 1; }
done
# The cross build's explicit list (cmake/TagtruthPackaging.cmake) against dpkg-shlibdeps'
# on the host: the same packages, so the arm64 .deb asks for what the program links.
if [ ${#emulator[@]} -eq 0 ]; then
  names() { tr ',' '\n' | sed 's/(.*//; s/ //g' | grep -v '^adduser$' | sort; }
  if ! diff <(names <<<"$depends") <(names <"$build/packaging/library-depends"); then
    echo "package: dpkg-shlibdeps (<) and the explicit list (>) differ" >&2
    exit 1
  fi
  echo "package: dpkg-shlibdeps agrees with the explicit list of the cross build"
fi
echo "package: conffiles: $(dpkg-deb -I "$deb" conffiles | tr '\n' ' ')"
if command -v lintian >/dev/null; then
  lintian --tag-display-limit 0 "$deb" >"$work/lintian.txt" 2>&1 || true
  sed 's/^/package:   lintian: /' "$work/lintian.txt"
  errors="$(grep -c '^E:' "$work/lintian.txt" || true)"
  echo "package: lintian: $errors errors, $(grep -c '^W:' "$work/lintian.txt" || true) warnings"
  [ "$errors" = 0 ] || exit 1
else
  echo "package: lintian not installed (scripts/setup.sh installs it)" >&2
  exit 1
fi
echo "package: took $((SECONDS - t0)) s"
