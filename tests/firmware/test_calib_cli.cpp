// `tagtruth calib show|export|import|erase|import-intrinsics` and the calibrate command's
// refusals, run as the real binary on real files.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>

#include "calibration/calibration_store_access.hpp"
#include "shell.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth_process.hpp"
#include "temp_dir.hpp"

using namespace tagtruth;
namespace fs = std::filesystem;

namespace {

using tagtruth::testing::TempDir;
const std::string kTagtruth = tagtruth::testing::tagtruthCommand();

using RunResult = tagtruth::testing::ShellResult;

RunResult run(const std::string& args) {
  return tagtruth::testing::runTagtruth(args);
}

core::CalibrationRecord sampleRecord() {
  core::CalibrationRecord r;
  r.has_extrinsics = true;
  r.R_IC =
      core::rotationFromEuler321({core::deg2rad(58.0), core::deg2rad(-1.7), core::deg2rad(-88.9)});
  r.has_intrinsics = true;
  r.intrinsics.fx = 931.25;
  r.intrinsics.distortion = {0.06, -0.12, 0.0004, -0.0003, 0.0};
  r.rms_deg = 0.0127;
  r.time_unix_s = 1797119078;
  r.placement_count = 6;
  for (std::size_t i = 0; i < 6; ++i) {
    r.placements[i].plate_attitude_deg.yaw = 60.0 * static_cast<double>(i);
    r.placements[i].residual_deg = 0.01 + 0.001 * static_cast<double>(i);
    r.placements[i].loo_residual_deg = 0.012 + 0.001 * static_cast<double>(i);
    r.placements[i].frames = 10;
    r.placements[i].tags = 4;
  }
  (void)r.camera.assign("v4l2:/dev/video0 \"C920\"");
  (void)r.tool_version.assign("tagtruth 0.1.0");
  (void)r.intrinsics_source.assign("cam.yaml");
  return r;
}

// sampleRecord() with the pivot a run kept beside it.
core::CalibrationRecord withPivot() {
  core::CalibrationRecord r = sampleRecord();
  r.has_pivot = true;
  r.pivot.p_B = core::Vec3(0.0011, -0.0007, 0.1502);
  r.pivot.p_C = core::Vec3(0.0074, 0.2125, 2.1327);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      r.pivot.cov(i, j) = (i == j ? 2e-6 : 0.0) + 1e-7 * std::cos(0.3 * (i + 1) * (j + 1));
  r.pivot.cov = 0.5 * (r.pivot.cov + r.pivot.cov.transpose()).eval();
  r.pivot.frames = 256;
  r.pivot.learnt_unix_s = 1797120000;
  return r;
}

void store(const std::string& path, const core::CalibrationRecord& r) {
  std::string msg;
  ASSERT_TRUE(firmware::writeCalibrationRecord(path, r, msg)) << msg;
}

}  // namespace

TEST(CalibCli, ShowWithoutACalibrationSaysSo) {
  TempDir d;
  const RunResult r = run("calib show --store " + (d / "none.img"));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("not calibrated yet"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "none.img"));  // show never creates a store
}

TEST(CalibCli, ShowJsonHasTheRotationAsThreeRows) {
  TempDir d;
  const core::CalibrationRecord rec = sampleRecord();
  store(d / "s.img", rec);
  const RunResult r = run("calib show --json --store " + (d / "s.img"));
  ASSERT_EQ(r.code, 0) << r.out;
  char row[64];
  for (int digits = 15; digits <= 17; ++digits) {  // shortest exact text, as calib prints
    std::snprintf(row, sizeof(row), "[[%.*g, ", digits, rec.R_IC(0, 0));
    if (std::strtod(row + 2, nullptr) == rec.R_IC(0, 0)) break;
  }
  EXPECT_NE(r.out.find(std::string("\"R_inertial_camera\": ") + row), std::string::npos) << r.out;
  for (const char* key :
       {"\"euler_deg\": {\"roll\": 5", "\"rms_deg\": 0.0127", "\"residuals\": [",
        "\"yaw_deg\": 300.0", "\"intrinsics\": {\"width\": 1280", "\"fx\": 931.25",
        "\"time_unix_s\": 1797119078", "\"camera\": \"v4l2:/dev/video0 \\\"C920\\\"\"",
        "\"tool_version\": \"tagtruth 0.1.0\""})
    EXPECT_NE(r.out.find(key), std::string::npos) << key << "\n" << r.out;
  const RunResult text = run("calib show --store " + (d / "s.img"));
  ASSERT_EQ(text.code, 0);
  EXPECT_NE(
      text.out.find("3-2-1 Euler angles: roll 58.0000 deg, pitch -1.7000 deg, yaw -88.9000 deg"),
      std::string::npos)
      << text.out;
}

