# firmware: the tagtruth program. Everything but main() is a library so tests can drive it.
# Sources by feature, one a line, sorted.
add_library(tagtruth_firmware STATIC
  src/app/args.cpp
  src/app/commands.cpp
  src/app/output_links.cpp
  src/app/run_session.cpp
  src/app/system.cpp
  src/app/system_camera.cpp
  src/app/system_config.cpp
  src/app/system_flash.cpp
  src/app/systemd_notify.cpp
  src/calibration/calibration_resolve.cpp
  src/calibration/calibration_store_access.cpp
  src/calibration/procedure.cpp
  src/calibration/stored_pivot.cpp
  src/commands/cmd_calib.cpp
  src/commands/cmd_calibrate.cpp
  src/commands/cmd_cameras.cpp
  src/commands/cmd_compare.cpp
  src/commands/cmd_detect.cpp
  src/commands/cmd_listen.cpp
  src/commands/cmd_replay.cpp
  src/commands/cmd_report.cpp
  src/commands/cmd_run.cpp
  src/compare/attitude_compare.cpp
  src/compare/compare_report.cpp
  src/compare/estimate_log.cpp
  src/compare/time_offset.cpp
  src/config/bounded_file.cpp
  src/config/config.cpp
  src/config/intrinsics_import.cpp
  src/config/toml_fields.cpp
  src/detection/decimation.cpp
  src/detection/detector.cpp
  src/detection/roi_workers.cpp
  src/detection/tag_tracker.cpp
  src/liveview/control_socket.cpp
  src/liveview/frame_tap.cpp
  src/liveview/http_gate.cpp
  src/liveview/live_page.cpp
  src/liveview/live_view.cpp
  src/logging/csv_log_writer.cpp
  src/logging/json_text.cpp
  src/logging/run_metadata.cpp
  src/loop/pipeline.cpp
  src/outputs/output_set.cpp
  src/recording/avi_writer.cpp
  src/recording/bitmap_font.cpp
  src/recording/jpeg_codec.cpp
  src/recording/overlay.cpp
  src/recording/raw_recorder.cpp
  src/recording/video_recorder.cpp
  src/report/csv_log_reader.cpp
  src/report/report_html.cpp
  src/report/run_metadata_view.cpp
  src/report/svg_plot.cpp
  src/smoothing/fixed_lag_smoother.cpp
  src/smoothing/run_smoother.cpp
  src/timebase/wall_clock_mapping.cpp
)
# The firmware's headers sit beside its sources, by feature ("config/config.hpp").
target_include_directories(tagtruth_firmware PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(tagtruth_firmware
  PUBLIC tagtruth::platform tagtruth::core tagtruth::hal Threads::Threads
  PRIVATE tagtruth_options tagtruth::posix apriltag::apriltag PkgConfig::TOMLPP
          PkgConfig::TURBOJPEG)
add_library(tagtruth::firmware ALIAS tagtruth_firmware)
# Live view HTTP server: Debian's cpp-httplib 0.11.4 is a shared library (DESIGN.md).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
target_link_libraries(tagtruth_firmware PRIVATE PkgConfig::HTTPLIB)
# JSON (compare's output, the run metadata beside each CSV log): Debian's
# nlohmann-json3-dev, header-only.
find_package(nlohmann_json 3.10 REQUIRED)
target_link_libraries(tagtruth_firmware PRIVATE nlohmann_json::nlohmann_json)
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

add_executable(tagtruth src/app/main.cpp)
target_link_libraries(tagtruth PRIVATE tagtruth::firmware tagtruth_options)
