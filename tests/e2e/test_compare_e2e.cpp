// Evidence-grade logs from `tagtruth run` as a test engineer gets them: the simulated
// testbed in real time for a minute, its CSV's utc_s against this box's CLOCK_REALTIME at
// the start and after 60 s, the run metadata beside it checked field by field against the
// README's list (and for the live view's token), and `tagtruth compare` on a testbed log
// made from that run's own truth with a known misalignment, noise and clock offset.
#include <gtest/gtest.h>
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth_process.hpp"

namespace {

namespace fs = std::filesystem;
using Child = tagtruth::testing::TagtruthProcess;
using Json = nlohmann::json;
using tagtruth::core::Mat3;
using tagtruth::core::Vec3;

constexpr const char* kToken = "do-not-leak-5f3a9c";

std::int64_t readNs(clockid_t id) {
  timespec ts{};
  ::clock_gettime(id, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// CLOCK_REALTIME − CLOCK_MONOTONIC, the realtime read between two monotonic ones.
double realtimeMinusMonotonic() {
  const std::int64_t a = readNs(CLOCK_MONOTONIC);
  const std::int64_t w = readNs(CLOCK_REALTIME);
  const std::int64_t b = readNs(CLOCK_MONOTONIC);
  return static_cast<double>(w - (a + (b - a) / 2)) * 1e-9;
}

std::string readAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The CSV as rows of cells by column name (the log's frame names hold no comma here).
std::vector<std::map<std::string, std::string>> readCsv(const std::string& path) {
  std::vector<std::map<std::string, std::string>> rows;
  std::istringstream in(readAll(path));
  std::string line;
  std::vector<std::string> header;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    if (header.empty()) {
      header = cells;
      continue;
    }
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < header.size() && i < cells.size(); ++i) row[header[i]] = cells[i];
    rows.push_back(row);
  }
  return rows;
}

enum class Type {
  kString,
  kNumber,
  kInteger,
  kBool,
  kArrayOrNull,
  kArray,
  kObject,
  kStringOrNull,
  kNumberOrNull,
  kIntegerOrNull,
  kObjectOrNull
};

bool hasType(const Json& v, Type t) {
  switch (t) {
    case Type::kString:
      return v.is_string();
    case Type::kNumber:
      return v.is_number();
    case Type::kInteger:
      return v.is_number_integer();
    case Type::kBool:
      return v.is_boolean();
    case Type::kArray:
      return v.is_array();
    case Type::kArrayOrNull:
      return v.is_array() || v.is_null();
    case Type::kObject:
      return v.is_object();
    case Type::kStringOrNull:
      return v.is_string() || v.is_null();
    case Type::kNumberOrNull:
      return v.is_number() || v.is_null();
    case Type::kIntegerOrNull:
      return v.is_number_integer() || v.is_null();
    case Type::kObjectOrNull:
      return v.is_object() || v.is_null();
  }
  return false;
}

// The fields docs/csv-log.md "The run metadata" documents, as JSON pointers with their types.
const std::vector<std::pair<std::string, Type>> kDocumentedFields = {
    {"/format", Type::kString},
    {"/format_version", Type::kInteger},
    {"/state", Type::kString},
    {"/software/name", Type::kString},
    {"/software/version", Type::kString},
    {"/command", Type::kString},
    {"/csv", Type::kString},
    {"/configuration/file", Type::kStringOrNull},
    {"/configuration/toml", Type::kString},
    {"/calibration/calibrated", Type::kBool},
    {"/calibration/source", Type::kString},
    {"/calibration/origin", Type::kString},
    {"/calibration/store", Type::kStringOrNull},
    {"/calibration/sequence", Type::kIntegerOrNull},
    {"/calibration/time_unix_s", Type::kIntegerOrNull},
    {"/calibration/time_utc", Type::kStringOrNull},
    {"/calibration/rms_deg", Type::kNumberOrNull},
    {"/calibration/camera", Type::kStringOrNull},
    {"/calibration/R_IC", Type::kArray},
    {"/intrinsics/width", Type::kInteger},
    {"/intrinsics/height", Type::kInteger},
    {"/intrinsics/fx", Type::kNumber},
    {"/intrinsics/fy", Type::kNumber},
    {"/intrinsics/cx", Type::kNumber},
    {"/intrinsics/cy", Type::kNumber},
    {"/intrinsics/distortion", Type::kArray},
    {"/intrinsics/source", Type::kString},
    {"/tags", Type::kArray},
    {"/tags/0/id", Type::kInteger},
    {"/tags/0/size_m", Type::kNumber},
    {"/tags/0/position_m", Type::kArray},
    {"/tags/0/R_body_tag", Type::kArray},
    {"/tag_family", Type::kString},
    {"/camera/source", Type::kString},
    {"/camera/description", Type::kString},
    {"/start_utc", Type::kString},
    {"/start_unix_s", Type::kNumber},
    {"/stop_utc", Type::kStringOrNull},
    {"/stop_unix_s", Type::kNumberOrNull},
    {"/counts/frames", Type::kInteger},
    {"/counts/measured", Type::kInteger},
    {"/counts/outliers", Type::kInteger},
    {"/counts/dropped", Type::kInteger},
    {"/counts/skipped", Type::kInteger},
    {"/counts/csv_rows", Type::kInteger},
    {"/pivot/state", Type::kString},
    {"/pivot/given", Type::kBool},
    {"/pivot/moves", Type::kInteger},
    {"/pivot/p_B_m", Type::kArrayOrNull},
    {"/pivot/p_C_m", Type::kArrayOrNull},
    {"/pivot/covariance_m2", Type::kArrayOrNull},
    {"/smoothing", Type::kStringOrNull},
    {"/clock/start", Type::kObject},
    {"/clock/start/known", Type::kBool},
    {"/clock/start/synchronised", Type::kBool},
    {"/clock/start/estimated_error_s", Type::kNumber},
    {"/clock/start/max_error_s", Type::kNumber},
    {"/clock/start/state", Type::kInteger},
    {"/clock/start/status", Type::kInteger},
    {"/clock/stop", Type::kObjectOrNull},
    {"/clock/utc_source", Type::kString},
    {"/clock/offset_start_s", Type::kNumber},
    {"/clock/offset_stop_s", Type::kNumberOrNull},
    {"/clock/step_threshold_s", Type::kNumber},
    {"/clock/resample_period_s", Type::kNumber},
    {"/clock/steps_seen", Type::kInteger},
    {"/clock/steps", Type::kArray},
};

void expectDocumentedFields(const Json& j, const std::string& which) {
  for (const auto& [pointer, type] : kDocumentedFields) {
    const Json::json_pointer p(pointer);
    ASSERT_TRUE(j.contains(p)) << which << ": no " << pointer;
    EXPECT_TRUE(hasType(j.at(p), type)) << which << ": " << pointer << " is " << j.at(p).dump();
  }
}

class CompareE2e : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("tagtruth_compare_e2e_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

TEST_F(CompareE2e, AMinuteOfRunCarriesUtcMetadataAndComparesAgainstATestbedLog) {
  std::ofstream(path("run.toml")) << "[liveview]\nenabled = false\ntoken = \"" << kToken << "\"\n";
  const double offset_before = realtimeMinusMonotonic();
  const double mono_before = static_cast<double>(readNs(CLOCK_MONOTONIC)) * 1e-9;
  Child run({"run", "--config", path("run.toml"), "--no-live", "--csv", path("run.csv")});
  // The start version of the metadata is there while the run goes on.
  const std::string meta = path("run.csv.json");
  for (int i = 0; i < 100 && !fs::exists(meta); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const Json at_start = Json::parse(readAll(meta));
  EXPECT_EQ(at_start.at("state"), "running");
  EXPECT_TRUE(at_start.at("stop_utc").is_null());
  expectDocumentedFields(at_start, "start version");
  // A minute and a bit of real time, then Ctrl-C.
  std::this_thread::sleep_for(std::chrono::seconds(61));
  run.signal(SIGINT);
  ASSERT_EQ(run.wait(), 0) << run.output();
  const double offset_after = realtimeMinusMonotonic();
  const double mono_after = static_cast<double>(readNs(CLOCK_MONOTONIC)) * 1e-9;

  // utc_s is the frame's mid-exposure on CLOCK_REALTIME: t_s is CLOCK_MONOTONIC, and
  // utc_s - t_s is realtime - monotonic as this process reads it, within 1 ms, at the
  // first row and at the first row 60 s or more later. That holds while the box's clock
  // stays put. A CI sandbox once moved realtime - monotonic by 0.31 s in this minute; when
  // this test sees the clock move by more than the step threshold, it checks the
  // documented rule instead: the mapping stays within what the clock was, and once a step
  // has been seen it is kept to the end (docs/csv-log.md, UTC).
  const double moved = offset_after - offset_before;
  const bool clock_still = std::abs(moved) <= 1e-3;
  const double offset_lo = std::min(offset_before, offset_after) - 1e-3;
  const double offset_hi = std::max(offset_before, offset_after) + 1e-3;
  if (!clock_still)
    std::printf("this box's realtime - monotonic moved by %+.6f s while the run went on\n", moved);
  const auto rows = readCsv(path("run.csv"));
  ASSERT_GT(rows.size(), 600u);
  const double t0 = std::stod(rows.front().at("t_s"));
  std::size_t at60 = 0;
  for (std::size_t i = 0; i < rows.size() && at60 == 0; ++i)
    if (std::stod(rows[i].at("t_s")) - t0 >= 60.0) at60 = i;
  ASSERT_GT(at60, 0u) << "no row 60 s after the first";
  for (const std::size_t i : {std::size_t{0}, at60}) {
    const double t = std::stod(rows[i].at("t_s"));
    ASSERT_FALSE(rows[i].at("utc_s").empty()) << "row " << i;
    const double utc = std::stod(rows[i].at("utc_s"));
    EXPECT_GE(t, mono_before);
    EXPECT_LE(t, mono_after);
    if (clock_still) {
      EXPECT_NEAR(utc - t, offset_before, 1e-3) << "row " << i;
      EXPECT_NEAR(utc - t, offset_after, 1e-3) << "row " << i;
    } else {
      EXPECT_GE(utc - t, offset_lo) << "row " << i;
      EXPECT_LE(utc - t, offset_hi) << "row " << i;
    }
    std::printf("row %zu: t_s %.6f utc_s %.6f, utc_s - t_s - (realtime - monotonic) %.1f us\n", i,
                t, utc, (utc - t - offset_after) * 1e6);
  }

  const std::string text = readAll(meta);
  EXPECT_EQ(text.find(kToken), std::string::npos) << "the live view's token leaked";
  EXPECT_EQ(readAll(path("run.csv")).find(kToken), std::string::npos);
  const Json j = Json::parse(text);
  expectDocumentedFields(j, "stop version");
  EXPECT_EQ(j.at("state"), "stopped");
  EXPECT_EQ(j.at("command"), "run");
  EXPECT_EQ(j.at("counts").at("csv_rows").get<std::size_t>(), rows.size());
  EXPECT_EQ(j.at("counts").at("frames").get<std::size_t>(), rows.size());
  EXPECT_TRUE(j.at("clock").at("stop").is_object());
  EXPECT_GE(j.at("stop_unix_s").get<double>() - j.at("start_unix_s").get<double>(), 60.0);
  const Json& clock = j.at("clock");
  const double offset_start = clock.at("offset_start_s").get<double>();
  if (clock_still) {
    EXPECT_NEAR(offset_start, offset_before, 1e-3);
  } else {
    EXPECT_GE(offset_start, offset_lo);
    EXPECT_LE(offset_start, offset_hi);
  }
  if (clock.at("steps_seen").get<std::size_t>() > 0) {
    // A step is never applied: the last row keeps the mapping the metadata ends with.
    EXPECT_FALSE(clock.at("steps").empty());
    const double t = std::stod(rows.back().at("t_s"));
    const double utc = std::stod(rows.back().at("utc_s"));
    EXPECT_NEAR(utc - t, clock.at("offset_stop_s").get<double>(), 3e-6);
  }
  EXPECT_EQ(j.at("calibration").at("source"), "simulator");
  EXPECT_EQ(j.at("tags").size(), at_start.at("tags").size());

  // The testbed's log: every row of the truth with a filtered attitude, 0.5 deg
  // misaligned, 0.2 deg noise per axis, on a clock 37 ms behind, a 3 s hole, as
  // quaternions (scalar last).
  const Mat3 misalign =
      tagtruth::core::expSO3(tagtruth::core::deg2rad(0.5) * Vec3(0.0, 1.0, 1.0).normalized());
  std::mt19937 rng(16);
  std::normal_distribution<double> noise(0.0, tagtruth::core::deg2rad(0.2));
  std::ofstream theirs(path("theirs.csv"));
  theirs << "x,y,z,w,clock\n";
  std::size_t written = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& r = rows[i];
    if (r.at("roll_deg").empty()) continue;
    const double utc = std::stod(r.at("utc_s"));
    if (utc - std::stod(rows.front().at("utc_s")) > 20.0 &&
        utc - std::stod(rows.front().at("utc_s")) < 23.0)
      continue;
    const tagtruth::core::Euler321 e{tagtruth::core::deg2rad(std::stod(r.at("roll_deg"))),
                                     tagtruth::core::deg2rad(std::stod(r.at("pitch_deg"))),
                                     tagtruth::core::deg2rad(std::stod(r.at("yaw_deg")))};
    const Vec3 n(noise(rng), noise(rng), noise(rng));
    const tagtruth::core::Quat q(tagtruth::core::rotationFromEuler321(e) * misalign *
                                 tagtruth::core::expSO3(n));
    char line[200];
    std::snprintf(line, sizeof line, "%.9f,%.9f,%.9f,%.9f,%.6f\n", q.x(), q.y(), q.z(), q.w(),
                  utc - 0.037);
    theirs << line;
    ++written;
  }
  theirs.close();
  Child cmp({"compare", path("run.csv"), path("theirs.csv"), "--time-column", "clock", "--attitude",
             "q_xyzw:x,y,z,w", "--estimate-offset", "--json", "-o", path("compare.html")});
  ASSERT_EQ(cmp.wait(), 0) << cmp.output();
  const Json c = Json::parse(cmp.output());
  std::printf("compare on the run: %s\n", c.dump().c_str());
  EXPECT_NEAR(c.at("bias_deg").get<double>(), 0.5, 0.02);
  EXPECT_NEAR(c.at("offset_s").get<double>(), 0.037, 0.002);
  EXPECT_NEAR(c.at("noise_rms_deg").get<double>(), 0.2 * std::sqrt(3.0),
              0.1 * 0.2 * std::sqrt(3.0));
  EXPECT_GT(c.at("samples").get<std::size_t>(), written * 9 / 10);
  const Json axis = c.at("bias_axis");
  EXPECT_NEAR(axis[1].get<double>(), std::sqrt(0.5), 0.05);
  EXPECT_NEAR(axis[2].get<double>(), std::sqrt(0.5), 0.05);
  EXPECT_TRUE(fs::is_regular_file(path("compare.html")));

  // The report of the run shows its metadata.
  Child report({"report", path("run.csv"), "-o", path("run.html")});
  ASSERT_EQ(report.wait(), 0) << report.output();
  const std::string html = readAll(path("run.html"));
  EXPECT_NE(html.find("<table class=\"metadata\">"), std::string::npos);
  EXPECT_NE(html.find("clock at start"), std::string::npos);
  EXPECT_EQ(html.find(kToken), std::string::npos);
}

}  // namespace

namespace {

TEST_F(CompareE2e, AKilledRunLeavesTheStartVersionOfTheMetadata) {
  Child run({"run", "--no-live", "--csv", path("k.csv")});
  ASSERT_TRUE(run.waitFor("tagtruth run", 30000)) << run.output();
  const std::string meta = path("k.csv.json");
  for (int i = 0; i < 100 && !fs::exists(meta); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::this_thread::sleep_for(std::chrono::seconds(2));
  run.signal(SIGKILL);
  EXPECT_EQ(run.wait(), 128 + SIGKILL);
  const Json j = Json::parse(readAll(meta));  // whole, not torn
  expectDocumentedFields(j, "after SIGKILL");
  EXPECT_EQ(j.at("state"), "running");
  EXPECT_TRUE(j.at("stop_utc").is_null());
  EXPECT_FALSE(fs::exists(meta + ".tmp"));
}

}  // namespace
