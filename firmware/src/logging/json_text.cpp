#include "logging/json_text.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace tagtruth::firmware {

nlohmann::ordered_json jsonFixed(double v, int decimals) {
  if (!std::isfinite(v)) return nullptr;
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return std::strtod(buf, nullptr);  // the double nearest that text: it prints as it
}

std::string jsonText(const nlohmann::ordered_json& j, int indent) {
  return j.dump(indent, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
}

std::string jsonText(const nlohmann::json& j, int indent) {
  return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace tagtruth::firmware
