// End to end: `tagtruth calibrate` on the simulated plate at the tower's six slots, the
// stored record against the simulator's known camera placement, then `tagtruth run` on
// the simulated testbed with that calibration against the truth. Also the interactive
// procedure driven through a real pty (a wrong angle entered, named, redone), and a
// replay of rendered plate frames given as contiguous runs and as subfolders.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <pty.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "calibration/calibration_store_access.hpp"
#include "shell.hpp"
#include "tagtruth/core/calibration/calibration_plate.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "tagtruth_process.hpp"
#include "temp_dir.hpp"

using namespace tagtruth;
namespace fs = std::filesystem;

namespace {

using tagtruth::testing::TempDir;

const std::string kTagtruth = tagtruth::testing::tagtruthCommand();

using RunResult = tagtruth::testing::ShellResult;

// stdin from /dev/null unless the command pipes its own input.
RunResult runCommand(const std::string& cmd, bool own_stdin = false) {
  return tagtruth::testing::runShell(own_stdin ? cmd : cmd + " </dev/null");
}

std::string writeConfig(const fs::path& dir, const std::string& store) {
  const fs::path cfg = dir / "sim.toml";
  std::ofstream(cfg) << "[camera]\nsource = \"sim\"\n\n[calibration]\nstore = \"" << store
                     << "\"\n";
  return cfg.string();
}

double calibrationErrorDeg(const core::Mat3& R_IC_est) {
  const core::Mat3 truth = platform::sim::defaultScenario().R_IC;
  return core::rad2deg(core::rotationAngleBetween(R_IC_est, truth));
}

core::CalibrationRecord readRecord(const std::string& store) {
  core::CalibrationRecord r;
  std::string msg;
  EXPECT_EQ(firmware::readCalibrationRecord(store, r, msg), firmware::StoreReadResult::kOk) << msg;
  return r;
}

// Attitude error of a run's CSV log against the simulator's truth: RMS and max of the
// angle between filtered R_IB and true R_IB, frames after the first `skip`.
struct AttitudeError {
  double rms_deg = 0, max_deg = 0;
  int rows = 0;
};
AttitudeError attitudeError(const std::string& csv_path, int skip) {
  AttitudeError e;
  std::ifstream in(csv_path);
  std::string line;
  if (!std::getline(in, line)) return e;
  std::map<std::string, int> col;
  {
    std::stringstream ss(line);
    std::string name;
    int i = 0;
    while (std::getline(ss, name, ',')) col[name] = i++;
  }
  const platform::sim::SimCamera truth_cam(platform::sim::defaultScenario(), {});
  double sq = 0;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string x;
    while (std::getline(ss, x, ',')) f.push_back(x);
    if (f.size() < col.size() - 1) continue;
    const auto seq = std::stoull(f[static_cast<std::size_t>(col["frame"])]);
    if (seq < static_cast<unsigned long long>(skip)) continue;
    const core::Euler321 est{
        core::deg2rad(std::stod(f[static_cast<std::size_t>(col["roll_deg"])])),
        core::deg2rad(std::stod(f[static_cast<std::size_t>(col["pitch_deg"])])),
        core::deg2rad(std::stod(f[static_cast<std::size_t>(col["yaw_deg"])]))};
    const platform::sim::Truth t = truth_cam.truthForSequence(seq);
    const double a = core::rad2deg(core::rotationAngleBetween(
        core::rotationFromEuler321(est), core::rotationFromEuler321(t.attitude)));
    sq += a * a;
    e.max_deg = std::max(e.max_deg, a);
    ++e.rows;
  }
  e.rms_deg = e.rows ? std::sqrt(sq / e.rows) : 0.0;
  return e;
}

}  // namespace

