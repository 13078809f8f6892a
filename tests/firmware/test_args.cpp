// The subcommands' argv parser (app/args.hpp): what each kind of argument does and the
// messages bad usage gets.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "app/args.hpp"

using tagtruth::firmware::ArgParser;
using Result = ArgParser::Result;

namespace {

// argv as the commands get it: argv[0] is the subcommand.
struct Argv {
  std::vector<std::string> words;
  std::vector<const char*> ptrs;
  explicit Argv(std::vector<std::string> w) : words(std::move(w)) {
    for (const std::string& s : words) ptrs.push_back(s.c_str());
  }
  int argc() const { return static_cast<int>(ptrs.size()); }
  const char* const* argv() const { return ptrs.data(); }
};

Result parse(ArgParser& p, std::vector<std::string> words) {
  words.insert(words.begin(), "cmd");
  const Argv a(std::move(words));
  return p.parse(a.argc(), a.argv());
}

struct Fixture {
  std::string config, csv;
  bool smooth = false;
  int frames = 0;
  std::vector<std::string> dirs;
  ArgParser p{"tagtruth x", " (try tagtruth x --help)"};
  Fixture() {
    p.help([](std::FILE*) {})
        .option({"--config", "-c"}, config)
        .option({"--csv"}, csv)
        .flag({"--smooth"}, smooth)
        .option({"--frames"}, [this](const std::string& name, const std::string& v) {
          if (v.empty() || v.find_first_not_of("0123456789") != std::string::npos)
            return name + ": expected a positive integer, got '" + v + "'";
          frames = std::stoi(v);
          return std::string();
        });
  }
};

TEST(ArgParser, OptionsFlagsAndConvertedValuesLandWhereTheyAreNamed) {
  Fixture f;
  ASSERT_EQ(parse(f.p, {"--smooth", "-c", "a.toml", "--frames", "12", "--csv", "--smooth"}),
            Result::kOk)
      << f.p.error();
  EXPECT_EQ(f.config, "a.toml");
  EXPECT_EQ(f.csv, "--smooth");  // a value is taken as it is, even when it looks like an option
  EXPECT_TRUE(f.smooth);
  EXPECT_EQ(f.frames, 12);
  EXPECT_TRUE(f.p.error().empty());
}

TEST(ArgParser, NothingGivenChangesNothing) {
  Fixture f;
  f.config = "default.toml";
  ASSERT_EQ(parse(f.p, {}), Result::kOk);
  EXPECT_EQ(f.config, "default.toml");
  EXPECT_FALSE(f.smooth);
}

TEST(ArgParser, HelpWinsOnlyWhenReachedBeforeAnError) {
  Fixture f;
  EXPECT_EQ(parse(f.p, {"--smooth", "-h"}), Result::kHelp);
  EXPECT_EQ(parse(f.p, {"--help", "--bogus"}), Result::kHelp);
  EXPECT_EQ(parse(f.p, {"--bogus", "--help"}), Result::kError);
  EXPECT_EQ(f.p.error(), "tagtruth x: unknown option '--bogus' (try tagtruth x --help)");
}

TEST(ArgParser, BadUsageMessagesNameTheCommandAndTheArgument) {
  Fixture f;
  EXPECT_EQ(parse(f.p, {"--csv"}), Result::kError);
  EXPECT_EQ(f.p.error(), "tagtruth x: --csv needs a value");
  EXPECT_EQ(parse(f.p, {"--frames", "x1"}), Result::kError);
  EXPECT_EQ(f.p.error(), "tagtruth x: --frames: expected a positive integer, got 'x1'");
  EXPECT_EQ(f.frames, 0);
  // Without positionals anything that is not an option is an unknown option.
  EXPECT_EQ(parse(f.p, {"folder"}), Result::kError);
  EXPECT_EQ(f.p.error(), "tagtruth x: unknown option 'folder' (try tagtruth x --help)");
  // The first bad argument is the one reported.
  EXPECT_EQ(parse(f.p, {"--frames", "y", "--bogus"}), Result::kError);
  EXPECT_EQ(f.p.error(), "tagtruth x: --frames: expected a positive integer, got 'y'");
}

TEST(ArgParser, PositionalsUpToTheirLimitThenTheCommandsMessage) {
  std::vector<std::string> logs;
  bool json = false;
  ArgParser p("tagtruth y", "");
  p.flag({"--json"}, json)
      .positionals(logs, 2, [](const std::vector<std::string>& have, const std::string& extra) {
        return "two only (" + have[0] + ", " + have[1] + "), got '" + extra + "' too";
      });
  ASSERT_EQ(parse(p, {"a.csv", "--json", "b.csv"}), Result::kOk);
  EXPECT_EQ(logs, (std::vector<std::string>{"a.csv", "b.csv"}));
  EXPECT_TRUE(json);
  // --help is an unknown option here: this parser has no help.
  EXPECT_EQ(parse(p, {"--help"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth y: unknown option '--help'");
  logs.clear();
  EXPECT_EQ(parse(p, {"a", "b", "c"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth y: two only (a, b), got 'c' too");
}

TEST(ArgParser, ALoneDashIsAPositionalUnlessToldOtherwise) {
  std::vector<std::string> pos;
  ArgParser p("tagtruth z", " (try --help)");
  p.positionals(pos, 3, nullptr);
  ASSERT_EQ(parse(p, {"-"}), Result::kOk);
  EXPECT_EQ(pos, (std::vector<std::string>{"-"}));
  EXPECT_EQ(parse(p, {"-q"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth z: unknown option '-q' (try --help)");
  pos.clear();
  p.loneDashIsOption(true);
  EXPECT_EQ(parse(p, {"-"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth z: unknown option '-' (try --help)");
  EXPECT_TRUE(pos.empty());
  // Past the limit without a message of the command's own.
  EXPECT_EQ(parse(p, {"a", "b", "c", "d"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth z: unexpected argument 'd'");
}

TEST(ArgParser, TheMissingValueMessageCanBeTheCommandsOwn) {
  std::string out;
  ArgParser p("tagtruth report", "");
  p.option({"-o", "--output"}, out).missingValue([](const std::string& name) {
    return name + " needs a file name";
  });
  EXPECT_EQ(parse(p, {"-o"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth report: -o needs a file name");
  EXPECT_EQ(parse(p, {"--output"}), Result::kError);
  EXPECT_EQ(p.error(), "tagtruth report: --output needs a file name");
}

TEST(ArgParser, ParseOrExitGivesZeroAfterHelpAndTwoOnBadUsage) {
  std::string config;
  bool help_printed = false;
  ArgParser p("tagtruth w", "");
  p.help([&](std::FILE* out) { help_printed = out == stdout; }).option({"--config"}, config);
  std::vector<std::string> words = {"w", "--help"};
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  int code = -1;
  EXPECT_FALSE(p.parseOrExit(2, argv.data(), code));
  EXPECT_EQ(code, 0);
  EXPECT_TRUE(help_printed);
  words = {"w", "--config"};
  argv.clear();
  for (std::string& w : words) argv.push_back(w.data());
  code = -1;
  EXPECT_FALSE(p.parseOrExit(2, argv.data(), code));
  EXPECT_EQ(code, 2);
  words = {"w", "--config", "c.toml"};
  argv.clear();
  for (std::string& w : words) argv.push_back(w.data());
  EXPECT_TRUE(p.parseOrExit(3, argv.data(), code));
  EXPECT_EQ(config, "c.toml");
}

}  // namespace
