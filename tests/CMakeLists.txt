find_package(GTest REQUIRED)
include(GoogleTest)

set(TAGTRUTH_TEST_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/testdata" CACHE PATH
    "Folder of shared test photographs (tests skip when it is absent)")

# tests/support: helpers shared by tests (allocation counter lives apart, see below).
file(GLOB TAGTRUTH_TEST_SUPPORT CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
list(FILTER TAGTRUTH_TEST_SUPPORT EXCLUDE REGEX "alloc_counter\\.cpp$")
add_library(tagtruth_test_support STATIC ${TAGTRUTH_TEST_SUPPORT} ${CMAKE_CURRENT_SOURCE_DIR}/support/empty.cpp)
target_include_directories(tagtruth_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(tagtruth_test_support PUBLIC tagtruth::firmware tagtruth::posix GTest::gtest)
target_compile_definitions(tagtruth_test_support PUBLIC
  TAGTRUTH_TEST_DATA_DIR="${TAGTRUTH_TEST_DATA_DIR}"
  TAGTRUTH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  TAGTRUTH_BINARY_DIR="${PROJECT_BINARY_DIR}")

# One executable per test file: tests/unit/test_NAME.cpp -> unit_NAME, tests/e2e -> e2e_NAME.
function(tagtruth_add_gtest_dir dir prefix label timeout)
  file(GLOB files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/test_*.cpp)
  foreach(f ${files})
    get_filename_component(stem ${f} NAME_WE)
    string(REPLACE "test_" "" name ${stem})
    set(target ${prefix}_${name})
    add_executable(${target} ${f})
    target_link_libraries(${target} PRIVATE tagtruth_test_support GTest::gtest_main GTest::gmock)
    gtest_discover_tests(${target} PROPERTIES LABELS ${label} TIMEOUT ${timeout}
                         DISCOVERY_TIMEOUT 60)
  endforeach()
endfunction()

tagtruth_add_gtest_dir(unit unit unit 300)
tagtruth_add_gtest_dir(e2e e2e e2e 1200)

# Allocation-counting tests replace malloc/operator new, which the address sanitizer
# also does: they are built only in the non-sanitized build.
if(NOT TAGTRUTH_SANITIZE)
  file(GLOB alloc_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/alloc/test_*.cpp)
  foreach(f ${alloc_files})
    get_filename_component(stem ${f} NAME_WE)
    string(REPLACE "test_" "" name ${stem})
    add_executable(alloc_${name} ${f} ${CMAKE_CURRENT_SOURCE_DIR}/support/alloc_counter.cpp)
    target_link_libraries(alloc_${name} PRIVATE tagtruth_test_support GTest::gtest_main)
    gtest_discover_tests(alloc_${name} PROPERTIES LABELS alloc TIMEOUT 600 DISCOVERY_TIMEOUT 60)
  endforeach()
endif()

if(TAGTRUTH_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  file(GLOB bench_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_*.cpp)
  foreach(f ${bench_files})
    get_filename_component(name ${f} NAME_WE)
    add_executable(${name} ${f})
    target_link_libraries(${name} PRIVATE tagtruth_test_support benchmark::benchmark)
  endforeach()
endif()

# The fuzz targets' seed corpus replayed by the ordinary compiler (tests/fuzz/replay_main.cpp;
# the fuzzing itself is clang's, scripts/fuzz.sh): fuzz_replay_NAME, label fuzz.
if(NOT TAGTRUTH_BUILD_FUZZ)
  file(GLOB fuzz_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_*.cpp)
  foreach(f ${fuzz_files})
    get_filename_component(stem ${f} NAME_WE)
    string(REPLACE "fuzz_" "" name ${stem})
    add_executable(fuzz_replay_${name} ${f} ${PROJECT_SOURCE_DIR}/tests/fuzz/replay_main.cpp)
    target_include_directories(fuzz_replay_${name} PRIVATE ${PROJECT_SOURCE_DIR}/firmware/src)
    target_link_libraries(fuzz_replay_${name} PRIVATE tagtruth::firmware tagtruth_options)
    add_test(NAME FuzzCorpus.${name}
             COMMAND fuzz_replay_${name} ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus/${name})
    set_tests_properties(FuzzCorpus.${name} PROPERTIES LABELS fuzz TIMEOUT 300)
    # The live view's threads hold allocations across inputs (as in scripts/fuzz.sh).
    if(name STREQUAL "http")
      set_tests_properties(FuzzCorpus.${name} PROPERTIES ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
    endif()
  endforeach()
endif()
