# posix: tiny header-only helpers over POSIX calls, shared by platform/ (flash files, MTD)
# and firmware/ (recordings, which write their own files). Not the HAL (no interface to
# implement) and not platform/ (firmware must not include platform headers), not core/
# (no OS headers there).
add_library(tagtruth_posix INTERFACE)
target_include_directories(tagtruth_posix INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(tagtruth::posix ALIAS tagtruth_posix)
