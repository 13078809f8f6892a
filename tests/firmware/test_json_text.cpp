// The one JSON writer's two rules (logging/json_text.hpp): figures rounded as the text
// formats round them, and bytes that are not UTF-8 replaced rather than thrown on.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "logging/json_text.hpp"

namespace tagtruth::firmware {
namespace {

using Json = nlohmann::ordered_json;

TEST(JsonText, FiguresAreRoundedLikePrintfAndNonFiniteIsNull) {
  EXPECT_EQ(jsonText(jsonFixed(12.34567, 3)), "12.346");
  EXPECT_EQ(jsonText(jsonFixed(-0.00049, 3)), "-0.0");
  EXPECT_EQ(jsonText(jsonFixed(29.96, 1)), "30.0");
  EXPECT_EQ(jsonText(jsonFixed(1.005, 2)), "1.0") << "1.005 is 1.00499999... as a double";
  EXPECT_TRUE(jsonFixed(std::numeric_limits<double>::quiet_NaN(), 3).is_null());
  EXPECT_TRUE(jsonFixed(std::numeric_limits<double>::infinity(), 3).is_null());
}

TEST(JsonText, CompactKeepsKeyOrderAndEscapesStrings) {
  const Json j = {{"t", 1.5}, {"a", "say \"hi\"\n"}, {"ok", true}};
  EXPECT_EQ(jsonText(j), R"({"t":1.5,"a":"say \"hi\"\n","ok":true})");
  EXPECT_EQ(jsonText(j, 2).find("{\n  \"t\": 1.5,"), 0u);
}

TEST(JsonText, BytesThatAreNotUtf8BecomeReplacementCharacters) {
  const Json j = {{"file", std::string("video_\xff\xfe.avi")}};
  std::string text;
  ASSERT_NO_THROW(text = jsonText(j));
  EXPECT_EQ(text, "{\"file\":\"video_\xef\xbf\xbd\xef\xbf\xbd.avi\"}");
  EXPECT_EQ(Json::parse(text)["file"], "video_\xef\xbf\xbd\xef\xbf\xbd.avi");
}

}  // namespace
}  // namespace tagtruth::firmware
