#include "config/toml_fields.hpp"

#include <cstdio>
#include <sstream>

namespace tagtruth::firmware::toml_fields {

std::string describe(const toml::node& node) {
  if (const auto* s = node.as_string()) return "\"" + s->get() + "\"";
  if (const auto* i = node.as_integer()) return std::to_string(i->get());
  if (const auto* f = node.as_floating_point()) {
    std::ostringstream o;
    o << f->get();
    return o.str();
  }
  if (const auto* b = node.as_boolean()) return b->get() ? "true" : "false";
  if (node.is_array()) return "an array";
  if (node.is_table()) return "a table";
  return "a date/time";
}

int lineOf(const toml::node& node) {
  return static_cast<int>(node.source().begin.line);
}

std::string fmt(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

std::string rangeText(const char* what, double min, bool min_inclusive, double max) {
  std::string s = what;
  if (std::isfinite(min) && std::isfinite(max)) {
    s += " in " + fmt(min) + ".." + fmt(max);
    if (!min_inclusive) s += " (exclusive of " + fmt(min) + ")";
  } else if (std::isfinite(min)) {
    s += std::string(min_inclusive ? " >= " : " > ") + fmt(min);
  }
  return s;
}

std::optional<double> finiteNumber(const toml::node& node) {
  if (!node.is_number()) return std::nullopt;
  const double v = node.value<double>().value_or(NAN);
  if (!std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<std::int64_t> integerIn(const toml::node& node, std::int64_t lo, std::int64_t hi) {
  const auto* i = node.as_integer();
  if (i == nullptr || i->get() < lo || i->get() > hi) return std::nullopt;
  return i->get();
}

const toml::key* unknownKey(const toml::table& tbl, std::initializer_list<const char*> allowed) {
  for (auto&& [key, node] : tbl) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || key.str() == a;
    if (!ok) return &key;
  }
  return nullptr;
}

void TomlErrors::fail(int line, const std::string& where, const std::string& what) {
  if (failed()) return;
  error_ = path_ + ":" + std::to_string(line) + ": " + where + ": " + what;
}

bool TomlErrors::fail(const toml::node* node, const std::string& where, const std::string& what) {
  if (failed()) return false;
  const int line = node != nullptr ? lineOf(*node) : 0;
  error_ =
      path_ + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " + where + ": " + what;
  return false;
}

void TomlErrors::failValue(const toml::node& node, const std::string& where,
                           const std::string& expected) {
  fail(lineOf(node), where, "expected " + expected + ", got " + describe(node));
}

void TomlFieldReader::checkKeys(const toml::table& tbl, const std::string& section,
                                std::initializer_list<const char*> allowed) {
  const toml::key* key = unknownKey(tbl, allowed);
  if (key == nullptr) return;
  std::string list;
  for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
  fail(static_cast<int>(key->source().begin.line), section,
       "unknown key '" + std::string(key->str()) + "' (known: " + list + ")");
}

bool TomlFieldReader::number(const toml::table& tbl, const std::string& section, const char* key,
                             double& out, double min, bool min_inclusive, double max,
                             const char* expectation) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  const std::string where = section + " " + key;
  const std::string expected =
      expectation ? expectation : rangeText("a number", min, min_inclusive, max);
  const std::optional<double> v = finiteNumber(*n);
  if (!v || (min_inclusive ? *v < min : *v <= min) || *v > max) {
    failValue(*n, where, expected);
    return false;
  }
  out = *v;
  return true;
}

bool TomlFieldReader::integer(const toml::table& tbl, const std::string& section, const char* key,
                              int& out, long long min, long long max) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  const std::string where = section + " " + key;
  std::string expected = "an integer";
  if (max == (1LL << 31) - 1) {
    expected += " >= " + std::to_string(min);
  } else {
    expected += " in " + std::to_string(min) + ".." + std::to_string(max);
  }
  const std::optional<std::int64_t> i = integerIn(*n, min, max);
  if (!i) {
    failValue(*n, where, expected);
    return false;
  }
  out = static_cast<int>(*i);
  return true;
}

bool TomlFieldReader::boolean(const toml::table& tbl, const std::string& section, const char* key,
                              bool& out) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  const auto* b = n->as_boolean();
  if (b == nullptr) {
    failValue(*n, section + " " + key, "true or false");
    return false;
  }
  out = b->get();
  return true;
}

bool TomlFieldReader::string(const toml::table& tbl, const std::string& section, const char* key,
                             std::string& out, bool allow_empty) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  const auto* s = n->as_string();
  if (s == nullptr || (!allow_empty && s->get().empty())) {
    failValue(*n, section + " " + key, allow_empty ? "a string" : "a non-empty string");
    return false;
  }
  out = s->get();
  return true;
}

bool TomlFieldReader::choice(const toml::table& tbl, const std::string& section, const char* key,
                             const char* first, const char* second, bool& is_first) {
  std::string word;
  if (!string(tbl, section, key, word)) return false;
  if (word != first && word != second) {
    failValue(*tbl.get(key), section + " " + key,
              "\"" + std::string(first) + "\" or \"" + second + "\"");
    return false;
  }
  is_first = word == first;
  return true;
}

bool TomlFieldReader::vec3(const toml::table& tbl, const std::string& section, const char* key,
                           core::Vec3& out, double min, bool min_inclusive) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  if (n->is_number()) {
    double v = 0.0;
    if (!number(
            tbl, section, key, v, min, min_inclusive, INFINITY,
            (rangeText("a number", min, min_inclusive, INFINITY) + " or an array of 3").c_str()))
      return false;
    out = core::Vec3::Constant(v);
    return true;
  }
  std::array<double, 3> a{};
  if (!numbers<3>(tbl, section, key, a, min, min_inclusive)) return false;
  out = core::Vec3(a[0], a[1], a[2]);
  return true;
}

bool TomlFieldReader::rotation(const toml::table& tbl, const std::string& section, const char* key,
                               core::Mat3& out) {
  core::Mat3 R;
  if (!squareMatrix<3>(tbl, section, key, R)) return false;
  const toml::node* n = tbl.get(key);
  const std::string where = section + " " + key;
  const double ortho = (R * R.transpose() - core::Mat3::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  if (ortho > kRotationTolerance || std::abs(det - 1.0) > kRotationTolerance) {
    char msg[160];
    std::snprintf(msg, sizeof(msg),
                  "not a rotation matrix (max |R R^T - I| = %.3g, det = %.4g; rows must be "
                  "orthonormal within %.0e and det = +1)",
                  ortho, det, kRotationTolerance);
    fail(lineOf(*n), where, msg);
    return false;
  }
  out = core::orthonormalize(R);
  return true;
}

const toml::table* TomlFieldReader::table(const toml::table& root, const char* key) {
  const toml::node* n = root.get(key);
  if (n == nullptr) return nullptr;
  if (!n->is_table()) {
    failValue(*n, std::string("[") + key + "]", "a table ([" + std::string(key) + "])");
    return nullptr;
  }
  return n->as_table();
}

const toml::array* TomlFieldReader::tableArray(const toml::table& root, const char* key,
                                               const std::string& section) {
  const toml::node* n = root.get(key);
  if (n == nullptr) return nullptr;
  const auto* a = n->as_array();
  if (a == nullptr || !a->is_array_of_tables()) {
    failValue(*n, section, "an array of tables (" + section + ")");
    return nullptr;
  }
  return a;
}

}  // namespace tagtruth::firmware::toml_fields
