// Replay end to end: simulated frames written as a recording (PGM + timestamps.csv), a
// configuration written out by hand (intrinsics, tags, R_inertial_camera), then
// `tagtruth replay` twice: identical CSVs, and attitudes that match the ground truth.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "tagtruth_process.hpp"

namespace {

namespace fs = std::filesystem;
using namespace tagtruth;

std::string readAll(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::string row3(const core::Mat3& R, int r) {
  char b[128];
  std::snprintf(b, sizeof(b), "[%.17g, %.17g, %.17g]", R(r, 0), R(r, 1), R(r, 2));
  return b;
}

// frames simulated frames of the scenario written as a recording in DIR/rec (PGM and
// timestamps.csv, t_s = t0 + the simulator's time), and the configuration a user would
// write for it in DIR/replay.toml.
void writeRecording(const platform::sim::TestbedScenario& s, platform::sim::SimCamera& cam,
                    const fs::path& dir, int frames, double t0) {
  fs::create_directories(dir / "rec");
  const int w = s.intrinsics.width, h = s.intrinsics.height;
  std::vector<std::uint8_t> px(static_cast<std::size_t>(w * h));
  std::ofstream ts(dir / "rec" / "timestamps.csv");
  ts << "frame,t_s\n";
  for (int i = 0; i < frames; ++i) {
    cam.renderFrame(static_cast<std::uint64_t>(i), px.data(), w);
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%05d.pgm", i);
    std::ofstream f(dir / "rec" / name, std::ios::binary);
    f << "P5\n" << w << " " << h << "\n255\n";
    f.write(reinterpret_cast<const char*>(px.data()), static_cast<std::streamsize>(px.size()));
    char t[64];
    std::snprintf(t, sizeof(t), "%.9f", t0 + cam.timeOfSequence(static_cast<std::uint64_t>(i)));
    ts << name << "," << t << "\n";
  }
  ts.close();

  std::ostringstream cfg;
  const core::CameraIntrinsics& K = s.intrinsics;
  cfg.precision(17);
  cfg << "[camera]\nsource = \"replay:" << (dir / "rec").string() << "\"\nwidth = " << K.width
      << "\nheight = " << K.height << "\nfps = " << s.fps << "\nfx = " << K.fx << "\nfy = " << K.fy
      << "\ncx = " << K.cx << "\ncy = " << K.cy << "\ndistortion = [" << K.distortion[0] << ", "
      << K.distortion[1] << ", " << K.distortion[2] << ", " << K.distortion[3] << ", "
      << K.distortion[4] << "]\n";
  for (const core::TagPlacement& t : s.layout) {
    cfg << "\n[[tags]]\nid = " << t.id << "\nsize_m = " << t.size_m << "\nposition_m = ["
        << t.p_B.x() << ", " << t.p_B.y() << ", " << t.p_B.z() << "]\nR_body_tag = ["
        << row3(t.R_BT, 0) << ", " << row3(t.R_BT, 1) << ", " << row3(t.R_BT, 2) << "]\n";
  }
  cfg << "\n[calibration]\nR_inertial_camera = [" << row3(s.R_IC, 0) << ", " << row3(s.R_IC, 1)
      << ", " << row3(s.R_IC, 2) << "]\n";
  { std::ofstream(dir / "replay.toml") << cfg.str(); }
}

TEST(ReplayE2e, RecordedSimFramesReplayDeterministicallyAndMatchTruth) {
  const fs::path dir = fs::temp_directory_path() / "tagtruth_replay_e2e";
  fs::remove_all(dir);
  const platform::sim::TestbedScenario s = platform::sim::defaultScenario();
  platform::sim::SimCamera cam(s, {});
  constexpr int kFrames = 75;
  constexpr double kT0 = 100.0;
  writeRecording(s, cam, dir, kFrames, kT0);

  const std::string bin = tagtruth::testing::tagtruthCommand();
  for (const char* out : {"a.csv", "b.csv"}) {
    const std::string cmd = bin + " replay " + (dir / "rec").string() + " --config " +
                            (dir / "replay.toml").string() + " --csv " + (dir / out).string() +
                            " > " + (dir / "summary.txt").string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << readAll(dir / "summary.txt");
  }
  const std::string summary = readAll(dir / "summary.txt");
  std::printf("%s", summary.c_str());
  EXPECT_NE(summary.find("75 frames"), std::string::npos) << summary;
  const std::string a = readAll(dir / "a.csv"), b = readAll(dir / "b.csv");
  ASSERT_FALSE(a.empty());
  EXPECT_EQ(a, b) << "replay must be deterministic";

  std::istringstream in(a);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(
      line.rfind("frame,t_s,utc_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,", 0),
      0u);
  int rows = 0, compared = 0;
  double worst = 0.0;
  while (std::getline(in, line)) {
    char name[64];
    double t = 0, roll = 0, pitch = 0, yaw = 0;
    // utc_s, the third column, is empty: this recording's timestamps.csv has none.
    const std::size_t c1 = line.find(','), c2 = line.find(',', c1 + 1);
    const std::size_t c3 = line.find(',', c2 + 1);
    EXPECT_EQ(c3, c2 + 1) << "utc_s without a UTC source: " << line;
    const std::string without_utc = line.substr(0, c2) + line.substr(c3);
    const int n =
        std::sscanf(without_utc.c_str(), "%63[^,],%lf,%lf,%lf,%lf", name, &t, &roll, &pitch, &yaw);
    ASSERT_GE(n, 2) << line;
    int seq = -1;
    ASSERT_EQ(std::sscanf(name, "frame_%d.pgm", &seq), 1) << line;
    EXPECT_EQ(seq, rows);
    EXPECT_NEAR(t, kT0 + cam.timeOfSequence(static_cast<std::uint64_t>(seq)), 1e-6);
    ++rows;
    if (n < 5) continue;  // filter not initialised yet
    const platform::sim::Truth truth = cam.truthForSequence(static_cast<std::uint64_t>(seq));
    const double e[3] = {core::wrapAngle(core::deg2rad(roll) - truth.attitude.roll),
                         core::wrapAngle(core::deg2rad(pitch) - truth.attitude.pitch),
                         core::wrapAngle(core::deg2rad(yaw) - truth.attitude.yaw)};
    for (double v : e) worst = std::max(worst, std::abs(core::rad2deg(v)));
    ++compared;
  }
  std::printf("replayed %d rows, %d filtered, worst filtered error %.3f deg\n", rows, compared,
              worst);
  EXPECT_EQ(rows, kFrames);
  EXPECT_GE(compared, kFrames - 3);
  EXPECT_LT(worst, 1.0);

  // --smooth: the same forward columns, then the smoothed ones, closer to the truth.
  {
    const std::string cmd = bin + " replay " + (dir / "rec").string() + " --config " +
                            (dir / "replay.toml").string() + " --smooth --csv " +
                            (dir / "s.csv").string() + " > " + (dir / "summary.txt").string() +
                            " 2>&1";
    const int status = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << readAll(dir / "summary.txt");
    const std::string smooth_summary = readAll(dir / "summary.txt");
    EXPECT_NE(smooth_summary.find("smoothed: "), std::string::npos);
    // The pivot locks after about 60 of the 75 frames and never moves: the smoother's
    // measurements come from a second pass that holds it from the first frame.
    EXPECT_NE(smooth_summary.find("smoothed: a second pass held the pivot learnt over the whole "
                                  "run from the first frame"),
              std::string::npos)
        << smooth_summary;
    // The metadata says so, and keeps the pivot learnt with its covariance.
    const std::string meta = readAll(dir / "s.csv.json");
    EXPECT_NE(meta.find("\"smoothing\": \"second pass: the pivot learnt over the whole run held "
                        "from the first frame\""),
              std::string::npos)
        << meta;
    EXPECT_NE(meta.find("\"state\": \"locked\""), std::string::npos) << meta;
    EXPECT_NE(meta.find("\"covariance_m2\": ["), std::string::npos) << meta;
    // The error carried from frame to frame, said with the figures it was learnt from.
    EXPECT_NE(smooth_summary.find("sigma: mean NIS "), std::string::npos) << smooth_summary;
    // And the smoother's own share, learnt from its residuals.
    EXPECT_NE(smooth_summary.find("smoothed sigma: on average "), std::string::npos)
        << smooth_summary;
    EXPECT_NE(smooth_summary.find("is in the reported sigma ([filter] carried_error)"),
              std::string::npos)
        << smooth_summary;
  }
  std::istringstream forward(a), smoothed(readAll(dir / "s.csv"));
  std::string fl, sl;
  std::getline(forward, fl);
  std::getline(smoothed, sl);
  ASSERT_EQ(sl.rfind(fl, 0), 0u) << "the smoothed CSV starts with the forward header";
  EXPECT_NE(sl.find(",smoothed_roll_deg,smoothed_pitch_deg,smoothed_yaw_deg,"), std::string::npos);
  // The smoothed columns follow every forward column, found by name.
  std::size_t smoothed_col = 0;
  {
    std::stringstream hs(sl);
    std::string name;
    for (std::size_t i = 0; std::getline(hs, name, ','); ++i)
      if (name == "smoothed_roll_deg") smoothed_col = i;
  }
  ASSERT_GT(smoothed_col, 0u);
  double sq_forward = 0.0, sq_smoothed = 0.0;
  int both = 0;
  while (std::getline(forward, fl) && std::getline(smoothed, sl)) {
    ASSERT_EQ(sl.rfind(fl, 0), 0u) << "forward columns differ:\n" << fl << "\n" << sl;
    std::vector<std::string> cols;
    std::stringstream ss(sl);
    std::string c;
    while (std::getline(ss, c, ',')) cols.push_back(c);
    if (cols.size() < smoothed_col + 3 || cols[3].empty() || cols[smoothed_col].empty()) continue;
    int seq = -1;
    ASSERT_EQ(std::sscanf(cols[0].c_str(), "frame_%d.pgm", &seq), 1);
    const platform::sim::Truth truth = cam.truthForSequence(static_cast<std::uint64_t>(seq));
    const double tr[3] = {truth.attitude.roll, truth.attitude.pitch, truth.attitude.yaw};
    for (int i = 0; i < 3; ++i) {
      const double ef = core::rad2deg(
          core::wrapAngle(core::deg2rad(std::stod(cols[3 + static_cast<std::size_t>(i)])) - tr[i]));
      const double es = core::rad2deg(core::wrapAngle(
          core::deg2rad(std::stod(cols[smoothed_col + static_cast<std::size_t>(i)])) - tr[i]));
      sq_forward += ef * ef;
      sq_smoothed += es * es;
    }
    ++both;
  }
  std::printf("smoothed rows %d: RMS forward %.4f, smoothed %.4f deg\n", both,
              std::sqrt(sq_forward / (3 * both)), std::sqrt(sq_smoothed / (3 * both)));
  EXPECT_GE(both, kFrames - 3);
  EXPECT_LT(sq_smoothed, sq_forward) << "the smoother must beat the forward filter";

  // A facility holds the pivot one run learnt in later runs: its metadata's pivot.p_B_m,
  // p_C_m and covariance_m2, copied into [pivot], are used from the first frame and held as
  // given, with the whole covariance (not an isotropic sigma_m).
  {
    const nlohmann::json learnt = nlohmann::json::parse(readAll(dir / "s.csv.json"))["pivot"];
    ASSERT_TRUE(learnt["covariance_m2"].is_array()) << learnt.dump();
    std::ostringstream held;
    held.precision(17);
    auto row = [&held](const nlohmann::json& v) {
      held << "[";
      for (std::size_t i = 0; i < v.size(); ++i) held << (i ? ", " : "") << v[i].get<double>();
      held << "]";
    };
    held << readAll(dir / "replay.toml") << "\n[pivot]\nbody_m = ";
    row(learnt["p_B_m"]);
    held << "\ncamera_m = ";
    row(learnt["p_C_m"]);
    held << "\ncovariance_m2 = [\n";
    for (const nlohmann::json& r : learnt["covariance_m2"]) {
      held << "  ";
      row(r);
      held << ",\n";
    }
    held << "]\n";
    { std::ofstream(dir / "held.toml") << held.str(); }
    const std::string cmd = bin + " replay " + (dir / "rec").string() + " --config " +
                            (dir / "held.toml").string() + " --csv " + (dir / "h.csv").string() +
                            " > " + (dir / "held.txt").string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << readAll(dir / "held.txt");
    const std::string held_summary = readAll(dir / "held.txt");
    EXPECT_NE(held_summary.find("pivot: locked, as given: "), std::string::npos) << held_summary;
    const nlohmann::json given = nlohmann::json::parse(readAll(dir / "h.csv.json"))["pivot"];
    EXPECT_EQ(given["given"], true) << given.dump();
    EXPECT_EQ(given["moves"], 0) << given.dump();
    for (std::size_t r = 0; r < 6; ++r)
      for (std::size_t c = 0; c < 6; ++c)
        EXPECT_DOUBLE_EQ(given["covariance_m2"][r][c].get<double>(),
                         learnt["covariance_m2"][r][c].get<double>())
            << "row " << r << " column " << c;
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_DOUBLE_EQ(given["p_B_m"][i].get<double>(), learnt["p_B_m"][i].get<double>());
      EXPECT_DOUBLE_EQ(given["p_C_m"][i].get<double>(), learnt["p_C_m"][i].get<double>());
    }
  }

  fs::remove_all(dir);
}

// replay --estimate-time-offset on rendered frames of the fast preset's slews: a gyro on
// another clock, 100 Hz, whose time runs 20 ms behind the frames' (frame time t shows the
// gyro's t + 20 ms), with white noise and a bias. The estimate comes back within 3 sigma,
// the metadata keeps it, and with the offset applied what is left is zero and the
// suggested [camera] time_offset_s the applied one plus it.
TEST(ReplayE2e, EstimatesTheFramesTimeOffsetAgainstARateLog) {
  const fs::path dir = fs::temp_directory_path() / "tagtruth_replay_offset_e2e";
  fs::remove_all(dir);
  const platform::sim::TestbedScenario s = platform::sim::fastScenario();
  platform::sim::SimCamera cam(s, {});
  constexpr int kFrames = 90;
  constexpr double kT0 = 100.0;
  writeRecording(s, cam, dir, kFrames, kT0);
  const std::string bin = tagtruth::testing::tagtruthCommand();
  {
    constexpr double kShift = 0.020;
    std::mt19937 rng(20261218u);
    std::normal_distribution<double> noise(0.0, 0.05);
    std::ofstream gyro(dir / "gyro.csv");
    gyro << "time,gx,gy,gz\n";
    for (int k = -100; k <= 400; ++k) {
      const double t = 0.01 * k;
      const core::Vec3 rate = s.motion.at(t).body_rates;
      char row[160];
      std::snprintf(row, sizeof(row), "%.6f,%.5f,%.5f,%.5f\n", kT0 + t + kShift,
                    core::rad2deg(rate.x()) + 0.1 + noise(rng),
                    core::rad2deg(rate.y()) - 0.05 + noise(rng),
                    core::rad2deg(rate.z()) + noise(rng));
      gyro << row;
    }
    gyro.close();
    const std::string cmd = bin + " replay " + (dir / "rec").string() + " --config " +
                            (dir / "replay.toml").string() + " --csv " + (dir / "o.csv").string() +
                            " --estimate-time-offset " + (dir / "gyro.csv").string() +
                            " --rates dps:gx,gy,gz --rates-time time > " +
                            (dir / "offset.txt").string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    const std::string out = readAll(dir / "offset.txt");
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out;
    std::printf("%s", out.c_str());
    const std::size_t at = out.find("'s time t ");
    ASSERT_NE(at, std::string::npos) << out;
    double tau_ms = 0.0, sigma_ms = 0.0;
    ASSERT_EQ(std::sscanf(out.c_str() + at, "'s time t %lf ms +- %lf ms", &tau_ms, &sigma_ms), 2)
        << out;
    EXPECT_GT(sigma_ms, 0.0);
    EXPECT_LT(sigma_ms, 0.5) << "three seconds of slews time it to a fraction of a ms";
    EXPECT_NEAR(tau_ms, 1e3 * kShift, 3.0 * sigma_ms) << out;
    const nlohmann::json meta = nlohmann::json::parse(readAll(dir / "o.csv.json"))["time_offset"];
    EXPECT_NEAR(meta["estimated_s"].get<double>(), 1e-3 * tau_ms, 1e-5) << meta.dump();
    EXPECT_NEAR(meta["camera_time_offset_s"].get<double>(), 1e-3 * tau_ms, 1e-5) << meta.dump();
    EXPECT_TRUE(meta["error"].is_null()) << meta.dump();
    EXPECT_NE(out.find("set [camera] time_offset_s = "), std::string::npos) << out;
    EXPECT_NE(out.find("time offset: each half of the run alone: "), std::string::npos) << out;
    ASSERT_TRUE(meta["halves_s"].is_array()) << meta.dump();
    for (const nlohmann::json& half : meta["halves_s"])
      EXPECT_NEAR(half.get<double>(), kShift, 0.003) << meta.dump();
    EXPECT_TRUE(fs::exists(dir / "o.csv")) << "the smoothed CSV is written too";

    // The same estimate with the offset already applied: what is left is about zero, and
    // the suggested value is the applied one plus it.
    std::string shifted = readAll(dir / "replay.toml");
    const std::size_t camera = shifted.find("[camera]\n");
    ASSERT_NE(camera, std::string::npos);
    shifted.insert(camera + 9, "time_offset_s = " + std::to_string(kShift) + "\n");
    { std::ofstream(dir / "shifted.toml") << shifted; }
    const std::string again =
        bin + " replay " + (dir / "rec").string() + " --config " + (dir / "shifted.toml").string() +
        " --estimate-time-offset " + (dir / "gyro.csv").string() +
        " --rates dps:gx,gy,gz --rates-time time > " + (dir / "offset2.txt").string() + " 2>&1";
    const int status2 = std::system(again.c_str());
    const std::string out2 = readAll(dir / "offset2.txt");
    ASSERT_TRUE(WIFEXITED(status2) && WEXITSTATUS(status2) == 0) << out2;
    const std::size_t at2 = out2.find("'s time t ");
    ASSERT_NE(at2, std::string::npos) << out2;
    double left_ms = 0.0;
    ASSERT_EQ(std::sscanf(out2.c_str() + at2, "'s time t %lf ms", &left_ms), 1) << out2;
    EXPECT_NEAR(left_ms, tau_ms - 1e3 * kShift, 0.05) << out2;
    const std::size_t set = out2.find("set [camera] time_offset_s = ");
    ASSERT_NE(set, std::string::npos) << out2;
    EXPECT_NEAR(std::atof(out2.c_str() + set + 29), 1e-3 * tau_ms, 5e-5) << out2;

    // A rate log that does not cover the frames: said so, exit 1, the metadata keeps why.
    { std::ofstream(dir / "short.csv") << "time,gx,gy,gz\n1,0,0,0\n2,0,0,0\n3,0,0,0\n"; }
    const std::string bad =
        bin + " replay " + (dir / "rec").string() + " --config " + (dir / "replay.toml").string() +
        " --csv " + (dir / "bad.csv").string() + " --estimate-time-offset " +
        (dir / "short.csv").string() + " --rates dps:gx,gy,gz --rates-time time > " +
        (dir / "bad.txt").string() + " 2>&1";
    const int status3 = std::system(bad.c_str());
    const std::string out3 = readAll(dir / "bad.txt");
    EXPECT_TRUE(WIFEXITED(status3) && WEXITSTATUS(status3) == 1) << out3;
    EXPECT_NE(out3.find("--estimate-time-offset: only 0 measured frames lie inside the rate log"),
              std::string::npos)
        << out3;
    const nlohmann::json bad_meta =
        nlohmann::json::parse(readAll(dir / "bad.csv.json"))["time_offset"];
    EXPECT_TRUE(bad_meta["estimated_s"].is_null()) << bad_meta.dump();
    EXPECT_NE(bad_meta["error"].get<std::string>().find("only 0 measured frames"),
              std::string::npos);
  }
  fs::remove_all(dir);
}

}  // namespace
