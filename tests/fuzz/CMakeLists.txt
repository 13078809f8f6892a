# libFuzzer targets (clang only): -DTAGTRUTH_BUILD_FUZZ=ON with CC=clang CXX=clang++, which
# also instruments every project library for coverage (cmake/TagtruthOptions.cmake).
# scripts/fuzz.sh builds them, runs the short smoke (scripts/test.sh) or long runs.
# Each target is fuzz_NAME.cpp; its seed corpus is corpus/NAME/.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "TAGTRUTH_BUILD_FUZZ needs clang (libFuzzer): CC=clang CXX=clang++")
endif()
file(GLOB fuzz_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(f ${fuzz_files})
  get_filename_component(name ${f} NAME_WE)
  add_executable(${name} ${f})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/firmware/src)
  target_link_libraries(${name} PRIVATE tagtruth::firmware tagtruth_options)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
