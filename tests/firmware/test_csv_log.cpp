// The CSV log: header, one row per sample, empty fields where there is nothing to say.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "logging/csv_log_writer.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware {
namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cur += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cur += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

TEST(CsvLog, HeaderRowsAndEmptyFields) {
  const auto path = std::filesystem::temp_directory_path() / "tagtruth_test_csv.csv";
  CsvLog log;
  std::string error;
  ASSERT_TRUE(log.open(path.string(), error)) << error;
  core::AttitudeSample s;
  s.sequence = 41;
  s.has_measurement = true;
  s.measured = {core::deg2rad(1.5), core::deg2rad(-2.25), core::deg2rad(179.0)};
  s.tags_used = 5;
  s.reprojection_rms_px = 0.25;
  s.meas_sigma = core::Vec3(core::deg2rad(0.01), core::deg2rad(0.02), core::deg2rad(0.03));
  s.flags = core::kFlagCalibrated;
  log.write(nullptr, 1.5, 1797400000.123456, s);  // filter not initialised: filtered columns empty
  s.flags = core::kFlagFilterInitialised | core::kFlagOutlierRejected | core::kFlagCalibrated;
  s.attitude = {core::deg2rad(10), core::deg2rad(-20), core::deg2rad(-170)};
  s.body_rates = core::Vec3(core::deg2rad(1), core::deg2rad(2), core::deg2rad(30));
  s.euler_rates = core::Vec3(0, 0, core::deg2rad(31));
  s.sigma_attitude = core::Vec3::Constant(core::deg2rad(0.5));
  s.sigma_body_rates = core::Vec3::Constant(core::deg2rad(2));
  s.nis_valid = true;
  s.nis = 2.5;
  log.write("frame \"7\",a.pgm", 2.0, std::nan(""), s);  // no UTC: an empty cell
  s.has_measurement = false;
  s.pivot_state = 2;  // moved
  s.flags |= tagtruth::core::kFlagPivotPrior;
  log.write("b.pgm", 2.1, 1797400000.723456, s);
  EXPECT_EQ(log.rows(), 3u);
  log.close();
  EXPECT_FALSE(log.writeFailed());

  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = split(line);
  ASSERT_EQ(header.size(), 34u);
  EXPECT_EQ(header[32], "pivot_state");
  EXPECT_EQ(header[33], "pivot_prior");
  EXPECT_EQ(
      line.rfind("frame,t_s,utc_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,"
                 "sigma_pitch_deg,sigma_yaw_deg,meas_roll_deg,meas_pitch_deg,meas_yaw_deg,"
                 "tags,outlier,",
                 0),
      0u);
  std::getline(in, line);
  std::vector<std::string> r = split(line);
  ASSERT_EQ(r.size(), 34u) << line;
  EXPECT_EQ(r[0], "41");
  EXPECT_DOUBLE_EQ(std::stod(r[1]), 1.5);
  EXPECT_EQ(header[2], "utc_s");
  EXPECT_EQ(r[2], "1797400000.123456");  // Unix seconds to the microsecond
  EXPECT_EQ(r[3], "");
  EXPECT_EQ(r[11], "");
  EXPECT_NEAR(std::stod(r[12]), 1.5, 1e-4);
  EXPECT_NEAR(std::stod(r[13]), -2.25, 1e-4);
  EXPECT_NEAR(std::stod(r[14]), 179.0, 1e-4);
  EXPECT_EQ(r[15], "5");
  EXPECT_EQ(r[16], "0");
  EXPECT_NEAR(std::stod(r[23]), 0.25, 1e-3);
  EXPECT_EQ(r[24], "16");
  EXPECT_EQ(r[25], "");  // no prediction yet: no NIS
  EXPECT_NEAR(std::stod(r[26]), 0.01, 1e-5);
  EXPECT_NEAR(std::stod(r[28]), 0.03, 1e-5);
  EXPECT_EQ(r[32], "0");
  EXPECT_EQ(r[33], "0");
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 34u) << line;
  EXPECT_EQ(r[0], "frame \"7\",a.pgm");
  EXPECT_EQ(r[2], "");
  EXPECT_NEAR(std::stod(r[3]), 10, 1e-4);
  EXPECT_NEAR(std::stod(r[5]), -170, 1e-4);
  EXPECT_NEAR(std::stod(r[8]), 30, 1e-4);
  EXPECT_NEAR(std::stod(r[9]), 0.5, 1e-4);
  EXPECT_EQ(r[16], "1");
  EXPECT_NEAR(std::stod(r[19]), 31, 1e-4);
  EXPECT_NEAR(std::stod(r[22]), 2, 1e-4);
  EXPECT_EQ(r[24], "21");
  EXPECT_NEAR(std::stod(r[25]), 2.5, 1e-9);
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 34u);
  EXPECT_EQ(r[12], "");
  EXPECT_EQ(r[23], "");
  EXPECT_EQ(r[26], "");
  EXPECT_EQ(r[32], "2");
  EXPECT_EQ(r[33], "1");
  EXPECT_FALSE(std::getline(in, line));
  std::filesystem::remove(path);
}

