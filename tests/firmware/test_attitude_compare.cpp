// tagtruth compare (compare/attitude_compare.hpp, compare/estimate_log.hpp): a synthetic
// testbed log made from the simulated testbed's motion, with a known misalignment, noise,
// clock offset and gaps, against a truth log written by the CSV logger itself. compare
// must recover what was put in; bad inputs must be refused with the file and the line.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "compare/attitude_compare.hpp"
#include "compare/estimate_log.hpp"
#include "logging/csv_log_writer.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/sim/motion_profile.hpp"
#include "tagtruth_process.hpp"

namespace tagtruth::firmware {
namespace {

namespace fs = std::filesystem;
using core::Mat3;
using core::Vec3;

// What the synthetic testbed log carries.
constexpr double kUtcEpoch = 1'797'400'000.0;  // the truth's utc_s = t_s + this
constexpr double kOffsetS = 0.037;             // truth time = testbed time + this
constexpr double kMisalignDeg = 0.5;
constexpr double kNoiseDegPerAxis = 0.2;
constexpr double kTruthSigmaDeg = 0.015;
const Vec3 kMisalignAxis = Vec3(1.0, 2.0, -1.0).normalized();

class AttitudeCompare : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("tagtruth_compare_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string write(const std::string& name, const std::string& text) const {
    std::ofstream(dir_ / name) << text;
    return path(name);
  }

  // The truth log: 60 s of the simulator's manoeuvres at 30 fps through CsvLog, the first
  // rows before the filter initialised, and 1.5 s without frames (a truth gap).
  std::string writeTruth() const {
    CsvLog log;
    std::string error;
    EXPECT_TRUE(log.open(path("truth.csv"), error)) << error;
    const platform::sim::MotionProfile motion;
    for (int k = 0; k <= 1800; ++k) {
      const double t = 100.0 + k / 30.0;
      if (t > 130.0 && t < 131.5) continue;
      const platform::sim::Truth truth = motion.at(t);
      core::AttitudeSample s;
      s.sequence = static_cast<std::uint64_t>(k);
      s.flags = k < 3 ? 0u : core::kFlagFilterInitialised;
      s.attitude = truth.attitude;
      s.body_rates = truth.body_rates;
      s.sigma_attitude = Vec3::Constant(core::deg2rad(kTruthSigmaDeg));
      log.write(nullptr, t, t + kUtcEpoch, s);
    }
    log.close();
    return path("truth.csv");
  }

  // The testbed's log at 50 Hz on its own clock (truth time - kOffsetS), from 5 s before
  // the truth to 5 s after it, with a 2 s hole: R = R_truth · R_misalign · exp([n]×).
  // quaternion: q_wxyz with every other quaternion negated (the same rotation), else
  // euler321_deg.
  std::string writeTestbed(bool quaternion, double extra_offset_s = 0.0) const {
    const platform::sim::MotionProfile motion;
    std::mt19937 rng(20261216);
    std::normal_distribution<double> noise(0.0, core::deg2rad(kNoiseDegPerAxis));
    const Mat3 misalign = core::expSO3(core::deg2rad(kMisalignDeg) * kMisalignAxis);
    std::ostringstream out;
    out << (quaternion ? "time,status,qw,qx,qy,qz\n" : "time,roll,pitch,yaw,status\n");
    char line[256];
    for (int k = 0; k < 3500; ++k) {
      const double t_truth = 95.0 + k / 50.0;
      if (t_truth > 140.0 && t_truth < 142.0) continue;
      const Vec3 n(noise(rng), noise(rng), noise(rng));
      const Mat3 R =
          core::rotationFromEuler321(motion.at(t_truth).attitude) * misalign * core::expSO3(n);
      const double t_own = t_truth + kUtcEpoch - kOffsetS + extra_offset_s;
      if (quaternion) {
        core::Quat q(R);
        if (k % 2 == 1) q.coeffs() = -q.coeffs();
        std::snprintf(line, sizeof line, "%.6f,ok,%.9f,%.9f,%.9f,%.9f\n", t_own, q.w(), q.x(),
                      q.y(), q.z());
      } else {
        const core::Euler321 e = core::euler321FromRotation(R);
        std::snprintf(line, sizeof line, "%.6f,%.6f,%.6f,%.6f,ok\n", t_own, core::rad2deg(e.roll),
                      core::rad2deg(e.pitch), core::rad2deg(e.yaw));
      }
      out << line;
    }
    return write(quaternion ? "theirs_q.csv" : "theirs_e.csv", out.str());
  }

