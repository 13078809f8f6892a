// Bad input to the built `tagtruth` binary: a clear one-line error (or a counted skip),
// the documented exit code, never a crash.
// GCC 12 false positive in libstdc++ string concatenation at -O2/-O3 (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "shell.hpp"

namespace {

namespace fs = std::filesystem;

using Result = tagtruth::testing::ShellResult;
using tagtruth::testing::runTagtruth;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           (std::string("tagtruth_cli_") +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    std::ofstream f(dir_ / name, std::ios::binary);
    f << text;
    return (dir_ / name).string();
  }
  fs::path dir_;
};

TEST_F(Cli, MalformedConfigIsExitCodeTwoWithFileAndLine) {
  const std::string cfg = write("bad.toml", "[detector]\ndecimate = \"two\"\n");
  for (const char* cmd : {"run --frames 1 --config ", "detect x.pgm --config "}) {
    const Result r = runTagtruth(cmd + cfg);
    EXPECT_EQ(r.code, 2) << r.out;
    EXPECT_NE(
        r.out.find(
            "bad.toml:2: [detector] decimate: expected a number in 1..16 or \"auto\", got \"two\""),
        std::string::npos)
        << r.out;
  }
  const std::string broken = write("broken.toml", "[camera\n");
  const Result r = runTagtruth("run --config " + broken);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("broken.toml:1: malformed TOML"), std::string::npos) << r.out;
  const Result unknown =
      runTagtruth("run --config " + write("u.toml", "[camera]\nsorce = \"sim\"\n"));
  EXPECT_EQ(unknown.code, 2);
  EXPECT_NE(unknown.out.find("u.toml:2: [camera]: unknown key 'sorce'"), std::string::npos)
      << unknown.out;
  const Result missing = runTagtruth("run --config /nonexistent/tagtruth.toml");
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.out.find("/nonexistent/tagtruth.toml: cannot read"), std::string::npos);
}

TEST_F(Cli, ReplayOfMissingOrEmptyFolderIsAOneLineError) {
  Result r = runTagtruth("replay " + (dir_ / "nope").string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not exist"), std::string::npos) << r.out;
  fs::create_directories(dir_ / "empty");
  r = runTagtruth("replay " + (dir_ / "empty").string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("holds no images"), std::string::npos) << r.out;
  r = runTagtruth("replay");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("missing the folder"), std::string::npos) << r.out;
}

// replay --estimate-time-offset: its options are checked, and the rate log read, before the
// replay runs; each mistake is one line naming what is wrong.
TEST_F(Cli, TimeOffsetOptionsAndTheRateLogAreCheckedBeforeTheReplay) {
  const std::string rec = (dir_ / "rec").string();  // never reached
  Result r =
      runTagtruth("replay " + rec + " --estimate-time-offset " + (dir_ / "none.csv").string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(
      r.out.find("--estimate-time-offset: " + (dir_ / "none.csv").string() + ": no such file"),
      std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("does not exist"), std::string::npos) << "the folder is not looked at";
  write("g.csv", "time,gx,gy,gz\n0,1,2,3\n0.01,1,nan?,3\n");
  r = runTagtruth("replay " + rec + " --estimate-time-offset " + (dir_ / "g.csv").string() +
                  " --rates dps:gx,gy,gz --rates-time time");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("g.csv:3: column 'gy': 'nan?' is not a finite number"), std::string::npos)
      << r.out;
  r = runTagtruth("replay " + rec + " --estimate-time-offset " + (dir_ / "g.csv").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("g.csv:1: no column 't_s' in the header (it has: time, gx, gy, gz)"),
            std::string::npos)
      << r.out;
  r = runTagtruth("replay " + rec + " --rates degps:a,b,c");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--rates: unknown unit 'degps'"), std::string::npos) << r.out;
  r = runTagtruth("replay " + rec + " --rates-clock gps");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--rates-clock: expected t_s or utc_s, got 'gps'"), std::string::npos)
      << r.out;
  r = runTagtruth("replay " + rec + " --offset-search 0");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--offset-search: '0' is not a number of seconds in (0, 60]"),
            std::string::npos)
      << r.out;
  r = runTagtruth("replay " + rec + " --rate-noise -1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--rate-noise: '-1' is not a positive number of deg/s"), std::string::npos)
      << r.out;
}

TEST_F(Cli, CorruptImagesAreCountedSkipsNotCrashes) {
  fs::create_directories(dir_ / "rec");
  write("rec/a.png", "garbage");
  write("rec/b.jpg", "\xff\xd8\xff garbage");
  write("rec/c.pgm", "P5\n10 10\n255\nshort");
  const Result r = runTagtruth("replay " + (dir_ / "rec").string());
  EXPECT_EQ(r.code, 1) << r.out;  // nothing could be read
  EXPECT_NE(r.out.find("skipped a.png"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("skipped b.jpg"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("skipped c.pgm"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0 frames, 0 measured, 0 outliers, 3 skipped"), std::string::npos) << r.out;
  const Result d = runTagtruth("detect " + (dir_ / "rec/a.png").string() + " " +
                               (dir_ / "nothing.png").string());
  EXPECT_EQ(d.code, 1) << d.out;
  EXPECT_NE(d.out.find("a.png: not a PGM/PPM, PNG or JPEG image"), std::string::npos) << d.out;
  EXPECT_NE(d.out.find("nothing.png: no such file"), std::string::npos) << d.out;
}

TEST_F(Cli, UsageErrorsAndHelp) {
  for (const char* cmd : {"run", "replay", "detect", "compare"}) {
    const Result help = runTagtruth(std::string(cmd) + " --help");
    EXPECT_EQ(help.code, 0) << cmd;
    EXPECT_NE(help.out.find(std::string("usage: tagtruth ") + cmd), std::string::npos) << help.out;
    const Result bad = runTagtruth(std::string(cmd) + " --bogus");
    EXPECT_EQ(bad.code, 2) << cmd << ": " << bad.out;
    EXPECT_NE(bad.out.find("unknown option '--bogus'"), std::string::npos) << bad.out;
  }
  const Result frames = runTagtruth("run --frames zero");
  EXPECT_EQ(frames.code, 2);
  EXPECT_NE(frames.out.find("--frames: expected a positive integer"), std::string::npos);
}

TEST_F(Cli, RunRefusesWithoutCalibrationUnlessCameraFrame) {
  const std::string cfg =
      write("nocal.toml", "[camera]\nsource = \"replay:" + (dir_ / "rec").string() +
                              "\"\n[[tags]]\nid = 0\nsize_m = 0.1\nposition_m = [0,0,0]\n"
                              "rpy_deg = [0,0,0]\n[calibration]\nstore = \"" +
                              (dir_ / "none.img").string() + "\"\n");
  fs::create_directories(dir_ / "rec");
  const Result r = runTagtruth("run --config " + cfg);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no calibration"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--camera-frame"), std::string::npos) << r.out;
}

}  // namespace
