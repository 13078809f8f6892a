# libFuzzer targets (clang only): -DTAGTRUTH_BUILD_FUZZ=ON with CC=clang CXX=clang++, which
# also instruments every project library for coverage (cmake/TagtruthOptions.cmake).
# scripts/fuzz.sh builds them, runs the short smoke (scripts/test.sh) or long runs.
# Each target is fuzz_NAME.cpp; its seed corpus is corpus/NAME/.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "TAGTRUTH_BUILD_FUZZ needs clang (libFuzzer): CC=clang CXX=clang++")
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/targets.cmake)
foreach(entry ${TAGTRUTH_FUZZ_TARGETS})
  string(REPLACE " " ";" parts "${entry}")
  list(POP_FRONT parts name)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE tagtruth_options ${parts})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