  fs::path dir_;
};

void expectRecovered(const CompareResult& r) {
  std::printf(
      "recovered: bias %.4f deg (put in %.2f), noise RMS %.4f deg per axis %.4f %.4f %.4f "
      "(put in %.2f), offset %.6f s +- %.6f s (put in %.3f), %zu compared\n",
      core::rad2deg(r.bias_angle), kMisalignDeg, core::rad2deg(r.noise_rms),
      core::rad2deg(r.noise_rms_axis[0]), core::rad2deg(r.noise_rms_axis[1]),
      core::rad2deg(r.noise_rms_axis[2]), kNoiseDegPerAxis, r.offset_s, r.offset_sigma_s, kOffsetS,
      r.compared);
  EXPECT_NEAR(core::rad2deg(r.bias_angle), kMisalignDeg, 0.02);
  EXPECT_GT(r.bias_axis.dot(kMisalignAxis), std::cos(core::deg2rad(3.0)))
      << r.bias_axis.transpose();
  for (int a = 0; a < 3; ++a)
    EXPECT_NEAR(core::rad2deg(r.noise_rms_axis[a]), kNoiseDegPerAxis, 0.1 * kNoiseDegPerAxis) << a;
  EXPECT_NEAR(core::rad2deg(r.noise_rms), std::sqrt(3.0) * kNoiseDegPerAxis,
              0.1 * std::sqrt(3.0) * kNoiseDegPerAxis);
  EXPECT_NEAR(core::rad2deg(r.truth_sigma_rms), std::sqrt(3.0) * kTruthSigmaDeg, 1e-4);
}

TEST_F(AttitudeCompare, RecoversMisalignmentNoiseAndClockOffsetFromAQuaternionLog) {
  TruthLog truth;
  std::string error;
  ASSERT_TRUE(readTruthLog(writeTruth(), TruthTime::kUtc, truth, error)) << error;
  EXPECT_FALSE(truth.smoothed);
  AttitudeFormat format;
  ASSERT_TRUE(parseAttitudeFormat("q_wxyz:qw,qx,qy,qz", format, error)) << error;
  std::vector<EstimateSample> est;
  ASSERT_TRUE(readEstimateLog(writeTestbed(true), "time", format, est, error)) << error;
  CompareOptions o;
  o.estimate_offset = true;
  CompareResult r;
  ASSERT_TRUE(compareAttitude(truth.samples, est, o, r, error)) << error;
  EXPECT_NEAR(r.offset_s, kOffsetS, 0.002);
  EXPECT_GT(r.offset_sigma_s, 0.0);
  EXPECT_LT(r.offset_sigma_s, 0.002);
  // The estimate's honesty: the error of the recovered offset within 4 of its sigma.
  EXPECT_LT(std::abs(r.offset_s - kOffsetS), 4.0 * r.offset_sigma_s + 1e-4);
  expectRecovered(r);
  // 5 s before and after the truth, and its first 0.1 s without an estimate: 505 samples
  // outside; the 1.5 s truth gap (between the frames either side of it, 1.533 s) holds
  // about 77 at 50 Hz.
  EXPECT_NEAR(static_cast<double>(r.outside), 505.0, 3.0);
  EXPECT_NEAR(static_cast<double>(r.gap), 77.0, 3.0);
  EXPECT_NEAR(r.gap_threshold_s, 3.0 / 30.0, 1e-6);
  for (const SampleError& s : r.samples)
    if (s.truth_t_s > kUtcEpoch + 130.05 && s.truth_t_s < kUtcEpoch + 131.45) {
      EXPECT_EQ(s.flag, SampleFlag::kGap) << s.truth_t_s - kUtcEpoch;
    }
}

TEST_F(AttitudeCompare, RecoversTheSameFromAnEulerLogWithAGivenOffset) {
  TruthLog truth;
  std::string error;
  ASSERT_TRUE(readTruthLog(writeTruth(), TruthTime::kUtc, truth, error)) << error;
  AttitudeFormat format;
  ASSERT_TRUE(parseAttitudeFormat("euler321_deg:roll,pitch,yaw", format, error)) << error;
  std::vector<EstimateSample> est;
  ASSERT_TRUE(readEstimateLog(writeTestbed(false), "time", format, est, error)) << error;
  CompareOptions o;
  o.estimate_offset = true;
  CompareResult estimated;
  ASSERT_TRUE(compareAttitude(truth.samples, est, o, estimated, error)) << error;
  EXPECT_NEAR(estimated.offset_s, kOffsetS, 0.002);
  expectRecovered(estimated);
  o.estimate_offset = false;
  o.offset_s = kOffsetS;
  CompareResult given;
  ASSERT_TRUE(compareAttitude(truth.samples, est, o, given, error)) << error;
  EXPECT_FALSE(given.offset_estimated);
  expectRecovered(given);
  // Without the offset, the motion smears the error: the noise grows.
  o.offset_s = 0.0;
  CompareResult unaligned;
  ASSERT_TRUE(compareAttitude(truth.samples, est, o, unaligned, error)) << error;
  EXPECT_GT(unaligned.noise_rms, 1.3 * given.noise_rms);
}

TEST_F(AttitudeCompare, FindsAnOffsetOfSecondsAroundTheGivenOne) {
  TruthLog truth;
  std::string error;
  ASSERT_TRUE(readTruthLog(writeTruth(), TruthTime::kUtc, truth, error)) << error;
  AttitudeFormat format;
  ASSERT_TRUE(parseAttitudeFormat("q_wxyz:qw,qx,qy,qz", format, error)) << error;
  std::vector<EstimateSample> est;
  // The testbed's clock 12.5 s behind: the scan is centred at --time-offset 12.
  ASSERT_TRUE(readEstimateLog(writeTestbed(true, -12.5), "time", format, est, error)) << error;
  CompareOptions o;
  o.estimate_offset = true;
  o.offset_s = 12.0;
  CompareResult r;
  ASSERT_TRUE(compareAttitude(truth.samples, est, o, r, error)) << error;
  EXPECT_NEAR(r.offset_s, 12.5 + kOffsetS, 0.002);
}

TEST(EulerSequence, ThreeTwoOneIsTheDesignConventionAndOthersFollowTheirAxes) {
  const Vec3 a(core::deg2rad(10), core::deg2rad(-20), core::deg2rad(30));
  const Mat3 R321 = rotationFromEulerSequence("321", a);
  EXPECT_LT((R321 - core::rotationFromEuler321({a[0], a[1], a[2]})).norm(), 1e-12);
  const Mat3 R313 = rotationFromEulerSequence("313", a);
  EXPECT_LT((R313 - core::rotZ(a[2]) * core::rotX(a[1]) * core::rotZ(a[0])).norm(), 1e-12);
  EXPECT_TRUE(validEulerSequence("123"));
  EXPECT_FALSE(validEulerSequence("112"));
  EXPECT_FALSE(validEulerSequence("324"));
  AttitudeFormat f;
  std::string error;
  EXPECT_TRUE(parseAttitudeFormat("euler313_rad:a,b,c", f, error)) << error;
  EXPECT_FALSE(f.degrees);
  EXPECT_FALSE(parseAttitudeFormat("euler331_deg:a,b,c", f, error));
  EXPECT_NE(error.find("'331' is not an Euler axis sequence"), std::string::npos) << error;
  EXPECT_FALSE(parseAttitudeFormat("q_wxyz:w,x,y", f, error));
  EXPECT_NE(error.find("needs 4 columns, got 3"), std::string::npos) << error;
  EXPECT_FALSE(parseAttitudeFormat("dcm:a", f, error));
  EXPECT_NE(error.find("unknown format 'dcm'"), std::string::npos) << error;
}

TEST(EstimateLog, ScalarLastQuaternionsReadAsTheSameRotation) {
  AttitudeFormat wxyz, xyzw;
  std::string error;
  ASSERT_TRUE(parseAttitudeFormat("q_wxyz:w,x,y,z", wxyz, error));
  ASSERT_TRUE(parseAttitudeFormat("q_xyzw:x,y,z,w", xyzw, error));
  const std::string text = "t,x,y,z,w\n1.0,0.1,0.2,0.3,0.9273618495\n";
  std::vector<EstimateSample> a, b, c;
  ASSERT_TRUE(parseEstimateLog(text, "a.csv", "t", wxyz, a, error)) << error;
  ASSERT_TRUE(parseEstimateLog(text, "a.csv", "t", xyzw, b, error)) << error;
  EXPECT_NEAR(b[0].q_IB.w(), 0.9273618495, 1e-9);
  EXPECT_NEAR(b[0].q_IB.x(), 0.1, 1e-9);
  EXPECT_NEAR(a[0].q_IB.angularDistance(b[0].q_IB), 0.0, 1e-9);
  // The same columns read scalar first: another rotation.
  AttitudeFormat wrong;
  ASSERT_TRUE(parseAttitudeFormat("q_wxyz:x,y,z,w", wrong, error));
  ASSERT_TRUE(parseEstimateLog(text, "a.csv", "t", wrong, c, error)) << error;
  EXPECT_NEAR(c[0].q_IB.w(), 0.1, 1e-9);
  EXPECT_GT(c[0].q_IB.angularDistance(b[0].q_IB), 1.0);
}

// Each bad input is refused by the command with exit code 2 and a message naming the file
// and the line.
class CompareBadInput : public AttitudeCompare {
 protected:
  std::string runCompare(const std::string& theirs, const std::string& attitude,
                         const std::string& time_column, int& code) {
    testing::TagtruthProcess p({"compare", truth_, theirs, "--time-column", time_column,
                                "--attitude", attitude, "--json"});
    code = p.wait(60000);
    return p.output();
  }
  void SetUp() override {
    AttitudeCompare::SetUp();
    truth_ = writeTruth();
  }
  std::string truth_;
};

TEST_F(CompareBadInput, EachIsAClearErrorNamingFileAndLine) {
  const std::string q = "q_wxyz:qw,qx,qy,qz";
  const std::string h = "t,qw,qx,qy,qz\n";
  const std::string ok1 = "1797400110.0,1,0,0,0\n", ok2 = "1797400110.1,1,0,0,0\n";
  struct Case {
    std::string name, body, attitude, time_column, expect;
  };
  const std::vector<Case> cases = {
      {"unsorted.csv", h + ok2 + ok1, q, "t",
       "unsorted.csv:3: column 't': 1797400110.000000 is before the time of line 2"},
      {"duplicate.csv", h + ok1 + ok1, q, "t",
       "duplicate.csv:3: column 't': 1797400110.000000 repeats the time of line 2"},
      {"nan.csv", h + ok1 + "1797400110.1,nan,0,0,0\n", q, "t",
       "nan.csv:3: column 'qw': 'nan' is not a finite number"},
      {"norm.csv", h + ok1 + "1797400110.1,1.2,0,0,0\n", q, "t",
       "norm.csv:3: the quaternion (1.2, 0, 0, 0) has norm 1.2, not 1"},
      {"column.csv", h + ok1, "q_wxyz:qw,qx,qy,qq", "t",
       "column.csv:1: no column 'qq' in the header"},
      {"timecol.csv", h + ok1, q, "utc", "timecol.csv:1: no column 'utc' in the header"},
      {"nooverlap.csv", h + "1897400110.0,1,0,0,0\n1897400110.1,1,0,0,0\n", q, "t",
       "nooverlap.csv against " + truth_ + ": no sample overlaps the truth"},
      {"empty.csv", h, q, "t", "empty.csv: no rows after the header"},
  };
  for (const Case& c : cases) {
    const std::string file = write(c.name, c.body);
    int code = 0;
    const std::string out = runCompare(file, c.attitude, c.time_column, code);
    EXPECT_EQ(code, 2) << c.name << ": " << out;
    EXPECT_NE(out.find(file.substr(0, file.size() - c.name.size()) + c.expect), std::string::npos)
        << c.name << ": " << out;
  }
  // A file that is not there: a runtime failure, exit 1, with its name.
  {
    testing::TagtruthProcess missing(
        {"compare", truth_, path("missing.csv"), "--time-column", "t", "--attitude", q});
    EXPECT_EQ(missing.wait(60000), 1);
    EXPECT_NE(missing.output().find(path("missing.csv") + ": cannot open"), std::string::npos)
        << missing.output();
  }
  // The truth itself: a log without utc_s for --truth-time utc_s.
  const std::string old = write("old.csv",
                                "frame,t_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,"
                                "sigma_roll_deg,sigma_pitch_deg,sigma_yaw_deg,meas_roll_deg,"
                                "meas_pitch_deg,meas_yaw_deg,tags,outlier\n");
  testing::TagtruthProcess p(
      {"compare", old, write("x.csv", h + ok1), "--time-column", "t", "--attitude", q});
  EXPECT_EQ(p.wait(60000), 2);
  EXPECT_NE(p.output().find(old + ":1: the log has no utc_s column"), std::string::npos)
      << p.output();
}

TEST_F(CompareBadInput, JsonCarriesTheDocumentedFieldsAndTheFiguresMatch) {
  const std::string theirs = writeTestbed(true);
  testing::TagtruthProcess p({"compare", truth_, theirs, "--time-column", "time", "--attitude",
                              "q_wxyz:qw,qx,qy,qz", "--estimate-offset", "--json", "-o",
                              path("c.html"), "--errors", path("e.csv")});
  ASSERT_EQ(p.wait(120000), 0) << p.output();
  const nlohmann::json j = nlohmann::json::parse(p.output());
  for (const char* key :
       {"samples", "flagged", "bias_deg", "noise_rms_deg", "error_rms_deg", "error_p95_deg",
        "error_max_deg", "offset_s", "offset_sigma_s", "truth_sigma_rms_deg"})
    EXPECT_TRUE(j.at(key).is_number()) << key;
  EXPECT_TRUE(j.at("bias_axis").is_array());
  EXPECT_EQ(j.at("bias_axis").size(), 3u);
  EXPECT_NEAR(j.at("bias_deg").get<double>(), kMisalignDeg, 0.02);
  EXPECT_NEAR(j.at("offset_s").get<double>(), kOffsetS, 0.002);
  EXPECT_NEAR(j.at("noise_rms_deg").get<double>(), std::sqrt(3.0) * kNoiseDegPerAxis,
              0.1 * std::sqrt(3.0) * kNoiseDegPerAxis);
  EXPECT_GE(j.at("error_max_deg").get<double>(), j.at("error_p95_deg").get<double>());
  // The report and the per-sample errors.
  std::ifstream html(path("c.html"));
  const std::string page((std::istreambuf_iterator<char>(html)), std::istreambuf_iterator<char>());
  for (const char* id :
       {"error-angle", "error-axes", "error-histogram", "offset-scan", "offset-scan-fine"})
    EXPECT_NE(page.find(std::string("id=\"") + id + "\""), std::string::npos) << id;
  EXPECT_EQ(page.find("<script"), std::string::npos);
  std::ifstream errors(path("e.csv"));
  std::string line;
  std::getline(errors, line);
  EXPECT_EQ(line.rfind("line,t_s,truth_t_s,flag,error_deg,", 0), 0u) << line;
  std::size_t rows = 0;
  while (std::getline(errors, line)) ++rows;
  EXPECT_EQ(rows, j.at("samples").get<std::size_t>() + j.at("flagged").get<std::size_t>());
}

}  // namespace
}  // namespace tagtruth::firmware