TEST(CalibrateE2E, SimulatedPlateAtSixSlotsThenRunWithTheStoredCalibration) {
  TempDir dir;
  const std::string store = (dir.path / "store.img").string();
  const std::string cfg = writeConfig(dir.path, store);
  const RunResult cal =
      runCommand(kTagtruth + " calibrate --config " + cfg + " --yes --frames-per-placement 10");
  ASSERT_EQ(cal.code, 0) << cal.out;
  EXPECT_NE(cal.out.find("R_IC (camera -> inertial):"), std::string::npos);
  EXPECT_NE(cal.out.find("3-2-1 Euler angles"), std::string::npos);
  EXPECT_NE(cal.out.find("saved to"), std::string::npos);

  const core::CalibrationRecord r = readRecord(store);
  ASSERT_TRUE(r.has_extrinsics);
  ASSERT_TRUE(r.has_intrinsics);
  ASSERT_EQ(r.placement_count, 6u);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(r.placements[i].plate_attitude_deg.yaw, 60.0 * static_cast<double>(i));
    EXPECT_EQ(r.placements[i].tags, 4);
  }
  const double err = calibrationErrorDeg(r.R_IC);
  std::cout << "[ figure ] R_IC error vs sim truth: " << err << " deg (RMS residual " << r.rms_deg
            << " deg)\n";
  ::testing::Test::RecordProperty("R_IC_error_deg", std::to_string(err));
  EXPECT_LE(err, 0.1);
  EXPECT_LT(r.rms_deg, 0.1);
  EXPECT_EQ(r.intrinsics.fx, platform::sim::defaultScenario().intrinsics.fx);

  // The pipeline with the stored calibration vs the same run with the simulator's own
  // R_IC: the calibration must not add error of its own.
  const std::string csv = (dir.path / "run.csv").string();
  const RunResult run =
      runCommand(kTagtruth + " run --no-live --config " + cfg + " --frames 150 --csv " + csv);
  ASSERT_EQ(run.code, 0) << run.out;
  EXPECT_NE(run.out.find(store), std::string::npos) << "run did not say it used the store:\n"
                                                    << run.out;
  const AttitudeError with_store = attitudeError(csv, 30);

  const fs::path base_cfg = dir.path / "sim-truth.toml";
  std::ofstream(base_cfg) << "[camera]\nsource = \"sim\"\n";
  const std::string base_csv = (dir.path / "base.csv").string();
  const RunResult base = runCommand(kTagtruth + " run --no-live --config " + base_cfg.string() +
                                    " --frames 150 --csv " + base_csv);
  ASSERT_EQ(base.code, 0) << base.out;
  const AttitudeError with_truth = attitudeError(base_csv, 30);
  std::cout << "[ figure ] body attitude error with the stored calibration: RMS "
            << with_store.rms_deg << " deg, max " << with_store.max_deg << " deg over "
            << with_store.rows << " frames; with the sim's true R_IC: RMS " << with_truth.rms_deg
            << " deg, max " << with_truth.max_deg << " deg over " << with_truth.rows << "\n";
  ASSERT_GT(with_store.rows, 100);
  ASSERT_GT(with_truth.rows, 100);
  EXPECT_LT(with_store.rms_deg, with_truth.rms_deg + 0.15);
}

