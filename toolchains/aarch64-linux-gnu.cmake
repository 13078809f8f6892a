# Cross-compiling for 64-bit ARM Linux (Raspberry Pi 4/5 class boards running Debian 12 or
# Raspberry Pi OS bookworm, arm64) with Debian's cross compiler (g++-aarch64-linux-gnu).
#
# The target's libraries come from a sysroot folder: a tree laid out like the board's /,
# with the arm64 packages in /usr/lib/aarch64-linux-gnu. scripts/cross-aarch64.sh builds
# one with a private apt state (`apt-get install --download-only`) and `dpkg -x`; nothing
# is installed on the host (Debian's arm64 -dev packages are not all Multi-Arch: same and
# would replace the host's, see DESIGN.md). A copy of the board's own / works as well.
#
#   cmake -S . -B build/aarch64 -G Ninja \
#     -DCMAKE_TOOLCHAIN_FILE=toolchains/aarch64-linux-gnu.cmake \
#     -DTAGTRUTH_AARCH64_SYSROOT=/path/to/sysroot
#
# (or set the environment variable TAGTRUTH_AARCH64_SYSROOT).
#
# The compiler's own C library (libc6-dev-arm64-cross, in /usr/aarch64-linux-gnu) is found
# before the sysroot's, so the sysroot needs only the libraries and headers we use; it
# must also hold the target's runtime (libc6, libstdc++6) for the tests under QEMU.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)

# try_compile projects re-read this file; pass the sysroot on to them.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES TAGTRUTH_AARCH64_SYSROOT)
if(NOT TAGTRUTH_AARCH64_SYSROOT AND DEFINED ENV{TAGTRUTH_AARCH64_SYSROOT})
  set(TAGTRUTH_AARCH64_SYSROOT "$ENV{TAGTRUTH_AARCH64_SYSROOT}")
endif()
if(NOT TAGTRUTH_AARCH64_SYSROOT OR NOT IS_DIRECTORY "${TAGTRUTH_AARCH64_SYSROOT}/usr/lib/aarch64-linux-gnu")
  message(FATAL_ERROR "TAGTRUTH_AARCH64_SYSROOT must name an arm64 sysroot "
                      "(got '${TAGTRUTH_AARCH64_SYSROOT}'); scripts/cross-aarch64.sh makes one")
endif()
set(TAGTRUTH_AARCH64_SYSROOT "${TAGTRUTH_AARCH64_SYSROOT}" CACHE PATH "arm64 sysroot folder")

set(CMAKE_SYSROOT "${TAGTRUTH_AARCH64_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH "${TAGTRUTH_AARCH64_SYSROOT}")
# Never run a found program for the target; take libraries, headers and CMake packages
# only from the sysroot (never the host's /usr/lib/x86_64-linux-gnu).
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# The linker resolves the libraries' own dependencies (libssl for cpp-httplib, ...) there.
string(JOIN ":" _tagtruth_rpath_link "${TAGTRUTH_AARCH64_SYSROOT}/usr/lib/aarch64-linux-gnu"
       "${TAGTRUTH_AARCH64_SYSROOT}/lib/aarch64-linux-gnu")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-Wl,-rpath-link,${_tagtruth_rpath_link}")
set(CMAKE_SHARED_LINKER_FLAGS_INIT "-Wl,-rpath-link,${_tagtruth_rpath_link}")

# pkg-config reads the sysroot's arm64 .pc files and prefixes their paths with it.
set(ENV{PKG_CONFIG_DIR} "")
set(ENV{PKG_CONFIG_LIBDIR}
    "${TAGTRUTH_AARCH64_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${TAGTRUTH_AARCH64_SYSROOT}/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_PATH} "")
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${TAGTRUTH_AARCH64_SYSROOT}")

# Tests run under user-mode QEMU; -L makes it take the dynamic loader and the shared
# libraries from the sysroot. ctest and gtest_discover_tests go through this emulator.
find_program(TAGTRUTH_QEMU_AARCH64 qemu-aarch64)
if(TAGTRUTH_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR "${TAGTRUTH_QEMU_AARCH64};-L;${TAGTRUTH_AARCH64_SYSROOT}")
endif()
