cmake_minimum_required(VERSION 3.25)
project(tagtruth VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(TAGTRUTH_WERROR "Treat warnings as errors" OFF)
option(TAGTRUTH_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
option(TAGTRUTH_BUILD_TESTS "Build the tests" ON)
option(TAGTRUTH_BUILD_BENCH "Build the benchmarks" ON)
option(TAGTRUTH_BUILD_FUZZ "Build the libFuzzer targets (clang; tests/fuzz, scripts/fuzz.sh)" OFF)
# Unity builds: each target compiles its sources in batches of six per translation unit, so
# the Eigen, gtest and standard headers and their instantiations are compiled once a batch.
# It makes a fresh build about a third quicker (CI builds three times: sanitizers, release,
# aarch64). A source file's file-local helpers therefore need names no other file of its
# target uses; OFF builds every file on its own, to check that each includes what it uses.
option(TAGTRUTH_UNITY_BUILD "Compile each target's sources in unity batches" ON)
if(TAGTRUTH_UNITY_BUILD)
  set(CMAKE_UNITY_BUILD ON)
  set(CMAKE_UNITY_BUILD_BATCH_SIZE 6)
endif()

include(cmake/TagtruthOptions.cmake)

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(apriltag REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)

# Dependency direction (DESIGN.md): hal is a leaf, core depends on hal, platform on hal
# and core, firmware on all three. Each layer is one library target (tagtruth::hal,
# tagtruth::core, tagtruth::platform, tagtruth::firmware); warning and sanitizer flags
# (tagtruth_options) are linked PRIVATE, never passed on through usage requirements.
add_subdirectory(hal)
add_subdirectory(posix)
add_subdirectory(core)
add_subdirectory(platform)
add_subdirectory(firmware)

include(cmake/TagtruthPackaging.cmake)

if(TAGTRUTH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TAGTRUTH_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
