# Project-wide compile options, applied to every target through this interface library.
add_library(tagtruth_options INTERFACE)
target_compile_options(tagtruth_options INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  # GCC 12 false positives at -O2/-O3: -Wrestrict inside libstdc++'s std::string
  # (GCC bug 105329) and -Wformat-truncation on snprintf calls whose truncation is the
  # intended, bounded behaviour of our fixed buffers.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict -Wno-format-truncation>
  $<$<BOOL:${TAGTRUTH_WERROR}>:-Werror>)

add_library(tagtruth_sanitize INTERFACE)
if(TAGTRUTH_SANITIZE)
  target_compile_options(tagtruth_sanitize INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(tagtruth_sanitize INTERFACE -fsanitize=address,undefined)
endif()
# The fuzz build: every project library carries libFuzzer's coverage instrumentation
# (the fuzz targets themselves link -fsanitize=fuzzer, tests/fuzz/CMakeLists.txt).
if(TAGTRUTH_BUILD_FUZZ)
  target_compile_options(tagtruth_sanitize INTERFACE -fsanitize=fuzzer-no-link)
endif()
target_link_libraries(tagtruth_options INTERFACE tagtruth_sanitize)
