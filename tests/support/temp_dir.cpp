#include "temp_dir.hpp"

#include <stdlib.h>  // mkdtemp

#include <stdexcept>
#include <system_error>

namespace tagtruth::testing {

TempDir::TempDir() {
  char tmpl[] = "/tmp/tagtruth-test-XXXXXX";
  if (::mkdtemp(tmpl) == nullptr) throw std::runtime_error("mkdtemp failed in /tmp");
  path = tmpl;
}

TempDir::~TempDir() {
  std::error_code ec;  // never throw from a destructor
  std::filesystem::remove_all(path, ec);
}

std::string TempDir::operator/(std::string_view name) const {
  return (path / name).string();
}

}  // namespace tagtruth::testing
