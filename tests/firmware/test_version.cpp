// The version is spelled once, in project(... VERSION ...): the generated header and
// `tagtruth --version` both say what the top CMakeLists.txt says.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "tagtruth/version.hpp"
#include "tagtruth_process.hpp"

namespace tagtruth::firmware {
namespace {

std::string projectVersion() {
  std::ifstream in(std::string(TAGTRUTH_SOURCE_DIR) + "/CMakeLists.txt");
  std::stringstream text;
  text << in.rdbuf();
  const std::string s = text.str();
  // "project(tagtruth VERSION X.Y.Z ...": the digits and dots after VERSION.
  const std::size_t at = s.find("project(tagtruth VERSION ");
  if (at == std::string::npos) return "";
  const std::size_t from = at + std::string("project(tagtruth VERSION ").size();
  std::size_t to = from;
  while (to < s.size() && ((s[to] >= '0' && s[to] <= '9') || s[to] == '.')) ++to;
  return s.substr(from, to - from);
}

TEST(Version, TheHeaderAndVersionFlagSayWhatCMakeSays) {
  const std::string expected = projectVersion();
  ASSERT_FALSE(expected.empty()) << "no project(tagtruth VERSION ...) in CMakeLists.txt";
  EXPECT_EQ(std::string(kVersion), expected);
  EXPECT_EQ(std::string(kNameAndVersion), "tagtruth " + expected);
  testing::TagtruthProcess p({"--version"});
  EXPECT_EQ(p.wait(10000), 0);
  EXPECT_EQ(p.output(), "tagtruth " + expected + "\n");
}

}  // namespace
}  // namespace tagtruth::firmware