TEST(CsvLog, DetectorColumnsSayHowManyTagsWereTrackedAndWhetherAFullSearchRan) {
  const auto path = std::filesystem::temp_directory_path() / "tagtruth_test_csv_detector.csv";
  CsvLog log;
  std::string error;
  ASSERT_TRUE(log.open(path.string(), error)) << error;
  core::AttitudeSample s;
  CsvDetectionColumns d;
  d.tags_tracked = 6;
  d.full_search = true;
  d.tracking = "tracked";
  log.write(nullptr, 1.0, std::nan(""), s, nullptr, &d);
  log.write(nullptr, 1.1, std::nan(""), s);  // without them: empty
  log.close();
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = split(line);
  ASSERT_EQ(header.size(), 34u);
  EXPECT_EQ(header[29], "tags_tracked");
  EXPECT_EQ(header[30], "full_search");
  EXPECT_EQ(header[31], "tracking");
  std::getline(in, line);
  std::vector<std::string> r = split(line);
  ASSERT_EQ(r.size(), 34u) << line;
  EXPECT_EQ(r[29], "6");
  EXPECT_EQ(r[30], "1");
  EXPECT_EQ(r[31], "tracked");
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 34u) << line;
  EXPECT_EQ(r[29], "");
  EXPECT_EQ(r[31], "");
  std::filesystem::remove(path);
}

TEST(CsvLog, UnwritablePathIsAnError) {
  CsvLog log;
  std::string error;
  EXPECT_FALSE(log.open("/nonexistent-dir/x.csv", error));
  EXPECT_NE(error.find("/nonexistent-dir/x.csv"), std::string::npos);
}

}  // namespace
}  // namespace tagtruth::firmware

namespace tagtruth::firmware {
namespace {

TEST(CsvLog, SmoothedColumnsFollowTheForwardOnes) {
  const auto path = std::filesystem::temp_directory_path() / "tagtruth_test_csv_smoothed.csv";
  CsvLog log;
  std::string error;
  ASSERT_TRUE(log.open(path.string(), error, true)) << error;
  core::AttitudeSample s;
  s.flags = core::kFlagFilterInitialised;
  SmoothedColumns c;
  c.valid = true;
  c.attitude = {core::deg2rad(1.0), core::deg2rad(2.0), core::deg2rad(-3.0)};
  c.body_rates = core::Vec3(0, 0, core::deg2rad(12.0));
  c.sigma_attitude = core::Vec3::Constant(core::deg2rad(0.02));
  c.sigma_body_rates = core::Vec3::Constant(core::deg2rad(0.2));
  c.outlier = true;
  log.write("a.pgm", 1.0, std::nan(""), s, &c);
  log.write("b.pgm", 1.1, std::nan(""), s, nullptr);
  log.close();
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = split(line);
  ASSERT_EQ(header.size(), 34u + 13u);
  EXPECT_EQ(header[34], "smoothed_roll_deg");
  EXPECT_EQ(header[39], "smoothed_r_dps");
  EXPECT_EQ(header[40], "smoothed_sigma_roll_deg");
  EXPECT_EQ(header[46], "smoothed_outlier");
  std::getline(in, line);
  std::vector<std::string> r = split(line);
  ASSERT_EQ(r.size(), 47u) << line;
  EXPECT_NEAR(std::stod(r[34]), 1.0, 1e-4);
  EXPECT_NEAR(std::stod(r[36]), -3.0, 1e-4);
  EXPECT_NEAR(std::stod(r[39]), 12.0, 1e-4);
  EXPECT_NEAR(std::stod(r[40]), 0.02, 1e-5);
  EXPECT_EQ(r[46], "1");
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 47u) << line;
  EXPECT_EQ(r[34], "");
  EXPECT_EQ(r[46], "");
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace tagtruth::firmware
