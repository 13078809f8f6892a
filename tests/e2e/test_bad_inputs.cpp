// Hostile but realistic input to the built `tagtruth` binary, as a user would give it:
// each case gets a clear message and the documented exit code, never a signal, and what
// was already recorded is not lost (STYLE.md "Errors").
// GCC 12 false positive in libstdc++ string concatenation at -O2/-O3 (GCC bug 105329).
#pragma GCC diagnostic ignored "-Wrestrict"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

#include "shell.hpp"
#include "tagtruth_process.hpp"

namespace {

namespace fs = std::filesystem;
using tagtruth::testing::tagtruthBinary;
using tagtruth::testing::TagtruthProcess;

using Result = tagtruth::testing::ShellResult;
using tagtruth::testing::runShell;

std::string readFile(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

std::size_t lines(const std::string& text) {
  std::size_t n = 0;
  for (const char c : text) n += c == '\n' ? 1 : 0;
  return n;
}

class BadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           (std::string("tagtruth_bad_") + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    t_ = tagtruthBinary();
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    std::ofstream f(dir_ / name, std::ios::binary);
    f << text;
    return (dir_ / name).string();
  }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  // Under a 4 GB address-space limit: a regression that reads /dev/zero or sizes a buffer
  // from a hostile header then fails here instead of taking the machine's memory.
  Result run(const std::string& args) {
    return runShell("cd " + dir_.string() + " && ulimit -v 4000000 && " + t_ + " " + args);
  }

  fs::path dir_;
  std::string t_;
};

// Detector settings the library cannot handle, and images too small for it: refused with
// the range, not a heap corruption or a segmentation fault.
TEST_F(BadInput, DetectorSettingsOutOfTheLibrarysRangeAreConfigErrors) {
  struct Case {
    const char* file;
    const char* text;
    const char* expected;
  } const cases[] = {
      {"s.toml", "[detector]\nsigma = 1000\n",
       "s.toml:2: [detector] sigma: expected a number in -10..10"},
      {"n.toml", "[detector]\nsigma = -200\n",
       "n.toml:2: [detector] sigma: expected a number in -10..10"},
      {"d.toml", "[detector]\ndecimate = 400\n",
       "d.toml:2: [detector] decimate: expected a number in 1..16"},
  };
  for (const Case& c : cases) {
    write(c.file, c.text);
    const Result r = run(std::string("run --config ") + c.file + " --frames 3 --no-live");
    EXPECT_EQ(r.code, 2) << c.text << r.out;
    EXPECT_NE(r.out.find(c.expected), std::string::npos) << r.out;
  }
}

TEST_F(BadInput, ImagesTooSmallForTheDetectorAreAClearError) {
  write("h.toml", "[camera]\nheight = 4\n");
  Result r = run("run --config h.toml --frames 3 --no-live");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("too small for the detector"), std::string::npos) << r.out;
  // The automatic decimation is not "decimate 0".
  EXPECT_NE(r.out.find("the full resolution leaves 1280x4 px"), std::string::npos) << r.out;

  write("a.pgm", "P5\n16 1\n255\n0123456789abcdef");
  r = run("detect a.pgm");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("a.pgm: a 16x1 image is too small for the detector"), std::string::npos)
      << r.out;
}

// The live-view token never reaches a recording, however it is written.
TEST_F(BadInput, RecordingConfigCarriesNoTokenAndReplays) {
  const char* const forms[] = {
      "[liveview]\ntoken = \"s3cr3t-s3cr3t\"\n",
      "[liveview]\n\"token\" = \"s3cr3t-s3cr3t\"\n",
      "liveview = { token = \"s3cr3t-s3cr3t\" }\n",
      "[liveview]\ntoken = \"\"\"\ns3cr3t-s3cr3t\"\"\"\n",
  };
  int n = 0;
  for (const char* form : forms) {
    const std::string name = "rec" + std::to_string(n++);
    write(name + ".toml", std::string(form) + "[camera]\nsource = \"sim\"\nfps = 60\n");
    for (const char* live : {"--no-live", "--live 127.0.0.1:0"}) {
      fs::remove_all(dir_ / name);
      Result r = run("run --config " + name + ".toml --frames 8 --record " + name + " " + live);
      ASSERT_EQ(r.code, 0) << form << r.out;
      const std::string copied = readFile(dir_ / name / "config.toml");
      ASSERT_FALSE(copied.empty()) << form;
      EXPECT_EQ(copied.find("s3cr3t"), std::string::npos) << form << live << "\n" << copied;
      r = run("replay " + name);
      EXPECT_EQ(r.code, 0) << form << live << r.out << "\n" << copied;
    }
  }
}

