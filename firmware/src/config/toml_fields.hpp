// One set of TOML field helpers for every file tagtruth reads as TOML (the configuration,
// config.cpp; an exported calibration record, `calib import`): where a value is (its
// line), how messages quote it, typed reads with range checks, and the first error of a
// file as "FILE:LINE: WHERE: WHAT" (STYLE.md: every bad input gets a message that names
// what was wrong and where).
#pragma once

#include <toml++/toml.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware::toml_fields {

// Tolerance on R R^T = I and det R = 1 for rotations written in a configuration: hand-typed
// matrices such as 0.7071 pass; the matrix is then re-orthonormalised.
inline constexpr double kRotationTolerance = 1e-3;

// How messages quote a value: "text", 12, 0.5, true, an array, a table, a date/time.
[[nodiscard]] std::string describe(const toml::node& node);
// The line a node starts on (1-based; 0 when the node has no source).
[[nodiscard]] int lineOf(const toml::node& node);
// A number as messages write it (shortest of iostream's default).
[[nodiscard]] std::string fmt(double v);
// "a number in 1..10", "a number in 0..1 (exclusive of 0)", "a number >= 0", ...
[[nodiscard]] std::string rangeText(const char* what, double min, bool min_inclusive, double max);

// Typed reads of one value without a message: nullopt when the value is not of the kind.
// A finite number (integer or floating point).
[[nodiscard]] std::optional<double> finiteNumber(const toml::node& node);
// An integer within [lo, hi].
[[nodiscard]] std::optional<std::int64_t> integerIn(const toml::node& node, std::int64_t lo,
                                                    std::int64_t hi);
// The first key of tbl that is not one of allowed, or nullptr.
[[nodiscard]] const toml::key* unknownKey(const toml::table& tbl,
                                          std::initializer_list<const char*> allowed);

// The first error of one file: "FILE:LINE: WHERE: WHAT". Later errors are dropped, so a
// reader can go on and check failed() once.
class TomlErrors {
 public:
  explicit TomlErrors(std::string path) : path_(std::move(path)) {}

  [[nodiscard]] bool failed() const { return !error_.empty(); }
  [[nodiscard]] const std::string& error() const { return error_; }
  [[nodiscard]] const std::string& path() const { return path_; }

  // At a line.
  void fail(int line, const std::string& where, const std::string& what);
  // At a node; ":LINE" is left out when the node is null or has no line. Returns false,
  // for `return fail(...)` in readers that return whether they succeeded.
  bool fail(const toml::node* node, const std::string& where, const std::string& what);
  // "expected EXPECTED, got VALUE" at the node.
  void failValue(const toml::node& node, const std::string& where, const std::string& expected);

 private:
  std::string path_;
  std::string error_;
};

// Optional fields with range checks, as the configuration has them: each reader returns
// true when the key is present and valid, false when it is absent (nothing changed) or
// invalid (error recorded). WHERE in the messages is "SECTION KEY".
class TomlFieldReader : public TomlErrors {
 public:
  using TomlErrors::TomlErrors;

  // Every key of tbl must be one of allowed ("unknown key 'k' (known: a, b)").
  void checkKeys(const toml::table& tbl, const std::string& section,
                 std::initializer_list<const char*> allowed);

  bool number(const toml::table& tbl, const std::string& section, const char* key, double& out,
              double min, bool min_inclusive = true, double max = INFINITY,
              const char* expectation = nullptr);
  bool integer(const toml::table& tbl, const std::string& section, const char* key, int& out,
               long long min, long long max);
  bool boolean(const toml::table& tbl, const std::string& section, const char* key, bool& out);
  bool string(const toml::table& tbl, const std::string& section, const char* key, std::string& out,
              bool allow_empty = false);
  // A string that is one of two words: is_first tells which ("expected "a" or "b"").
  bool choice(const toml::table& tbl, const std::string& section, const char* key,
              const char* first, const char* second, bool& is_first);
  // An array of exactly N numbers.
  template <std::size_t N>
  bool numbers(const toml::table& tbl, const std::string& section, const char* key,
               std::array<double, N>& out, double min = -INFINITY, bool min_inclusive = true);
  // A number (all three components alike) or an array of three numbers.
  bool vec3(const toml::table& tbl, const std::string& section, const char* key, core::Vec3& out,
            double min, bool min_inclusive);
  // N rows of N numbers, finite.
  template <int N>
  bool squareMatrix(const toml::table& tbl, const std::string& section, const char* key,
                    Eigen::Matrix<double, N, N>& out);
  // Three rows of three numbers forming a rotation matrix (within kRotationTolerance).
  bool rotation(const toml::table& tbl, const std::string& section, const char* key,
                core::Mat3& out);
  // [key]: nullptr when absent or not a table (error recorded).
  const toml::table* table(const toml::table& root, const char* key);
  // An array of tables ([[key]]); nullptr when absent or wrong (error recorded).
  const toml::array* tableArray(const toml::table& root, const char* key,
                                const std::string& section);
};

template <std::size_t N>
bool TomlFieldReader::numbers(const toml::table& tbl, const std::string& section, const char* key,
                              std::array<double, N>& out, double min, bool min_inclusive) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  std::string expected = "an array of " + std::to_string(N) + " numbers";
  if (std::isfinite(min)) expected += std::string(min_inclusive ? " >= " : " > ") + fmt(min);
  const auto* a = n->as_array();
  if (a == nullptr || a->size() != N) {
    failValue(*n, section + " " + key, expected);
    return false;
  }
  for (std::size_t i = 0; i < N; ++i) {
    const toml::node& e = *a->get(i);
    const std::optional<double> v = finiteNumber(e);
    if (!v || (min_inclusive ? *v < min : *v <= min)) {
      fail(lineOf(e), section + " " + key,
           "expected " + expected + ", got " + describe(e) + " at index " + std::to_string(i));
      return false;
    }
    out[i] = *v;
  }
  return true;
}

template <int N>
bool TomlFieldReader::squareMatrix(const toml::table& tbl, const std::string& section,
                                   const char* key, Eigen::Matrix<double, N, N>& out) {
  const toml::node* n = tbl.get(key);
  if (n == nullptr) return false;
  const std::string where = section + " " + key;
  static_assert(N >= 2 && N <= 9, "a small matrix");
  static constexpr const char* kWords[] = {"",     "",    "two",   "three", "four",
                                           "five", "six", "seven", "eight", "nine"};
  const std::string shape = std::string(kWords[N]) + " rows of " + kWords[N] + " numbers";
  const auto* rows = n->as_array();
  if (rows == nullptr || rows->size() != static_cast<std::size_t>(N)) {
    failValue(*n, where, shape);
    return false;
  }
  for (std::size_t r = 0; r < static_cast<std::size_t>(N); ++r) {
    const toml::node& row = *rows->get(r);
    const auto* cols = row.as_array();
    if (cols == nullptr || cols->size() != static_cast<std::size_t>(N)) {
      fail(lineOf(row), where,
           "expected " + shape + ", got " + describe(row) + " as row " + std::to_string(r));
      return false;
    }
    for (std::size_t c = 0; c < static_cast<std::size_t>(N); ++c) {
      const toml::node& e = *cols->get(c);
      const std::optional<double> v = finiteNumber(e);
      if (!v) {
        fail(lineOf(e), where,
             "expected a number, got " + describe(e) + " in row " + std::to_string(r));
        return false;
      }
      out(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = *v;
    }
  }
  return true;
}

}  // namespace tagtruth::firmware::toml_fields
