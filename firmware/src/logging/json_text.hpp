// The one way the program writes JSON (the run metadata, compare, the live view's status
// and events, detect --json, calib show --json): nlohmann-json documents, turned into
// text here so every writer treats odd bytes and rounded figures alike.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace tagtruth::firmware {

// v rounded to decimals places as "%.*f" rounds it (the figure a reader sees, and short
// text); null when not finite, as JSON has no NaN or infinity.
[[nodiscard]] nlohmann::ordered_json jsonFixed(double v, int decimals);

// The document as text: compact (indent < 0) or indented. Bytes that are not UTF-8 (a
// file name, a device's name, an errno message) become U+FFFD instead of an exception.
[[nodiscard]] std::string jsonText(const nlohmann::ordered_json& j, int indent = -1);
[[nodiscard]] std::string jsonText(const nlohmann::json& j, int indent = -1);

}  // namespace tagtruth::firmware
