// The run metadata (LOG.csv.json, run_metadata.hpp) as an HTML section of
// `tagtruth report`.
#pragma once

#include <string>

namespace tagtruth::firmware {

// "" when the file is absent. A file that is not valid JSON gives a section saying so
// (the report of the log itself still stands).
[[nodiscard]] std::string runMetadataHtml(const std::string& metadata_path);

}  // namespace tagtruth::firmware