// SIGPIPE (stdout's reader gone) and SIGHUP end run like SIGTERM: the CSV holds every
// processed frame.
TEST_F(BadInput, BrokenStdoutPipeEndsRunCleanlyWithTheCsvWritten) {
  const Result r = runShell("cd " + dir_.string() + " && ( " + t_ +
                            " run --frames 200 --no-live --csv c.csv; echo $? > rc ) | head -3");
  EXPECT_EQ(readFile(dir_ / "rc"), "0\n") << r.out;
  const std::string csv = readFile(dir_ / "c.csv");
  EXPECT_GT(lines(csv), 1u) << r.out;
  EXPECT_EQ(csv.substr(0, 6), "frame,");
  EXPECT_EQ(csv.back(), '\n') << "a cut row";
}

TEST_F(BadInput, SigpipeAndSighupStopRunWithExitZeroAndEveryRow) {
  for (const int sig : {SIGHUP, SIGPIPE, SIGTERM}) {
    const std::string csv = path("sig" + std::to_string(sig) + ".csv");
    TagtruthProcess p({"run", "--no-live", "--csv", csv});
    ASSERT_TRUE(p.waitFor("\nframe ", 20000)) << p.output();
    p.signal(sig);
    EXPECT_EQ(p.wait(20000), 0) << "signal " << sig << "\n" << p.output();
    const std::string text = readFile(csv);
    const std::string::size_type at = p.output().find("csv: ");
    ASSERT_NE(at, std::string::npos) << p.output();
    const unsigned long rows = std::stoul(p.output().substr(at + 5));
    EXPECT_GT(rows, 0u);
    EXPECT_EQ(lines(text), rows + 1) << "signal " << sig;
  }
}

// Rows reach the kernel while run goes on: a SIGKILL loses at most the last half second.
TEST_F(BadInput, CsvRowsReachTheFileWhileRunGoesOn) {
  const std::string csv = path("live.csv");
  TagtruthProcess p({"run", "--no-live", "--csv", csv});
  ASSERT_TRUE(p.waitFor("\nframe ", 20000)) << p.output();
  std::size_t seen = 0;
  for (int i = 0; i < 40 && seen <= 1; ++i) {
    usleep(100000);
    seen = lines(readFile(csv));
  }
  EXPECT_GT(seen, 1u) << "no row reached the file while running";
  p.signal(SIGKILL);
  EXPECT_EQ(p.wait(10000), 128 + SIGKILL);
  const std::string text = readFile(csv);
  EXPECT_GE(lines(text), seen);
}

TEST_F(BadInput, CsvToAPipeIsWrittenRowByRow) {
  // stdout is a pipe here: with --csv /dev/stdout the first row must come out before the
  // second read-out line (printed twice a second), not after 64 KiB of rows.
  TagtruthProcess p({"run", "--no-live", "--csv", "/dev/stdout"});
  ASSERT_TRUE(p.waitFor("\n0,", 30000)) << p.output();
  const std::string before = p.output().substr(0, p.output().find("\n0,"));
  std::size_t readouts = 0;
  for (std::size_t at = before.find("\nframe "); at != std::string::npos;
       at = before.find("\nframe ", at + 1))
    ++readouts;
  EXPECT_LE(readouts, 1u) << p.output();
  p.signal(SIGTERM);
  EXPECT_EQ(p.wait(20000), 0) << p.output();
}

