# firmware: the tagtruth program. Everything but main() is a library so tests can drive it.
file(GLOB_RECURSE TAGTRUTH_FIRMWARE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM TAGTRUTH_FIRMWARE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/app/main.cpp)
# Live view HTTP server: Debian's cpp-httplib 0.11.4 is a shared library (DESIGN.md).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(tagtruth_firmware STATIC ${TAGTRUTH_FIRMWARE_SOURCES})
target_include_directories(tagtruth_firmware PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(tagtruth_firmware
  PUBLIC tagtruth::platform tagtruth::core tagtruth::hal tagtruth_options
         PkgConfig::TOMLPP apriltag::apriltag Threads::Threads
  PRIVATE tagtruth::posix PkgConfig::TURBOJPEG ZLIB::ZLIB PkgConfig::HTTPLIB)
add_library(tagtruth::firmware ALIAS tagtruth_firmware)
# JSON (compare's output, the run metadata beside each CSV log): Debian's
# nlohmann-json3-dev, header-only.
find_package(nlohmann_json 3.10 REQUIRED)
target_link_libraries(tagtruth_firmware PRIVATE nlohmann_json::nlohmann_json)

add_executable(tagtruth ${CMAKE_CURRENT_SOURCE_DIR}/src/app/main.cpp)
target_link_libraries(tagtruth PRIVATE tagtruth::firmware)

# YAML (camera intrinsics import: ROS camera_info and OpenCV calibration files).
find_package(yaml-cpp QUIET)
if(TARGET yaml-cpp)
  target_link_libraries(tagtruth_firmware PRIVATE yaml-cpp)
else()
  # Debian's libyaml-cpp-dev is not Multi-Arch: installing its arm64 build (for cross
  # builds) removes the host's CMake files, while the headers and the host's runtime
  # library stay. Link those directly then.
  find_path(TAGTRUTH_YAMLCPP_INCLUDE_DIR yaml-cpp/yaml.h REQUIRED)
  find_library(TAGTRUTH_YAMLCPP_LIBRARY NAMES yaml-cpp libyaml-cpp.so.0.7 REQUIRED)
  target_include_directories(tagtruth_firmware PRIVATE ${TAGTRUTH_YAMLCPP_INCLUDE_DIR})
  target_link_libraries(tagtruth_firmware PRIVATE ${TAGTRUTH_YAMLCPP_LIBRARY})
endif()
# The version (--version, the run metadata, calibration records): one generated header.
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/version.hpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/generated/tagtruth/version.hpp @ONLY)
target_include_directories(tagtruth_firmware PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/generated)