TEST(CalibCli, ExportImportRoundTripsExactly) {
  TempDir d;
  const core::CalibrationRecord rec = sampleRecord();
  store(d / "a.img", rec);
  ASSERT_EQ(run("calib export " + (d / "cal.toml") + " --store " + (d / "a.img")).code, 0);
  const RunResult imp = run("calib import " + (d / "cal.toml") + " --store " + (d / "b.img"));
  ASSERT_EQ(imp.code, 0) << imp.out;
  core::CalibrationRecord back;
  std::string msg;
  ASSERT_EQ(firmware::readCalibrationRecord(d / "b.img", back, msg),
            firmware::StoreReadResult::kOk);
  EXPECT_LT(core::rotationAngleBetween(back.R_IC, rec.R_IC), 1e-12);
  EXPECT_EQ(back.intrinsics.fx, 931.25);
  EXPECT_EQ(back.intrinsics.distortion, rec.intrinsics.distortion);
  EXPECT_EQ(back.placement_count, 6u);
  EXPECT_EQ(back.placements[4].residual_deg, rec.placements[4].residual_deg);
  EXPECT_EQ(back.time_unix_s, rec.time_unix_s);
  EXPECT_STREQ(back.camera.c_str(), rec.camera.c_str());
  EXPECT_STREQ(back.intrinsics_source.c_str(), "cam.yaml");
}

TEST(CalibCli, ThePivotIsShownExportedImportedAndForgotten) {
  TempDir d;
  const core::CalibrationRecord rec = withPivot();
  store(d / "a.img", rec);
  const RunResult text = run("calib show --store " + (d / "a.img"));
  ASSERT_EQ(text.code, 0) << text.out;
  EXPECT_NE(text.out.find("pivot: p_B [0.0011 -0.0007 0.1502] m"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("from 256 frames"), std::string::npos) << text.out;
  const RunResult json = run("calib show --json --store " + (d / "a.img"));
  ASSERT_EQ(json.code, 0) << json.out;
  EXPECT_NE(json.out.find("\"pivot\": {\"p_B_m\": [0.0011, -0.0007, 0.1502]"), std::string::npos)
      << json.out;

  ASSERT_EQ(run("calib export " + (d / "cal.toml") + " --store " + (d / "a.img")).code, 0);
  ASSERT_EQ(run("calib import " + (d / "cal.toml") + " --store " + (d / "b.img")).code, 0);
  core::CalibrationRecord back;
  std::string msg;
  ASSERT_EQ(firmware::readCalibrationRecord(d / "b.img", back, msg),
            firmware::StoreReadResult::kOk);
  ASSERT_TRUE(back.has_pivot);
  EXPECT_EQ(back.pivot.p_B, rec.pivot.p_B);  // exact: 17 significant digits
  EXPECT_EQ(back.pivot.p_C, rec.pivot.p_C);
  EXPECT_EQ(back.pivot.cov, rec.pivot.cov);
  EXPECT_EQ(back.pivot.frames, 256);
  EXPECT_EQ(back.pivot.learnt_unix_s, 1797120000);

  // A damaged covariance in the file is refused, naming it.
  std::ifstream in(d / "cal.toml");
  std::string file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::size_t row = file.find("covariance_m2 = [\n  [");
  ASSERT_NE(row, std::string::npos) << file;
  file.insert(row + 21, "-");  // the first variance negative
  std::ofstream(d / "bad.toml") << file;
  const RunResult bad = run("calib import " + (d / "bad.toml") + " --store " + (d / "c.img"));
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("pivot.covariance_m2"), std::string::npos) << bad.out;
  EXPECT_FALSE(fs::exists(d / "c.img"));

  const RunResult forget = run("calib forget-pivot --store " + (d / "b.img"));
  ASSERT_EQ(forget.code, 0) << forget.out;
  ASSERT_EQ(firmware::readCalibrationRecord(d / "b.img", back, msg),
            firmware::StoreReadResult::kOk);
  EXPECT_FALSE(back.has_pivot);
  EXPECT_LT(core::rotationAngleBetween(back.R_IC, rec.R_IC), 1e-12);  // the calibration stays
  const RunResult again = run("calib forget-pivot --store " + (d / "b.img"));
  EXPECT_EQ(again.code, 0);
  EXPECT_NE(again.out.find("nothing to forget"), std::string::npos) << again.out;
}

