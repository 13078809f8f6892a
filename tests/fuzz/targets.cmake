# The fuzz targets, "NAME LIBRARIES..." (fuzz_NAME.cpp, seed corpus corpus/NAME/), each linking
# only the layer it feeds. Read by tests/CMakeLists.txt (corpus replay) and
# tests/fuzz/CMakeLists.txt (libFuzzer).
set(TAGTRUTH_FUZZ_TARGETS
  "calibration_store tagtruth::firmware"
  "config tagtruth::firmware"
  "detector tagtruth::firmware"
  "http tagtruth::firmware"
  "image_decode tagtruth::platform"
  "intrinsics tagtruth::firmware"
  "logs tagtruth::firmware"
  "telemetry tagtruth::core"
)
