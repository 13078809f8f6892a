// Whole-file reads for the small text files a user points the program at (configuration,
// camera intrinsics): a directory or a file over the cap is a clear error, so `--config
// some/dir` does not run on defaults and `--config /dev/zero` does not read until memory
// runs out (STYLE.md "Errors": every bad input gets a message naming what was wrong).
#pragma once

#include <cstddef>
#include <string>

namespace tagtruth::firmware {

// Far above any real configuration (a few KiB) or OpenCV/Kalibr YAML (a few KiB).
inline constexpr std::size_t kMaxTextFileBytes = 1024 * 1024;

// Reads path into text. False with "PATH: <what> is a directory" / "... larger than N
// bytes" / "cannot read <what>: <errno text>". what names the file's role in messages.
[[nodiscard]] bool readTextFile(const std::string& path, const char* what, std::size_t max_bytes,
                                std::string& text, std::string& error);

}  // namespace tagtruth::firmware