TEST(CalibCli, ImportRejectsBadFilesNamingLineAndKey) {
  TempDir d;
  store(d / "a.img", sampleRecord());
  ASSERT_EQ(run("calib export " + (d / "cal.toml") + " --store " + (d / "a.img")).code, 0);
  std::string text;
  {
    std::ifstream in(d / "cal.toml");
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto tryImport = [&](const std::string& body) {
    std::ofstream(d / "bad.toml") << body;
    return run("calib import " + (d / "bad.toml") + " --store " + (d / "c.img"));
  };
  std::string t = text;
  t.replace(t.find("rms_deg"), 7, "rms_dge");
  RunResult r = tryImport(t);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("bad.toml:14: rms_dge: unknown key"), std::string::npos) << r.out;

  t = text;  // scale one row: no longer a rotation
  t.replace(t.find("[0."), 3, "[0.5");
  r = tryImport(t);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("R_inertial_camera: not a rotation matrix"), std::string::npos) << r.out;

  r = tryImport("format = \"something-else\"\n");
  EXPECT_NE(r.out.find("format: expected \"tagtruth-calibration\""), std::string::npos) << r.out;
  r = tryImport("format = [unclosed\n");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("bad.toml:1"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "c.img"));  // nothing was stored by any of them
}

TEST(CalibCli, EraseAsksAndThenErases) {
  TempDir d;
  store(d / "s.img", sampleRecord());
  RunResult r = run("calib erase --store " + (d / "s.img"));  // stdin is /dev/null: no
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("not erased"), std::string::npos);
  EXPECT_EQ(run("calib show --store " + (d / "s.img")).code, 0);
  r = run("calib erase --yes --store " + (d / "s.img"));
  EXPECT_EQ(r.code, 0) << r.out;
  r = run("calib show --store " + (d / "s.img"));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("no valid record (slot A: erased, slot B: erased)"), std::string::npos)
      << r.out;
}

