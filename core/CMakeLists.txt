# core: pure algorithms. No OS headers, no I/O, no heap after construction.
file(GLOB_RECURSE TAGTRUTH_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(tagtruth_core STATIC ${TAGTRUTH_CORE_SOURCES})
target_include_directories(tagtruth_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(tagtruth_core PUBLIC Eigen3::Eigen apriltag::apriltag tagtruth_options tagtruth::hal)
add_library(tagtruth::core ALIAS tagtruth_core)
