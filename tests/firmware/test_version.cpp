// The version is spelled once, in project(... VERSION ...): the generated header and
// `tagtruth --version` both say what the top CMakeLists.txt says.
#include <gtest/gtest.h>

#include <fstream>
#include <regex>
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
  std::smatch m;
  if (!std::regex_search(s, m, std::regex(R"(project\(tagtruth\s+VERSION\s+([0-9.]+))"))) return "";
  return m[1];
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