TEST(CalibCli, ImportIntrinsicsAloneThenWithACalibration) {
  TempDir d;
  std::ofstream(d / "cam.yaml") << "image_width: 640\nimage_height: 480\ncamera_name: c920\n"
                                   "camera_matrix:\n  rows: 3\n  cols: 3\n"
                                   "  data: [800, 0, 320, 0, 801, 240, 0, 0, 1]\n"
                                   "distortion_model: plumb_bob\n"
                                   "distortion_coefficients:\n  rows: 1\n  cols: 5\n"
                                   "  data: [0.1, -0.2, 0, 0, 0]\n";
  RunResult r = run("calib import-intrinsics " + (d / "cam.yaml") + " --store " + (d / "s.img"));
  ASSERT_EQ(r.code, 0) << r.out;
  std::string msg;
  EXPECT_FALSE(firmware::loadStoredCalibration(d / "s.img", msg).has_value());
  EXPECT_NE(msg.find("intrinsics only"), std::string::npos) << msg;
  core::CalibrationRecord rec;
  ASSERT_EQ(firmware::readCalibrationRecord(d / "s.img", rec, msg), firmware::StoreReadResult::kOk);
  EXPECT_EQ(rec.intrinsics.fy, 801.0);
  EXPECT_EQ(rec.intrinsics.width, 640);

  // With an R_IC stored, importing intrinsics keeps it (and says it was made with others).
  store(d / "t.img", sampleRecord());
  r = run("calib import-intrinsics " + (d / "cam.yaml") + " --store " + (d / "t.img"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("previous intrinsics"), std::string::npos);
  const auto cal = firmware::loadStoredCalibration(d / "t.img", msg);
  ASSERT_TRUE(cal.has_value()) << msg;
  EXPECT_LT(core::rotationAngleBetween(cal->R_IC, sampleRecord().R_IC), 1e-12);
  EXPECT_EQ(cal->intrinsics.fx, 800.0);

  // New intrinsics move the pivot in C: the one kept with the calibration is dropped.
  store(d / "p.img", withPivot());
  r = run("calib import-intrinsics " + (d / "cam.yaml") + " --store " + (d / "p.img"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("pivot kept with the calibration"), std::string::npos) << r.out;
  ASSERT_EQ(firmware::readCalibrationRecord(d / "p.img", rec, msg), firmware::StoreReadResult::kOk);
  EXPECT_FALSE(rec.has_pivot);
  EXPECT_TRUE(rec.has_extrinsics);

  // Bad YAML: a clear message naming the file, nothing stored.
  std::ofstream(d / "bad.yaml") << "image_width: 640\ncamera_matrix: [1, 2\n";
  r = run("calib import-intrinsics " + (d / "bad.yaml") + " --store " + (d / "u.img"));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find(d / "bad.yaml"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("YAML syntax error"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "u.img"));
}

TEST(CalibCli, CorruptForeignAndWrongSizeStores) {
  TempDir d;
  // Two records, then a bit flip in the newest (slot B): show falls back to slot A.
  core::CalibrationRecord rec = sampleRecord();
  store(d / "s.img", rec);
  rec.rms_deg = 0.5;
  store(d / "s.img", rec);
  {
    std::fstream f(d / "s.img", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096 + 256 + 40);  // slot B payload
    char c = 0;
    f.seekg(4096 + 256 + 40);
    f.get(c);
    f.seekp(4096 + 256 + 40);
    f.put(static_cast<char>(c ^ 0x10));
  }
  RunResult r = run("calib show --store " + (d / "s.img"));
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("record A sequence 1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("RMS residual 0.0127"), std::string::npos) << r.out;
  // ... and says that it did: the newer calibration in B is lost.
  EXPECT_NE(r.out.find("note: record B is corrupt"), std::string::npos) << r.out;

  // Random bytes of the right size: foreign, reported, and calibrate-style writes refuse.
  {
    std::mt19937 rng(3);
    std::ofstream f(d / "foreign.img", std::ios::binary);
    for (int i = 0; i < 16384; ++i) f.put(static_cast<char>(rng()));
  }
  r = run("calib show --store " + (d / "foreign.img"));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("foreign data, not a tagtruth calibration store"), std::string::npos)
      << r.out;
  std::string msg;
  EXPECT_FALSE(firmware::writeCalibrationRecord(d / "foreign.img", sampleRecord(), msg));
  EXPECT_NE(msg.find("foreign"), std::string::npos) << msg;

  std::ofstream(d / "small.img") << "hello";
  r = run("calib show --store " + (d / "small.img"));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("has 5 bytes, expected 16384"), std::string::npos) << r.out;
  EXPECT_FALSE(firmware::loadStoredCalibration(d / "small.img", msg).has_value());
  // calib erase re-initialises it (docs/calibration.md): a blank store of the right
  // size that a calibration can then be written to.
  r = run("calib erase --yes --store " + (d / "small.img"));
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("replaced by a blank store of 16384 bytes"), std::string::npos) << r.out;
  EXPECT_EQ(fs::file_size(d.path / "small.img"), 16384u);
  EXPECT_FALSE(fs::exists(d.path / "small.img.new"));
  EXPECT_TRUE(firmware::writeCalibrationRecord(d / "small.img", sampleRecord(), msg)) << msg;
  EXPECT_TRUE(firmware::loadStoredCalibration(d / "small.img", msg).has_value()) << msg;
}

TEST(CalibrateCli, BadArgumentsAndUnseenPlateStoreNothing) {
  TempDir d;
  RunResult r = run("calibrate --yes --angles 0,abc --store " + (d / "s.img"));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("--angles item 2: expected a yaw angle"), std::string::npos) << r.out;
  r = run("calibrate --yes --angles 0,60 --store " + (d / "s.img"));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("at least 3 are needed"), std::string::npos) << r.out;
  r = run("calibrate --yes --frames-per-placement 0");
  EXPECT_EQ(r.code, 2);

  // Blank frames: the plate is never seen.
  fs::create_directories(d.path / "blank");
  for (int i = 0; i < 6; ++i) {
    std::ofstream o(d.path / "blank" / ("f" + std::to_string(i) + ".pgm"), std::ios::binary);
    o << "P5\n64 48\n255\n" << std::string(64 * 48, '\x80');
  }
  std::ofstream(d / "c.toml") << "[camera]\nsource = \"replay:" << (d / "blank")
                              << "\"\nwidth = 64\nheight = 48\nfx = 60.0\nfy = 60.0\n"
                                 "cx = 31.5\ncy = 23.5\n";
  r = run("calibrate --config " + (d / "c.toml") + " --yes --frames-per-placement 1 --store " +
          (d / "s.img"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("placement 1 (yaw 0 deg): plate not seen"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("nothing stored"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "s.img"));
}
