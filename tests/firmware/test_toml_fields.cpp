// The TOML field helpers shared by the configuration and `calib import`
// (config/toml_fields.hpp): typed reads, range checks, and the messages' location and text.
#include <gtest/gtest.h>

#include <string>

#include "config/toml_fields.hpp"

using namespace tagtruth;
using namespace tagtruth::firmware::toml_fields;

namespace {

toml::table parse(const std::string& text) {
  return toml::parse(text, std::string("f.toml"));
}

TEST(TomlFields, TypedReadsTakeOnlyTheirKind) {
  const toml::table t = parse("i = 3\nf = 2.5\nb = true\ns = \"x\"\nn = nan\nbig = 70000\n");
  EXPECT_EQ(finiteNumber(*t.get("i")), 3.0);  // an integer is a number
  EXPECT_EQ(finiteNumber(*t.get("f")), 2.5);
  EXPECT_FALSE(finiteNumber(*t.get("b")));
  EXPECT_FALSE(finiteNumber(*t.get("s")));
  EXPECT_FALSE(finiteNumber(*t.get("n")));
  EXPECT_EQ(integerIn(*t.get("i"), 0, 3), 3);
  EXPECT_FALSE(integerIn(*t.get("i"), 4, 10));
  EXPECT_FALSE(integerIn(*t.get("f"), 0, 10));  // 2.5 is not a whole number
  EXPECT_FALSE(integerIn(*t.get("big"), 0, 65535));
  const toml::key* k = unknownKey(t, {"i", "f", "b", "s", "n"});
  ASSERT_NE(k, nullptr);
  EXPECT_EQ(k->str(), "big");
  EXPECT_EQ(unknownKey(t, {"i", "f", "b", "s", "n", "big"}), nullptr);
}

TEST(TomlFields, TheFirstErrorIsKeptWithFileLineAndWhere) {
  const toml::table t = parse("a = 1\n\nb = \"two\"\n");
  TomlErrors e("f.toml");
  EXPECT_FALSE(e.failed());
  e.failValue(*t.get("b"), "[x] b", "a number");
  e.fail(1, "[x] a", "later errors are dropped");
  EXPECT_TRUE(e.failed());
  EXPECT_EQ(e.error(), "f.toml:3: [x] b: expected a number, got \"two\"");
  // A node without a place leaves the line out.
  TomlErrors n("g.toml");
  EXPECT_FALSE(n.fail(nullptr, "k", "missing"));
  EXPECT_EQ(n.error(), "g.toml: k: missing");
}

TEST(TomlFields, RangeChecksNameTheRangeAndTheValue) {
  const toml::table t = parse("[s]\nfps = 0\nn = 7\nok = 30.0\nflag = 1\nname = \"\"\n");
  const toml::table& s = *t.get_as<toml::table>("s");
  TomlFieldReader r("f.toml");
  double v = -1;
  EXPECT_TRUE(r.number(s, "[s]", "ok", v, 0.0, false, 1000.0));
  EXPECT_EQ(v, 30.0);
  EXPECT_FALSE(r.number(s, "[s]", "absent", v, 0.0));  // absent: false, no error
  EXPECT_FALSE(r.failed());
  EXPECT_FALSE(r.number(s, "[s]", "fps", v, 0.0, false, 1000.0));
  EXPECT_EQ(r.error(), "f.toml:2: [s] fps: expected a number in 0..1000 (exclusive of 0), got 0");
  EXPECT_EQ(v, 30.0);  // unchanged

  TomlFieldReader r2("f.toml");
  int i = 0;
  EXPECT_FALSE(r2.integer(s, "[s]", "n", i, 1, 5));
  EXPECT_EQ(r2.error(), "f.toml:3: [s] n: expected an integer in 1..5, got 7");
  TomlFieldReader r3("f.toml");
  bool b = false;
  EXPECT_FALSE(r3.boolean(s, "[s]", "flag", b));
  EXPECT_EQ(r3.error(), "f.toml:5: [s] flag: expected true or false, got 1");
  TomlFieldReader r4("f.toml");
  std::string str = "kept";
  EXPECT_FALSE(r4.string(s, "[s]", "name", str));
  EXPECT_EQ(r4.error(), "f.toml:6: [s] name: expected a non-empty string, got \"\"");
  EXPECT_EQ(str, "kept");
}

TEST(TomlFields, UnknownKeysListTheKnownOnes) {
  const toml::table t = parse("[s]\na = 1\nzz = 2\n");
  TomlFieldReader r("f.toml");
  r.checkKeys(*t.get_as<toml::table>("s"), "[s]", {"a", "b"});
  EXPECT_EQ(r.error(), "f.toml:3: [s]: unknown key 'zz' (known: a, b)");
}

TEST(TomlFields, ArraysVectorsAndRotations) {
  const toml::table t = parse(
      "three = [1, 2, 3]\nbad = [1, \"x\", 3]\nneg = [1, -2, 3]\nscalar = 0.5\n"
      "R = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]\nS = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n");
  TomlFieldReader r("f.toml");
  std::array<double, 3> a{};
  EXPECT_TRUE(r.numbers<3>(t, "top", "three", a));
  EXPECT_EQ(a[2], 3.0);
  core::Vec3 v;
  EXPECT_TRUE(r.vec3(t, "top", "scalar", v, 0.0, false));
  EXPECT_EQ(v, core::Vec3::Constant(0.5));
  core::Mat3 R;
  EXPECT_TRUE(r.rotation(t, "top", "R", R));
  EXPECT_NEAR(R(1, 0), 1.0, 1e-12);
  EXPECT_FALSE(r.failed());

  TomlFieldReader bad("f.toml");
  EXPECT_FALSE(bad.numbers<3>(t, "top", "bad", a));
  EXPECT_EQ(bad.error(), "f.toml:2: top bad: expected an array of 3 numbers, got \"x\" at index 1");
  TomlFieldReader neg("f.toml");
  EXPECT_FALSE(neg.vec3(t, "top", "neg", v, 0.0, true));
  EXPECT_EQ(neg.error(),
            "f.toml:3: top neg: expected an array of 3 numbers >= 0, got -2 at index 1");
  TomlFieldReader rot("f.toml");
  EXPECT_FALSE(rot.rotation(t, "top", "S", R));
  EXPECT_NE(rot.error().find("f.toml:6: top S: not a rotation matrix"), std::string::npos)
      << rot.error();
}

}  // namespace
