# platform: implementations of the HAL (Linux, replay, simulator, mocks).
file(GLOB_RECURSE TAGTRUTH_PLATFORM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(FILTER TAGTRUTH_PLATFORM_SOURCES EXCLUDE REGEX "/src/libcamera/")
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
if(LIBCAMERA_FOUND)
  file(GLOB TAGTRUTH_LIBCAMERA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/libcamera/*.cpp)
  list(APPEND TAGTRUTH_PLATFORM_SOURCES ${TAGTRUTH_LIBCAMERA_SOURCES})
endif()
add_library(tagtruth_platform STATIC ${TAGTRUTH_PLATFORM_SOURCES})
target_include_directories(tagtruth_platform PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(tagtruth_platform
  PUBLIC tagtruth::hal tagtruth::core tagtruth_options Threads::Threads
  PRIVATE tagtruth::posix PkgConfig::TURBOJPEG PNG::PNG ZLIB::ZLIB)
if(LIBCAMERA_FOUND)
  target_link_libraries(tagtruth_platform PRIVATE PkgConfig::LIBCAMERA)
  target_compile_definitions(tagtruth_platform PUBLIC TAGTRUTH_HAVE_LIBCAMERA=1)
endif()
add_library(tagtruth::platform ALIAS tagtruth_platform)
