# Tests mirror the layers (DESIGN.md): tests/core links only tagtruth::core (and hal through
# it), tests/platform the platform layer (and the test-only simulated V4L2 driver),
# tests/firmware the program's library and the built program. One test executable per layer
# (fewer links, the sanitizer build's slowest step); ctest still lists and runs every test
# on its own (gtest_discover_tests), with the labels unit, e2e, alloc and fuzz.
# Sources one a line, sorted, per folder.
find_package(GTest REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
include(GoogleTest)

set(TAGTRUTH_TEST_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/testdata" CACHE PATH
    "Folder of shared test photographs (tests skip when it is absent)")

# Where tests find the source tree (scripts, clients, README), the shared photographs and
# a scratch folder in the build tree. Definitions only, no code.
add_library(tagtruth_test_paths INTERFACE)
target_compile_definitions(tagtruth_test_paths INTERFACE
  TAGTRUTH_TEST_DATA_DIR="${TAGTRUTH_TEST_DATA_DIR}"
  TAGTRUTH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  TAGTRUTH_BINARY_DIR="${PROJECT_BINARY_DIR}")

# The built program as a child process (tests/support/tagtruth_process.hpp), for the CLI
# tests: its path from the target, started through the emulator when cross-compiling.
# A test executable that uses it depends on the tagtruth target (tagtruth_add_cli_user).
add_library(tagtruth_test_process STATIC support/tagtruth_process.cpp)
target_include_directories(tagtruth_test_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
string(JOIN "|" TAGTRUTH_TEST_EMULATOR ${CMAKE_CROSSCOMPILING_EMULATOR})
target_compile_definitions(tagtruth_test_process PRIVATE
  TAGTRUTH_EXE="$<TARGET_FILE:tagtruth>"
  TAGTRUTH_EMULATOR="${TAGTRUTH_TEST_EMULATOR}")
target_link_libraries(tagtruth_test_process PRIVATE tagtruth_options)
add_dependencies(tagtruth_test_process tagtruth)
function(tagtruth_add_cli_user target)
  target_link_libraries(${target} PRIVATE tagtruth_test_process)
  add_dependencies(${target} tagtruth)
endfunction()

# A scratch folder removed with its contents (tests/support/temp_dir.hpp): any layer.
add_library(tagtruth_test_temp_dir STATIC support/temp_dir.cpp)
target_include_directories(tagtruth_test_temp_dir PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(tagtruth_test_temp_dir PRIVATE tagtruth_options)

# A shell command's exit code and output, and the program run through the shell
# (tests/support/shell.hpp), for the CLI tests.
add_library(tagtruth_test_shell STATIC support/shell.cpp)
target_include_directories(tagtruth_test_shell PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(tagtruth_test_shell PRIVATE tagtruth_options tagtruth_test_process)

# The heap allocation counter (tests/support/alloc_counter.hpp): only for tests/alloc.
add_library(tagtruth_test_alloc_counter STATIC support/alloc_counter.cpp)
target_include_directories(tagtruth_test_alloc_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(tagtruth_test_alloc_counter PRIVATE tagtruth_options)

# What each stage of scripts/test.sh builds: tests_unit (the unit tests and the fuzz corpus
# replay: the sanitizer stage and the cross stage), tests_release (e2e, alloc, benchmarks).
add_custom_target(tests_unit)
add_custom_target(tests_release)
# With TAGTRUTH_UNITY_BUILD (the top-level CMakeLists.txt) a test file's helpers need names
# no other file of the same executable uses; shared ones go to tests/support. A unit-test
# executable's tests carry its name as their label (unit_core, unit_platform,
# unit_firmware), so that `ctest -L unit` runs them all and the cross stage can pick
# layers (scripts/cross-aarch64.sh).
function(tagtruth_add_gtest target label timeout)
  add_executable(${target} ${ARGN})
  set(labels ${label})
  if(label STREQUAL "unit")
    add_dependencies(tests_unit ${target})
    set(labels ${target})
  else()
    add_dependencies(tests_release ${target})
  endif()
  target_link_libraries(${target} PRIVATE tagtruth_options tagtruth_test_paths GTest::gtest_main)
  gtest_discover_tests(${target} PROPERTIES LABELS ${labels} TIMEOUT ${timeout}
                       DISCOVERY_TIMEOUT 120)
endfunction()

# --- unit tests, one executable per layer -------------------------------------------------
tagtruth_add_gtest(unit_core unit 300
  core/test_attitude_ekf.cpp
  core/test_body_pose.cpp
  core/test_calibration_record.cpp
  core/test_camera_model.cpp
  core/test_cobs.cpp
  core/test_carried_error.cpp
  core/test_corner_modes.cpp
  core/test_corner_noise.cpp
  core/test_crc32.cpp
  core/test_edge_refine.cpp
  core/test_ekf_trajectory.cpp
  core/test_extrinsic_calibration.cpp
  core/test_filter_consistency.cpp
  core/test_mavlink.cpp
  core/test_mavlink_node.cpp
  core/test_model_mixture.cpp
  core/test_outlier_gate.cpp
  core/test_pivot_estimator.cpp
  core/test_pivot_prior.cpp
  core/test_rigid_body_model.cpp
  core/test_rolling_shutter.cpp
  core/test_rotation.cpp
  core/test_spsc_queue.cpp
  core/test_tag_pose.cpp
  core/test_tag_projection.cpp
  core/test_telemetry_packet.cpp
)
# zlib: the reference CRC-32 that core/wire/crc32 is checked against (test_crc32.cpp).
target_link_libraries(unit_core PRIVATE tagtruth::core ZLIB::ZLIB)

tagtruth_add_gtest(unit_platform unit 300
  platform/test_flash_file.cpp
  platform/test_flash_ram.cpp
  platform/test_realtime.cpp
  platform/test_record_store.cpp
  platform/test_replay_camera.cpp
  platform/test_serial_port.cpp
  platform/test_sim_camera.cpp
  platform/test_sim_motion.cpp
  platform/test_sim_render.cpp
  platform/test_sim_scenario.cpp
  platform/test_threaded_camera.cpp
  platform/test_udp_link.cpp
  platform/test_v4l2_camera.cpp
)
target_link_libraries(unit_platform PRIVATE tagtruth::platform tagtruth::platform_mock
                      tagtruth_test_temp_dir
                      apriltag::apriltag PkgConfig::TURBOJPEG PNG::PNG)

tagtruth_add_gtest(unit_firmware unit 300
  firmware/test_args.cpp
  firmware/test_attitude_compare.cpp
  firmware/test_avi_writer.cpp
  firmware/test_calib_cli.cpp
  firmware/test_calibration_procedure.cpp
  firmware/test_calibration_resolve.cpp
  firmware/test_cameras_cmd.cpp
  firmware/test_cli_errors.cpp
  firmware/test_config.cpp
  firmware/test_csv_log.cpp
  firmware/test_detect_nasa.cpp
  firmware/test_detector.cpp
  firmware/test_example_config.cpp
  firmware/test_fixed_lag_smoother.cpp
  firmware/test_frame_tap.cpp
  firmware/test_intrinsics_import.cpp
  firmware/test_json_text.cpp
  firmware/test_listen.cpp
  firmware/test_liveview_http.cpp
  firmware/test_output_set.cpp
  firmware/test_output_set_fakes.cpp
  firmware/test_pipeline_latency.cpp
  firmware/test_pipeline_pivot.cpp
  firmware/test_pipeline_time.cpp
  firmware/test_raw_recorder.cpp
  firmware/test_raw_recorder_replay.cpp
  firmware/test_report.cpp
  firmware/test_run_smoother.cpp
  firmware/test_stored_pivot.cpp
  firmware/test_system.cpp
  firmware/test_systemd_notify.cpp
  firmware/test_tag_tracker.cpp
  firmware/test_time_offset.cpp
  firmware/test_toml_fields.cpp
  firmware/test_version.cpp
  firmware/test_wall_clock_mapping.cpp
  firmware/test_write_all.cpp
  support/fake_links.cpp
)
target_link_libraries(unit_firmware PRIVATE tagtruth::firmware tagtruth::platform_mock
                      tagtruth::posix tagtruth_test_temp_dir tagtruth_test_shell
                      apriltag::apriltag nlohmann_json::nlohmann_json)
tagtruth_add_cli_user(unit_firmware)

# The include rule between the layers, on the sources (scripts/check-layers.sh): hal
# interfaces only, core no OS or platform header, platform no firmware header, platform
# headers in firmware only in the composition root.
add_test(NAME Layers.IncludeRule COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check-layers.sh
                                         ${PROJECT_SOURCE_DIR})
set_tests_properties(Layers.IncludeRule PROPERTIES LABELS unit TIMEOUT 60)

# --- end-to-end tests: the program as a user runs it ----------------------------------------
tagtruth_add_gtest(e2e e2e 1200
  e2e/test_bad_inputs.cpp
  e2e/test_browser.cpp
  e2e/test_calibrate_e2e.cpp
  e2e/test_clients_e2e.cpp
  e2e/test_compare_e2e.cpp
  e2e/test_outputs_e2e.cpp
  e2e/test_replay_e2e.cpp
  e2e/test_run_cli.cpp
  e2e/test_sim_accuracy.cpp
  e2e/test_soak.cpp
)
target_link_libraries(e2e PRIVATE tagtruth::firmware tagtruth::platform_mock
                      tagtruth_test_temp_dir tagtruth_test_shell nlohmann_json::nlohmann_json)
tagtruth_add_cli_user(e2e)

# --- allocation-counting tests ---------------------------------------------------------------
# They replace malloc/operator new, which the address sanitizer also does: built only in the
# non-sanitized build. One executable each: the counter sees the whole process.
if(NOT TAGTRUTH_SANITIZE)
  foreach(entry
      "capture tagtruth::platform tagtruth::platform_mock"
      "ekf tagtruth::core"
      "loop tagtruth::firmware"
      "pose tagtruth::core"
      "send tagtruth::firmware")
    string(REPLACE " " ";" parts "${entry}")
    list(POP_FRONT parts name)
    tagtruth_add_gtest(alloc_${name} alloc 600 alloc/test_${name}_alloc.cpp)
    target_link_libraries(alloc_${name} PRIVATE tagtruth_test_alloc_counter ${parts})
  endforeach()
endif()

# --- benchmarks (built, not run by the test command) ----------------------------------------
if(TAGTRUTH_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  foreach(entry
      "corner_errors tagtruth::firmware"
      "ekf tagtruth::core"
      "filter_mc tagtruth::firmware"
      "liveview tagtruth::firmware tagtruth::posix"
      "pivot_timing tagtruth::firmware"
      "pose tagtruth::core"
      "pose_bias tagtruth::firmware"
      "scene_corners tagtruth::firmware"
      "smoother tagtruth::firmware"
      "replay tagtruth::firmware apriltag::apriltag"
      "sim tagtruth::platform"
      "time_offset tagtruth::firmware"
      "tracking tagtruth::firmware apriltag::apriltag")
    string(REPLACE " " ";" parts "${entry}")
    list(POP_FRONT parts name)
    add_executable(bench_${name} bench/bench_${name}.cpp)
    target_link_libraries(bench_${name} PRIVATE tagtruth_options tagtruth_test_paths
                          benchmark::benchmark ${parts})
    add_dependencies(tests_release bench_${name})
  endforeach()
endif()

# --- the fuzz targets' seed corpus, replayed by the ordinary compiler -----------------------
# (tests/fuzz/replay_main.cpp; the fuzzing itself is clang's, tests/fuzz/CMakeLists.txt and
# scripts/fuzz.sh): fuzz_replay_NAME, label fuzz. The layer each target links is listed in
# tests/fuzz/targets.cmake.
if(NOT TAGTRUTH_BUILD_FUZZ)
  include(${PROJECT_SOURCE_DIR}/tests/fuzz/targets.cmake)
  foreach(entry ${TAGTRUTH_FUZZ_TARGETS})
    string(REPLACE " " ";" parts "${entry}")
    list(POP_FRONT parts name)
    add_executable(fuzz_replay_${name} fuzz/fuzz_${name}.cpp fuzz/replay_main.cpp)
    add_dependencies(tests_unit fuzz_replay_${name})
    target_link_libraries(fuzz_replay_${name} PRIVATE tagtruth_options ${parts})
    add_test(NAME FuzzCorpus.${name}
             COMMAND fuzz_replay_${name} ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus/${name})
    set_tests_properties(FuzzCorpus.${name} PROPERTIES LABELS fuzz TIMEOUT 300)
    # The live view's threads hold allocations across inputs (as in scripts/fuzz.sh).
    if(name STREQUAL "http")
      set_tests_properties(FuzzCorpus.${name} PROPERTIES ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
    endif()
  endforeach()
endif()
