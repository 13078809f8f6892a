// The CSV log: header, one row per sample, empty fields where there is nothing to say.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "csv_log.hpp"
#include "tagtruth/core/rotation.hpp"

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
  log.write(nullptr, 1.5, s);  // filter not initialised: filtered columns empty
  s.flags = core::kFlagFilterInitialised | core::kFlagOutlierRejected | core::kFlagCalibrated;
  s.attitude = {core::deg2rad(10), core::deg2rad(-20), core::deg2rad(-170)};
  s.body_rates = core::Vec3(core::deg2rad(1), core::deg2rad(2), core::deg2rad(30));
  s.euler_rates = core::Vec3(0, 0, core::deg2rad(31));
  s.sigma_attitude = core::Vec3::Constant(core::deg2rad(0.5));
  s.sigma_body_rates = core::Vec3::Constant(core::deg2rad(2));
  s.nis_valid = true;
  s.nis = 2.5;
  log.write("frame \"7\",a.pgm", 2.0, s);
  s.has_measurement = false;
  s.pivot_state = 2;  // moved
  s.flags |= tagtruth::core::kFlagPivotPrior;
  log.write("b.pgm", 2.1, s);
  EXPECT_EQ(log.rows(), 3u);
  log.close();
  EXPECT_FALSE(log.writeFailed());

  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = split(line);
  ASSERT_EQ(header.size(), 33u);
  EXPECT_EQ(header[31], "pivot_state");
  EXPECT_EQ(header[32], "pivot_prior");
  EXPECT_EQ(line.rfind("frame,t_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,"
                       "sigma_pitch_deg,sigma_yaw_deg,meas_roll_deg,meas_pitch_deg,meas_yaw_deg,"
                       "tags,outlier,",
                       0),
            0u);
  std::getline(in, line);
  std::vector<std::string> r = split(line);
  ASSERT_EQ(r.size(), 33u) << line;
  EXPECT_EQ(r[0], "41");
  EXPECT_DOUBLE_EQ(std::stod(r[1]), 1.5);
  EXPECT_EQ(r[2], "");
  EXPECT_EQ(r[10], "");
  EXPECT_NEAR(std::stod(r[11]), 1.5, 1e-4);
  EXPECT_NEAR(std::stod(r[12]), -2.25, 1e-4);
  EXPECT_NEAR(std::stod(r[13]), 179.0, 1e-4);
  EXPECT_EQ(r[14], "5");
  EXPECT_EQ(r[15], "0");
  EXPECT_NEAR(std::stod(r[22]), 0.25, 1e-3);
  EXPECT_EQ(r[23], "16");
  EXPECT_EQ(r[24], "");  // no prediction yet: no NIS
  EXPECT_NEAR(std::stod(r[25]), 0.01, 1e-5);
  EXPECT_NEAR(std::stod(r[27]), 0.03, 1e-5);
  EXPECT_EQ(r[31], "0");
  EXPECT_EQ(r[32], "0");
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 33u) << line;
  EXPECT_EQ(r[0], "frame \"7\",a.pgm");
  EXPECT_NEAR(std::stod(r[2]), 10, 1e-4);
  EXPECT_NEAR(std::stod(r[4]), -170, 1e-4);
  EXPECT_NEAR(std::stod(r[7]), 30, 1e-4);
  EXPECT_NEAR(std::stod(r[8]), 0.5, 1e-4);
  EXPECT_EQ(r[15], "1");
  EXPECT_NEAR(std::stod(r[18]), 31, 1e-4);
  EXPECT_NEAR(std::stod(r[21]), 2, 1e-4);
  EXPECT_EQ(r[23], "21");
  EXPECT_NEAR(std::stod(r[24]), 2.5, 1e-9);
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 33u);
  EXPECT_EQ(r[11], "");
  EXPECT_EQ(r[22], "");
  EXPECT_EQ(r[25], "");
  EXPECT_EQ(r[31], "2");
  EXPECT_EQ(r[32], "1");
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
  log.write(nullptr, 1.0, s, nullptr, &d);
  log.write(nullptr, 1.1, s);  // without them: empty
  log.close();
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = split(line);
  ASSERT_EQ(header.size(), 33u);
  EXPECT_EQ(header[28], "tags_tracked");
  EXPECT_EQ(header[29], "full_search");
  EXPECT_EQ(header[30], "tracking");
  std::getline(in, line);
  std::vector<std::string> r = split(line);
  ASSERT_EQ(r.size(), 33u) << line;
  EXPECT_EQ(r[28], "6");
  EXPECT_EQ(r[29], "1");
  EXPECT_EQ(r[30], "tracked");
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 33u) << line;
  EXPECT_EQ(r[28], "");
  EXPECT_EQ(r[30], "");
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
  log.write("a.pgm", 1.0, s, &c);
  log.write("b.pgm", 1.1, s, nullptr);
  log.close();
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = split(line);
  ASSERT_EQ(header.size(), 33u + 13u);
  EXPECT_EQ(header[33], "smoothed_roll_deg");
  EXPECT_EQ(header[38], "smoothed_r_dps");
  EXPECT_EQ(header[39], "smoothed_sigma_roll_deg");
  EXPECT_EQ(header[45], "smoothed_outlier");
  std::getline(in, line);
  std::vector<std::string> r = split(line);
  ASSERT_EQ(r.size(), 46u) << line;
  EXPECT_NEAR(std::stod(r[33]), 1.0, 1e-4);
  EXPECT_NEAR(std::stod(r[35]), -3.0, 1e-4);
  EXPECT_NEAR(std::stod(r[38]), 12.0, 1e-4);
  EXPECT_NEAR(std::stod(r[39]), 0.02, 1e-5);
  EXPECT_EQ(r[45], "1");
  std::getline(in, line);
  r = split(line);
  ASSERT_EQ(r.size(), 46u) << line;
  EXPECT_EQ(r[33], "");
  EXPECT_EQ(r[45], "");
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace tagtruth::firmware
