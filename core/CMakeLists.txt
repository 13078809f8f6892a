# core: pure algorithms. No OS headers, no I/O, no heap after construction.
# Sources by concern, one a line, sorted.
add_library(tagtruth_core STATIC
  src/calibration/extrinsic_calibration.cpp
  src/estimation/attitude_ekf.cpp
  src/estimation/carried_error.cpp
  src/estimation/mm_euler_attitude.cpp
  src/estimation/multi_model_ekf.cpp
  src/estimation/outlier_gate.cpp
  src/estimation/pivot_estimator.cpp
  src/estimation/pivot_prior.cpp
  src/estimation/rigid_body_model.cpp
  src/estimation/rts_smoother.cpp
  src/geometry/camera_model.cpp
  src/geometry/rolling_shutter.cpp
  src/geometry/rotation.cpp
  src/geometry/tag_projection.cpp
  src/storage/calibration_record.cpp
  src/storage/flash_record_store.cpp
  src/vision/body_pose.cpp
  src/vision/corner_modes.cpp
  src/vision/corner_noise.cpp
  src/vision/edge_refine.cpp
  src/vision/tag_pose.cpp
  src/wire/cobs.cpp
  src/wire/crc32.cpp
  src/wire/mavlink.cpp
  src/wire/telemetry_packet.cpp
)
target_include_directories(tagtruth_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Eigen is in core's public headers; apriltag (edge_refine.cpp) is not.
target_link_libraries(tagtruth_core
  PUBLIC tagtruth::hal Eigen3::Eigen
  PRIVATE tagtruth_options apriltag::apriltag)
add_library(tagtruth::core ALIAS tagtruth_core)
