# platform: implementations of the HAL (Linux, replay, simulator, flash).
# Sources by folder, one a line, sorted.
add_library(tagtruth_platform STATIC
  src/flash/file_flash.cpp
  src/flash/mtd_flash.cpp
  src/flash/ram_flash.cpp
  src/linux/device_list.cpp
  src/linux/realtime.cpp
  src/linux/serial_port.cpp
  src/linux/system_clock.cpp
  src/linux/threaded_camera.cpp
  src/linux/udp_link.cpp
  src/linux/v4l2_camera.cpp
  src/linux/v4l2_io.cpp
  src/replay/image_decode.cpp
  src/replay/replay_camera.cpp
  src/sim/motion_profile.cpp
  src/sim/scenario.cpp
  src/sim/sim_camera.cpp
  src/sim/tag_renderer.cpp
)
target_include_directories(tagtruth_platform PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(tagtruth_platform
  PUBLIC tagtruth::hal tagtruth::core Threads::Threads
  PRIVATE tagtruth_options tagtruth::posix apriltag::apriltag PkgConfig::TURBOJPEG PNG::PNG)
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
if(LIBCAMERA_FOUND)
  target_sources(tagtruth_platform PRIVATE src/libcamera/libcamera_camera.cpp)
  target_link_libraries(tagtruth_platform PRIVATE PkgConfig::LIBCAMERA)
  target_compile_definitions(tagtruth_platform PUBLIC TAGTRUTH_HAVE_LIBCAMERA=1)
endif()
add_library(tagtruth::platform ALIAS tagtruth_platform)

# The simulated V4L2 driver (platform/mock: an in-process stand-in for the kernel's
# ioctl/mmap/poll behind platform/linux/v4l2_io.hpp): tests only, with its own include
# folder, never linked into the program.
if(TAGTRUTH_BUILD_TESTS)
  add_library(tagtruth_platform_mock STATIC
    mock/src/sim_v4l2_driver.cpp
  )
  target_include_directories(tagtruth_platform_mock PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/mock/include)
  target_link_libraries(tagtruth_platform_mock
    PUBLIC tagtruth::platform
    PRIVATE tagtruth_options PkgConfig::TURBOJPEG)
  add_library(tagtruth::platform_mock ALIAS tagtruth_platform_mock)
endif()
