// A fresh directory under /tmp for one test, removed with everything in it when the test
// ends (mkdtemp: parallel tests never share one).
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace tagtruth::testing {

class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  // A path inside the directory, as text: dir / "store.img".
  [[nodiscard]] std::string operator/(std::string_view name) const;

  std::filesystem::path path;
};

}  // namespace tagtruth::testing