TEST_F(BadInput, DirectoryOrDeviceAsAFileIsAClearError) {
  fs::create_directories(dir_ / "d");
  Result r = run("run --config d --frames 3 --no-live");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("d: the configuration file is a directory"), std::string::npos) << r.out;
  r = run("run --config /dev/zero --frames 3 --no-live");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("/dev/zero: the configuration file is larger than 1048576 bytes"),
            std::string::npos)
      << r.out;
  r = run("calib import-intrinsics /dev/zero --store s.img");
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_LT(r.code, 128) << r.out;
  EXPECT_NE(r.out.find("/dev/zero: the intrinsics file is larger than"), std::string::npos)
      << r.out;
  r = run("calib import /dev/zero --store s.img");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("/dev/zero: the calibration file is larger than"), std::string::npos)
      << r.out;
}

TEST_F(BadInput, ReplayTimestampsOutOfRangeAreRefusedWithTheLine) {
  fs::create_directories(dir_ / "us");
  std::string listing = "frame,t_s\n";
  for (int i = 0; i < 5; ++i) {
    const std::string name = "f" + std::to_string(i) + ".pgm";
    std::ofstream(dir_ / "us" / name, std::ios::binary)
        << "P5\n64 64\n255\n"
        << std::string(64 * 64, static_cast<char>(40 * i));
    listing += name + "," + std::to_string(1700000000000000LL + 33333LL * i) + "\n";
  }
  write("us/timestamps.csv", listing);
  const Result r = run("replay us");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("timestamps.csv:2: time 1700000000000000 is outside 0..4000000000 s"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("-9223372036"), std::string::npos) << r.out;
}

TEST_F(BadInput, ImageHeadersClaimingHugeSizesAreRefusedBeforeAllocation) {
  write("big.pgm", "P5\n100000 100000\n255\n" + std::string(64, '\0'));
  Result r = run("detect big.pgm");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("header gives 100000x100000 pixels, more than the 40000000 allowed"),
            std::string::npos)
      << r.out;
  fs::create_directories(dir_ / "rep");
  write("rep/a.pgm", "P5\n100000 100000\n255\n" + std::string(64, '\0'));
  write("rep.toml",
        "[camera]\nsource = \"replay:rep\"\n[[tags]]\nid = 0\nsize_m = 0.1\n"
        "position_m = [0, 0, 0]\nrpy_deg = [0, 0, 0]\n[calibration]\ncamera_frame = true\n");
  r = run("replay rep --config rep.toml");
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_LT(r.code, 128) << r.out;
  EXPECT_NE(r.out.find("no readable image"), std::string::npos) << r.out;
  // The limit is the user's: a smaller one refuses a 64x64 frame.
  write("small.toml", "[camera]\nmax_pixels = 1000\n");
  write("ok.pgm", "P5\n64 64\n255\n" + std::string(64 * 64, '\x80'));
  r = run("detect ok.pgm --config small.toml");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("64x64 pixels, more than the 1000 allowed"), std::string::npos) << r.out;
}

TEST_F(BadInput, ListenToAFullDiskIsAnErrorNotSilence) {
  const int port = 40000 + static_cast<int>(::getpid() % 20000);
  const Result r =
      run("listen --port " + std::to_string(port) + " --csv /dev/full --count 1 --timeout 1");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("/dev/full"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("No space left on device"), std::string::npos) << r.out;
}

TEST_F(BadInput, FrameCountPast64BitsIsRefused) {
  const Result r = run("run --frames 99999999999999999999999 --no-live");
  EXPECT_EQ(r.code, 2) << r.out;
}

TEST_F(BadInput, CalibrateRefusesAStoreItCannotWriteBeforeThePlacements) {
  const Result r = run("calibrate --yes --store /nonexistent-dir/s.img");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("cannot write the calibration store /nonexistent-dir"), std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("placement"), std::string::npos) << "started the placements:\n" << r.out;
}

TEST_F(BadInput, AbsurdIntrinsicsAreARangeError) {
  write("f.toml", "[camera]\nfx = 1e-300\n");
  const Result r = run("run --config f.toml --frames 3 --no-live");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("f.toml:2: [camera] fx: expected a number in 1..1e+06, got 1e-300"),
            std::string::npos)
      << r.out;
}

}  // namespace