TEST(CalibrateE2E, NoCalibrationMakesRunRefuseUnlessCameraFrame) {
  TempDir dir;
  const std::string store = (dir.path / "empty.img").string();
  const std::string cfg = writeConfig(dir.path, store);
  const RunResult run = runCommand(kTagtruth + " run --no-live --config " + cfg + " --frames 5");
  EXPECT_NE(run.code, 0);
  EXPECT_NE(run.out.find("no calibration"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("not calibrated yet"), std::string::npos) << run.out;
  // Asked explicitly, it runs in the camera frame instead.
  const RunResult cam =
      runCommand(kTagtruth + " run --no-live --config " + cfg + " --frames 3 --camera-frame");
  EXPECT_EQ(cam.code, 0) << cam.out;
  EXPECT_NE(cam.out.find("camera frame"), std::string::npos) << cam.out;
}

namespace {

// Reads from the pty until `needle` appears after `from`; returns its end offset or npos.
std::size_t expectOutput(int fd, std::string& seen, std::size_t from, const std::string& needle,
                         int timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  while (true) {
    const std::size_t at = seen.find(needle, from);
    if (at != std::string::npos) return at + needle.size();
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return std::string::npos;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char buf[4096];
    const ssize_t n = ::read(fd, buf, sizeof(buf));
    if (n <= 0) return std::string::npos;  // child closed the pty
    seen.append(buf, static_cast<std::size_t>(n));
  }
}

void send(int fd, const std::string& text) {
  ASSERT_EQ(::write(fd, text.data(), text.size()), static_cast<ssize_t>(text.size()));
}

}  // namespace

TEST(CalibrateE2E, InteractiveThroughAPtyNamesAWrongAngleAndRedoesIt) {
  TempDir dir;
  const std::string store = (dir.path / "store.img").string();
  const std::string cfg = writeConfig(dir.path, store);
  int master = -1;
  const pid_t pid = ::forkpty(&master, nullptr, nullptr, nullptr);
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::execl(tagtruth::testing::tagtruthBinary().c_str(), "tagtruth", "calibrate", "--config",
            cfg.c_str(), "--frames-per-placement", "4", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::string seen;
  std::size_t pos = 0;
  auto step = [&](const std::string& needle, const std::string& answer) {
    const std::size_t at = expectOutput(master, seen, pos, needle, 120);
    if (at == std::string::npos) {
      ADD_FAILURE() << "never saw '" << needle << "'; output so far:\n" << seen;
      return false;
    }
    pos = at;
    send(master, answer);
    return true;
  };
  bool ok = true;
  for (int k = 1; k <= 6 && ok; ++k) {
    ok = step("placement " + std::to_string(k) + " of 6", "") &&
         step("> ", k == 3 ? "0:0:125\n" : "\n");
  }
  // Slot 3 was entered as 125 deg while the plate sat at 120: named, and redone.
  ok = ok && step("placement 3 (yaw 125 deg) disagrees with the others", "");
  ok = ok && step("redo the placements that disagree? [Y/n]", "y\n");
  ok = ok && step("placement 3 of 6", "") && step("> ", "\n");
  ok = ok && step("write this calibration to " + store + "? [y/N]", "y\n");
  ok = ok && step("saved to", "");
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(master);
  ASSERT_TRUE(ok);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << seen;
  EXPECT_NE(seen.find("plate tags"), std::string::npos);  // live feedback while capturing
  const core::CalibrationRecord r = readRecord(store);
  ASSERT_EQ(r.placement_count, 6u);
  EXPECT_EQ(r.placements[2].plate_attitude_deg.yaw, 120.0);
  EXPECT_LE(calibrationErrorDeg(r.R_IC), 0.1);
}

TEST(CalibrateE2E, InteractiveDeclineSavesNothing) {
  TempDir dir;
  const std::string store = (dir.path / "store.img").string();
  const std::string cfg = writeConfig(dir.path, store);
  // Through a pipe this time: every prompt's answer queued up front, "n" at the end.
  const RunResult r =
      runCommand("printf '\\n\\n\\n\\n\\n\\nn\\n' | " + kTagtruth + " calibrate --config " + cfg +
                     " --frames-per-placement 2 " + "--angles 0,60,120,180,240,300",
                 true);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("not saved"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(store));
}

TEST(CalibrateE2E, ReplayOfPlateFramesAsRunsAndAsSubfolders) {
  TempDir dir;
  // Render the plate at the six slots with the simulator into PGM files: 3 frames each.
  platform::sim::SimCamera cam(platform::sim::defaultScenario(), {});
  const core::CameraIntrinsics K = platform::sim::defaultScenario().intrinsics;
  std::vector<std::uint8_t> px(static_cast<std::size_t>(K.width) * K.height);
  const fs::path runs = dir.path / "runs";
  const fs::path subs = dir.path / "subs";
  fs::create_directories(runs);
  for (int slot = 0; slot < 6; ++slot) {
    cam.showCalibrationPlate(slot, core::defaultCalibrationPlate());
    fs::create_directories(subs / ("slot" + std::to_string(slot)));
    for (int f = 0; f < 3; ++f) {
      cam.renderFrame(static_cast<std::uint64_t>(slot * 3 + f), px.data(), K.width);
      char name[32];
      std::snprintf(name, sizeof(name), "f%03d.pgm", slot * 3 + f);
      for (const fs::path& p : {runs / name, subs / ("slot" + std::to_string(slot)) / name}) {
        std::ofstream o(p, std::ios::binary);
        o << "P5\n" << K.width << " " << K.height << "\n255\n";
        o.write(reinterpret_cast<const char*>(px.data()), static_cast<std::streamsize>(px.size()));
      }
    }
  }
  // A replay needs the intrinsics from the config (the camera is not the simulator).
  const fs::path cfg = dir.path / "replay.toml";
  std::ofstream(cfg) << "[camera]\nsource = \"replay:" << runs.string() << "\"\nwidth = " << K.width
                     << "\nheight = " << K.height << "\nfx = " << K.fx << "\nfy = " << K.fy
                     << "\ncx = " << K.cx << "\ncy = " << K.cy << "\ndistortion = ["
                     << K.distortion[0] << ", " << K.distortion[1] << ", " << K.distortion[2]
                     << ", " << K.distortion[3] << ", " << K.distortion[4] << "]\n";
  for (const fs::path& src : {runs, subs}) {
    const std::string store = (dir.path / (src.filename().string() + ".img")).string();
    const RunResult r = runCommand(
        kTagtruth + " calibrate --config " + cfg.string() + " --replay " + src.string() +
        " --yes " + (src == runs ? "--frames-per-placement 3 " : "") + "--store " + store);
    ASSERT_EQ(r.code, 0) << r.out;
    const core::CalibrationRecord rec = readRecord(store);
    EXPECT_LE(calibrationErrorDeg(rec.R_IC), 0.1) << src;
    EXPECT_EQ(rec.placements[0].frames, 3);
    EXPECT_EQ(std::string(rec.camera.c_str()), "replay:" + src.string());
  }
  // Fewer frames than the runs need: a clear error, nothing stored.
  const std::string short_store = (dir.path / "short.img").string();
  const RunResult r = runCommand(kTagtruth + " calibrate --config " + cfg.string() +
                                 " --yes --frames-per-placement 4 --store " + short_store);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("the camera source ended"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(short_store));
}
