#include "config/config.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <sstream>

#include "config/bounded_file.hpp"
#include "config/platform_checks.hpp"
#include "config/toml_fields.hpp"
#include "smoothing/fixed_lag_smoother.hpp"
#include "tagtruth/core/calibration/calibration_plate.hpp"
#include "tagtruth/core/estimation/pivot_prior.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware {

namespace {

constexpr double kDefaultMeasSigmaDeg = 0.3;

using toml_fields::describe;
using toml_fields::lineOf;
using toml_fields::rangeText;

// Collects the first error with its location and keeps the parser code flat (the field
// readers are toml_fields::TomlFieldReader's).
class Parser : public toml_fields::TomlFieldReader {
 public:
  Parser(std::string path, Config& out) : TomlFieldReader(std::move(path)), out_(out) {}

  void parseCamera(const toml::table& t);
  void parseDetector(const toml::table& t);
  bool parseTag(const toml::table& t, const std::string& section, const char* rotation_key,
                core::TagLayout& layout);
  void parseFilter(const toml::table& t);
  void parseOutput(const toml::table& t);
  void parseOutputMessages(const toml::table& t, const std::string& s, OutputConfig& o);
  void parseCalibration(const toml::table& t);
  void parseRealtime(const toml::table& t);
  void parseLiveView(const toml::table& t);
  void parsePivot(const toml::table& t);

  Config& out_;
};

void Parser::parseCamera(const toml::table& t) {
  const std::string s = "[camera]";
  CameraConfig& c = out_.camera;
  c.line = lineOf(t);
  checkKeys(t, s,
            {"source", "preset", "width", "height", "fps", "fx", "fy", "cx", "cy", "distortion",
             "pixel_format", "focus_absolute", "exposure_100us", "gain", "threaded", "max_pixels",
             "time_offset_s", "readout_s"});
  if (const toml::node* n = t.get("source")) {
    std::string src;
    if (!string(t, s, "source", src)) return;
    auto startsWith = [&](const char* p) { return src.rfind(p, 0) == 0; };
    c.source = src;
    if (src == "sim") {
      c.kind = SourceKind::kSim;
    } else if (startsWith("replay:") && src.size() > 7) {
      c.kind = SourceKind::kReplay;
      c.location = src.substr(7);
    } else if (startsWith("v4l2:") && src.size() > 5) {
      c.kind = SourceKind::kV4l2;
      c.location = src.substr(5);
    } else if (startsWith("libcamera:") && src.size() > 10 &&
               src.find_first_not_of("0123456789", 10) == std::string::npos) {
      c.kind = SourceKind::kLibcamera;
      c.location = src.substr(10);
    } else {
      failValue(*n, s + " source",
                "\"sim\", \"replay:DIR\", \"v4l2:/dev/videoN\" or \"libcamera:N\"");
      return;
    }
  }
  if (const toml::node* n = t.get("preset")) {
    std::string preset;
    if (!string(t, s, "preset", preset)) return;
    if (preset != "default" && preset != "hard" && preset != "fast") {
      failValue(*n, s + " preset", "\"default\", \"hard\" or \"fast\"");
      return;
    }
    if (c.kind != SourceKind::kSim) {
      fail(lineOf(*n), s + " preset", "only applies to source = \"sim\"");
      return;
    }
    c.preset = preset;
  }
  int iv = 0;
  double dv = 0.0;
  if (integer(t, s, "width", iv, 1, 16384)) c.width = iv;
  if (integer(t, s, "height", iv, 1, 16384)) c.height = iv;
  if (integer(t, s, "max_pixels", iv, 1, 1'000'000'000)) c.max_pixels = iv;
  if (!failed() && c.width && c.height &&
      static_cast<std::int64_t>(*c.width) * *c.height > c.max_pixels) {
    fail(c.line, s + " width, height",
         std::to_string(*c.width) + "x" + std::to_string(*c.height) + " is more than max_pixels (" +
             std::to_string(c.max_pixels) + ")");
    return;
  }
  if (number(t, s, "fps", dv, 0.0, false, 1000.0)) c.fps = dv;
  if (number(t, s, "fx", dv, core::kMinFocalPx, true, core::kMaxFocalPx)) c.fx = dv;
  if (number(t, s, "fy", dv, core::kMinFocalPx, true, core::kMaxFocalPx)) c.fy = dv;
  if (number(t, s, "cx", dv, -core::kMaxPrincipalPointPx, true, core::kMaxPrincipalPointPx))
    c.cx = dv;
  if (number(t, s, "cy", dv, -core::kMaxPrincipalPointPx, true, core::kMaxPrincipalPointPx))
    c.cy = dv;
  std::array<double, 5> d{};
  if (numbers<5>(t, s, "distortion", d)) c.distortion = d;
  number(t, s, "time_offset_s", c.time_offset_s, -3600.0, true, 3600.0);
  number(t, s, "readout_s", c.readout_s, 0.0, true, 1.0);
  if (failed()) return;

  // V4L2 format and controls: only meaningful for a V4L2 device.
  for (const char* key : {"pixel_format", "focus_absolute", "exposure_100us", "gain"}) {
    const toml::node* n = t.get(key);
    if (n != nullptr && c.kind != SourceKind::kV4l2) {
      fail(lineOf(*n), s + " " + key, "only applies to source = \"v4l2:/dev/videoN\"");
      return;
    }
  }
  if (const toml::node* n = t.get("pixel_format")) {
    std::string format;
    if (!string(t, s, "pixel_format", format)) return;
    if (!platformAcceptsPixelFormat(format)) {
      failValue(*n, s + " pixel_format", "\"auto\", \"GREY\", \"YUYV\" or \"MJPG\"");
      return;
    }
    c.pixel_format = format;
  }
  if (integer(t, s, "focus_absolute", iv, 0, (1LL << 31) - 1)) c.focus_absolute = iv;
  if (integer(t, s, "exposure_100us", iv, 1, (1LL << 31) - 1)) c.exposure_100us = iv;
  if (integer(t, s, "gain", iv, 0, (1LL << 31) - 1)) c.gain = iv;
  bool threaded = false;
  if (boolean(t, s, "threaded", threaded)) c.threaded = threaded;
}

void Parser::parseRealtime(const toml::table& t) {
  const std::string s = "[realtime]";
  RealtimeConfig& r = out_.realtime;
  r.line = lineOf(t);
  checkKeys(t, s, {"fifo_priority", "lock_memory", "cpu", "capture_priority", "capture_cpu"});
  integer(t, s, "fifo_priority", r.loop.fifo_priority, 0, 99);
  boolean(t, s, "lock_memory", r.loop.lock_memory);
  integer(t, s, "cpu", r.loop.cpu, -1, 1023);
  integer(t, s, "capture_priority", r.capture.fifo_priority, 0, 99);
  integer(t, s, "capture_cpu", r.capture.cpu, -1, 1023);
}

void Parser::parsePivot(const toml::table& t) {
  const std::string s = "[pivot]";
  PivotConfig& p = out_.pivot;
  p.line = lineOf(t);
  checkKeys(t, s,
            {"enabled", "use_store", "lock_sigma_m", "moved_frames", "body_m", "camera_m",
             "sigma_m", "covariance_m2", "refine"});
  boolean(t, s, "enabled", p.enabled);
  boolean(t, s, "use_store", p.use_store);
  boolean(t, s, "refine", p.refine);
  number(t, s, "lock_sigma_m", p.lock_sigma_m, 0.0, false, 1.0);
  integer(t, s, "moved_frames", p.moved_frames, 1, 10000);
  number(t, s, "sigma_m", p.sigma_m, 0.0, true, 1.0);
  std::array<double, 3> v{};
  if (numbers<3>(t, s, "body_m", v)) p.body_m = core::Vec3(v[0], v[1], v[2]);
  if (numbers<3>(t, s, "camera_m", v)) p.camera_m = core::Vec3(v[0], v[1], v[2]);
  if (failed()) return;
  if (p.refine && !p.body_m) {
    fail(lineOf(*t.get("refine")), s + " refine",
         "refines a given pivot: give body_m and camera_m too");
    return;
  }
  if (p.body_m.has_value() != p.camera_m.has_value()) {
    const toml::node* n = t.get(p.body_m ? "body_m" : "camera_m");
    fail(lineOf(*n), s + (p.body_m ? " body_m" : " camera_m"),
         "a known pivot needs both body_m and camera_m");
    return;
  }
  // The whole covariance of [p_B; p_C], as a run's metadata gives it for a learnt pivot.
  core::PoseCovariance cov;
  if (!squareMatrix<6>(t, s, "covariance_m2", cov)) return;
  const toml::node* n = t.get("covariance_m2");
  const std::string where = s + " covariance_m2";
  if (!p.body_m) {
    fail(lineOf(*n), where, "the covariance of a known pivot: give body_m and camera_m too");
    return;
  }
  if (t.get("sigma_m") != nullptr) {
    fail(lineOf(*n), where, "give sigma_m or covariance_m2, not both");
    return;
  }
  core::PoseCovariance symmetric;
  switch (core::checkPivotCovariance(cov, symmetric)) {
    case core::PivotCovarianceCheck::kNotSymmetric:
      fail(lineOf(*n), where, "not symmetric: row i, column j must equal row j, column i");
      return;
    case core::PivotCovarianceCheck::kNotPositiveDefinite:
      fail(lineOf(*n), where,
           "not positive definite (a covariance, m^2: copy it from a run's metadata, "
           "pivot.covariance_m2)");
      return;
    case core::PivotCovarianceCheck::kOk:
      break;
  }
  p.covariance = symmetric;
}

void Parser::parseLiveView(const toml::table& t) {
  const std::string s = "[liveview]";
  LiveViewConfig& v = out_.liveview;
  checkKeys(t, s,
            {"enabled", "bind", "port", "stream_fps", "stream_width", "jpeg_quality", "overlay",
             "max_streams", "max_event_clients", "events_hz", "write_timeout_s", "token",
             "capture_dir", "video_fps", "video_quality", "control_socket", "header_timeout_s",
             "max_pending", "max_connections"});
  boolean(t, s, "enabled", v.enabled);
  string(t, s, "bind", v.bind_address);
  integer(t, s, "port", v.port, 0, 65535);
  number(t, s, "stream_fps", v.stream_fps, 0.0, false, 120.0);
  integer(t, s, "stream_width", v.stream_width, 0, 16384);
  integer(t, s, "jpeg_quality", v.jpeg_quality, 1, 100);
  boolean(t, s, "overlay", v.stream_overlay);
  integer(t, s, "max_streams", v.max_streams, 1, 1000);
  integer(t, s, "max_event_clients", v.max_event_clients, 1, 1000);
  number(t, s, "events_hz", v.events_hz, 0.0, false, 100.0);
  integer(t, s, "write_timeout_s", v.write_timeout_s, 1, 3600);
  string(t, s, "token", v.token, true);
  string(t, s, "capture_dir", v.capture_dir);
  number(t, s, "video_fps", v.video_fps, 0.0, false, 120.0);
  integer(t, s, "video_quality", v.video_quality, 1, 100);
  string(t, s, "control_socket", v.control_socket, true);
  number(t, s, "header_timeout_s", v.header_timeout_s, 0.0, false, 60.0);
  integer(t, s, "max_pending", v.max_pending, 1, 4096);
  integer(t, s, "max_connections", v.max_connections, 1, 1000);
  if (failed()) return;
  if (const toml::node* n = t.get("token"); n != nullptr && !v.token.empty()) {
    // A token short enough to guess protects nothing.
    if (v.token.size() < 8) {
      fail(lineOf(*n), s + " token", "at least 8 characters (or \"\" to refuse all actions)");
      return;
    }
  }
  if (const toml::node* n = t.get("control_socket");
      n != nullptr && v.control_socket.size() >= 108) {
    fail(lineOf(*n), s + " control_socket", "a path shorter than 108 bytes (unix socket)");
  }
}

void Parser::parseDetector(const toml::table& t) {
  const std::string s = "[detector]";
  DetectorConfig& d = out_.detector;
  out_.detector_given = true;
  checkKeys(t, s,
            {"family", "decimate", "threads", "sigma", "refine_edges", "sharpening", "max_hamming",
             "min_decision_margin", "tracking", "full_search_period", "edge_search_px",
             "max_view_deg", "min_width_px", "upsample_below_px"});
  if (const toml::node* n = t.get("family")) {
    std::string fam;
    if (!string(t, s, "family", fam)) return;
    bool known = false;
    std::string list;
    for (const std::string& f : supportedTagFamilies()) {
      known = known || f == fam;
      list += (list.empty() ? "" : ", ") + f;
    }
    if (!known) {
      failValue(*n, s + " family", "one of " + list);
      return;
    }
    d.family = fam;
  }
  if (const toml::node* n = t.get("decimate")) {
    const std::string expected = rangeText("a number", 1.0, true, kMaxDecimate) + " or \"auto\"";
    if (const auto* str = n->as_string()) {
      if (str->get() != "auto") {
        failValue(*n, s + " decimate", expected);
        return;
      }
      d.decimate = kDecimateAuto;
    } else {
      number(t, s, "decimate", d.decimate, 1.0, true, kMaxDecimate, expected.c_str());
    }
  }
  integer(t, s, "threads", d.threads, 1, 64);
  number(t, s, "min_decision_margin", d.min_decision_margin, 0.0);
  number(t, s, "edge_search_px", d.edge_search_px, 0.0, true, kMaxEdgeSearchPx);
  number(
      t, s, "upsample_below_px", d.upsample_below_px, 0.0, true, kMaxUpsampleBelowPx,
      (rangeText("a number", 0.0, true, kMaxUpsampleBelowPx) + " (px; 0: never upsample)").c_str());
  number(t, s, "max_view_deg", d.max_view_deg, 0.0, false, 90.0,
         "a number in (0, 90] (degrees; 90 keeps every tag)");
  number(t, s, "min_width_px", d.min_width_px, 0.0, true, kMaxMinWidthPx,
         (rangeText("a number", 0.0, true, kMaxMinWidthPx) + " (px; 0 keeps every tag)").c_str());
  boolean(t, s, "tracking", d.tracking);
  integer(t, s, "full_search_period", d.full_search_period, 1, 10000);
  number(t, s, "sigma", d.sigma, -kMaxAbsSigma, true, kMaxAbsSigma,
         (rangeText("a number", -kMaxAbsSigma, true, kMaxAbsSigma) + " (blur in px; < 0 sharpens)")
             .c_str());
  boolean(t, s, "refine_edges", d.refine_edges);
  number(t, s, "sharpening", d.sharpening, 0.0);
  integer(t, s, "max_hamming", d.max_hamming, 0, 2);
}

bool Parser::parseTag(const toml::table& t, const std::string& s, const char* rotation_key,
                      core::TagLayout& layout) {
  checkKeys(t, s, {"id", "size_m", "position_m", rotation_key, "rpy_deg"});
  if (failed()) return false;
  core::TagPlacement p;
  if (!integer(t, s, "id", p.id, 0, 1 << 20)) {
    if (!failed()) fail(lineOf(t), s, "missing key 'id'");
    return false;
  }
  if (!number(t, s, "size_m", p.size_m, 0.0, false, 10.0)) {
    if (!failed()) fail(lineOf(t), s, "missing key 'size_m' (edge of the black square, metres)");
    return false;
  }
  std::array<double, 3> pos{};
  if (!numbers<3>(t, s, "position_m", pos)) {
    if (!failed()) fail(lineOf(t), s, "missing key 'position_m'");
    return false;
  }
  p.p_B = core::Vec3(pos[0], pos[1], pos[2]);
  const bool has_R = t.contains(rotation_key);
  const bool has_rpy = t.contains("rpy_deg");
  if (has_R && has_rpy) {
    fail(lineOf(*t.get("rpy_deg")), s,
         std::string("give either ") + rotation_key + " or rpy_deg, not both");
    return false;
  }
  if (!has_R && !has_rpy) {
    fail(lineOf(t), s,
         std::string("missing the tag's orientation: ") + rotation_key + " or rpy_deg");
    return false;
  }
  if (has_R) {
    if (!rotation(t, s, rotation_key, p.R_BT)) return false;
  } else {
    std::array<double, 3> rpy{};
    if (!numbers<3>(t, s, "rpy_deg", rpy)) return false;
    p.R_BT = core::rotationFromEuler321(
        {core::deg2rad(rpy[0]), core::deg2rad(rpy[1]), core::deg2rad(rpy[2])});
  }
  if (layout.find(p.id) != nullptr) {
    fail(lineOf(*t.get("id")), s + " id", "duplicate tag id " + std::to_string(p.id));
    return false;
  }
  if (!layout.add(p)) {
    fail(lineOf(t), s, "too many tags (at most " + std::to_string(core::kMaxTags) + ")");
    return false;
  }
  return true;
}

void Parser::parseFilter(const toml::table& t) {
  const std::string s = "[filter]";
  core::EkfConfig& f = out_.filter;
  checkKeys(t, s,
            {"model",
             "gate",
             "gate_probability",
             "inertia_kgm2",
             "torque_free",
             "rate_psd",
             "angle_psd",
             "accel_psd",
             "meas_sigma_deg",
             "gate_sigma",
             "tower_limit_deg",
             "reinit_gap_s",
             "max_consecutive_rejections",
             "recovery_frames",
             "init_frames",
             "init_window_s",
             "max_substep_s",
             "init_sigma_angle_deg",
             "init_sigma_rate_dps",
             "init_sigma_accel_dps2",
             "max_init_rate_dps",
             "measurement_noise",
             "corner_sigma_px",
             "corner_noise",
             "corner_modes",
             "edge_bias",
             "carried_error",
             "model_mixture",
             "two_models",
             "quiet_accel_ratio",
             "quiet_angle_ratio",
             "lag_frames"});
  constexpr double kDeg2 = core::kRadPerDeg * core::kRadPerDeg;
  core::Vec3 v;
  double d = 0.0;
  int i = 0;
  bool flag = false;
  // The model first: "paper" replaces every default by the paper's, and the keys below
  // then override single values of it.
  if (choice(t, s, "model", "acceleration", "paper", flag) && !flag) f = core::EkfConfig::paper();
  if (choice(t, s, "gate", "chi2", "paper", flag))
    f.gate = flag ? core::GateKind::kChiSquare : core::GateKind::kPaper;
  if (number(t, s, "gate_probability", d, 0.0, false, 1.0)) {
    if (d >= 1.0) {
      fail(lineOf(*t.get("gate_probability")), s + " gate_probability", "must be below 1");
    } else {
      f.gate_probability = d;
    }
  }
  if (vec3(t, s, "inertia_kgm2", v, 0.0, false)) f.inertia_kgm2 = v;
  if (boolean(t, s, "torque_free", flag)) f.torque_free = flag;
  // two_models: the older name of model_mixture, from before the third model.
  if (t.get("model_mixture") != nullptr && t.get("two_models") != nullptr) {
    fail(lineOf(*t.get("two_models")), s + " two_models",
         "the older name of model_mixture: give one of them");
  } else if (boolean(t, s, "model_mixture", flag) || boolean(t, s, "two_models", flag)) {
    f.model_mixture = flag;
  }
  if (number(t, s, "quiet_accel_ratio", d, 0.0, false, 1.0)) f.quiet_accel_ratio = d;
  if (number(t, s, "quiet_angle_ratio", d, 0.0, false, 1.0)) f.quiet_angle_ratio = d;
  if (vec3(t, s, "rate_psd", v, 0.0, true)) f.rate_psd = v * kDeg2;    // (deg/s)^2/s
  if (vec3(t, s, "angle_psd", v, 0.0, true)) f.angle_psd = v * kDeg2;  // deg^2/s
  if (vec3(t, s, "accel_psd", v, 0.0, true)) f.accel_psd = v * kDeg2;  // (deg/s^2)^2/s
  if (vec3(t, s, "meas_sigma_deg", v, 0.0, false)) f.meas_sigma_rad = v * core::kRadPerDeg;
  if (number(t, s, "gate_sigma", d, 0.0, false)) f.gate_sigma = d;
  if (number(t, s, "tower_limit_deg", d, 0.0, false, 90.0)) f.tower_limit_rad = core::deg2rad(d);
  if (number(t, s, "reinit_gap_s", d, 0.0, false)) f.reinit_gap_s = d;
  if (integer(t, s, "max_consecutive_rejections", i, 1, (1LL << 31) - 1))
    f.max_consecutive_innovation_rejections = static_cast<std::uint32_t>(i);
  if (integer(t, s, "recovery_frames", i, 0, core::AttitudeEkf::kMaxInitFrames))
    f.recovery_frames = static_cast<std::uint32_t>(i);
  if (integer(t, s, "init_frames", i, 2, core::AttitudeEkf::kMaxInitFrames))
    f.init_frames = static_cast<std::uint32_t>(i);
  if (number(t, s, "init_window_s", d, 0.0, false, 10.0)) f.init_window_s = d;
  if (number(t, s, "max_substep_s", d, 0.0, false, 1.0)) f.max_substep_s = d;
  if (vec3(t, s, "init_sigma_angle_deg", v, 0.0, true))
    f.init_sigma_angle_rad = v * core::kRadPerDeg;
  if (vec3(t, s, "init_sigma_rate_dps", v, 0.0, true))
    f.init_sigma_rate_radps = v * core::kRadPerDeg;
  if (vec3(t, s, "init_sigma_accel_dps2", v, 0.0, true))
    f.init_sigma_accel_radps2 = v * core::kRadPerDeg;
  if (number(t, s, "max_init_rate_dps", d, 0.0, false)) f.max_init_rate_radps = core::deg2rad(d);
  if (choice(t, s, "measurement_noise", "pose_fit", "fixed", flag))
    out_.measurement_noise.from_pose_fit = flag;
  if (number(t, s, "corner_sigma_px", d, 0.0, true)) out_.measurement_noise.corner_sigma_px = d;
  if (choice(t, s, "corner_noise", "per_tag", "uniform", flag))
    out_.measurement_noise.per_tag = flag;
  if (boolean(t, s, "corner_modes", flag)) out_.measurement_noise.corner_modes = flag;
  if (boolean(t, s, "edge_bias", flag)) out_.measurement_noise.edge_bias = flag;
  if (boolean(t, s, "carried_error", flag)) out_.measurement_noise.carried_error = flag;
  if (integer(t, s, "lag_frames", i, 0, FixedLagSmoother::kMaxLag)) out_.lag_frames = i;
}

void Parser::parseOutput(const toml::table& t) {
  const std::string s = "[[outputs]]";
  checkKeys(t, s,
            {"kind", "format", "destination", "baud", "rate_divider", "ttl", "interface",
             "system_id", "component_id", "messages", "packet_version"});
  if (failed()) return;
  OutputConfig o;
  o.line = lineOf(t);
  const toml::node* kind = t.get("kind");
  if (kind == nullptr) {
    fail(lineOf(t), s, "missing key 'kind' (\"udp\" or \"serial\")");
    return;
  }
  if (!string(t, s, "kind", o.kind)) return;
  if (o.kind != "udp" && o.kind != "serial") {
    failValue(*kind, s + " kind", "\"udp\" or \"serial\"");
    return;
  }
  o.format = "native";
  if (const toml::node* n = t.get("format")) {
    if (!string(t, s, "format", o.format)) return;
    if (o.format != "native" && o.format != "mavlink") {
      failValue(*n, s + " format", "\"native\" or \"mavlink\"");
      return;
    }
  }
  string(t, s, "destination", o.destination, true);
  integer(t, s, "baud", o.baud, 1, 100000000);
  integer(t, s, "rate_divider", o.rate_divider, 1, 1000000);
  integer(t, s, "ttl", o.ttl, 0, 255);
  string(t, s, "interface", o.interface, true);
  integer(t, s, "system_id", o.system_id, 1, 255);
  integer(t, s, "component_id", o.component_id, 1, 255);
  if (const toml::node* n = t.get("packet_version"); n != nullptr && !failed()) {
    if (o.format != "native") {
      fail(lineOf(*n), s + " packet_version", "only applies to format = \"native\"");
      return;
    }
    integer(t, s, "packet_version", o.packet_version, 1, 2);
  }
  parseOutputMessages(t, s, o);
  if (o.kind == "serial" && o.destination.empty() && !failed()) {
    fail(lineOf(t), s, "kind = \"serial\" needs a destination (the device, e.g. /dev/ttyUSB0)");
    return;
  }
  // What the link would refuse at start-up, refused here with the file and line.
  if (const toml::node* n = t.get("destination");
      n != nullptr && o.kind == "udp" && !o.destination.empty() && !failed()) {
    std::string why;
    if (!platformAcceptsUdpDestination(o.destination, kNativeDefaultPort, why)) {
      fail(lineOf(*n), s + " destination", why);
      return;
    }
  }
  if (const toml::node* n = t.get("baud");
      n != nullptr && !failed() && !platformAcceptsSerialBaud(o.baud)) {
    failValue(*n, s + " baud",
              "a baud rate the serial port supports (9600, 19200, 38400, "
              "57600, 115200, 230400, 460800, 921600, ...)");
    return;
  }
  out_.outputs.push_back(o);
}

// messages = ["heartbeat", "odometry", ...]: what a MAVLink output sends.
void Parser::parseOutputMessages(const toml::table& t, const std::string& s, OutputConfig& o) {
  const toml::node* n = t.get("messages");
  if (n == nullptr || failed()) return;
  const std::string where = s + " messages";
  if (o.format != "mavlink") {
    fail(lineOf(*n), where, "only applies to format = \"mavlink\"");
    return;
  }
  std::string known;
  for (const auto& m : kMavlinkMessageNames)
    known += std::string(known.empty() ? "" : ", ") + m.name;
  const auto* a = n->as_array();
  if (a == nullptr || a->empty()) {
    failValue(*n, where, "a non-empty array of message names (" + known + ")");
    return;
  }
  o.messages = 0;
  for (std::size_t i = 0; i < a->size(); ++i) {
    const toml::node& e = *a->get(i);
    std::uint32_t bit = 0;
    if (const auto* str = e.as_string()) {
      for (const auto& m : kMavlinkMessageNames)
        if (str->get() == m.name) bit = m.bit;
    }
    if (bit == 0) {
      fail(lineOf(e), where,
           "expected one of " + known + ", got " + describe(e) + " at index " + std::to_string(i));
      return;
    }
    o.messages |= bit;
  }
}

void Parser::parseCalibration(const toml::table& t) {
  const std::string s = "[calibration]";
  CalibrationConfig& c = out_.calibration;
  c.line = lineOf(t);
  checkKeys(t, s, {"store", "R_inertial_camera", "camera_frame", "plate"});
  string(t, s, "store", c.store);
  core::Mat3 R;
  if (rotation(t, s, "R_inertial_camera", R)) c.R_inertial_camera = R;
  boolean(t, s, "camera_frame", c.camera_frame);
  if (failed()) return;
  if (const toml::array* plate = tableArray(t, "plate", "[[calibration.plate]]")) {
    core::TagLayout layout;
    for (const toml::node& e : *plate)
      if (!parseTag(*e.as_table(), "[[calibration.plate]]", "R_plate_tag", layout)) return;
    if (layout.empty()) {
      fail(lineOf(*plate), "[[calibration.plate]]", "no plate tags");
      return;
    }
    c.plate = layout;
    c.plate_given = true;
  }
}

// The parsed tree written back without the secrets it may hold. Rebuilt from the tree,
// not edited as text: quoted keys, inline tables and multi-line strings are all the one
// parsed key here.
std::string recordingToml(toml::table root, const std::string& path) {
  if (toml::table* lv = root["liveview"].as_table()) lv->erase("token");
  std::ostringstream o;
  o << "# the configuration of this recording: " << (path.empty() ? "(no file)" : path)
    << " as tagtruth parsed it, without [liveview] token\n"
    << toml::toml_formatter{root} << "\n";
  return o.str();
}

}  // namespace

std::string recordingTomlWithPivot(const std::string& recording_toml, const core::Vec3& p_B,
                                   const core::Vec3& p_C, const core::PoseCovariance& cov) {
  toml::table root;
  try {
    root = toml::parse(recording_toml);
  } catch (const toml::parse_error&) {
    return recording_toml;  // not ours to mend: the recording keeps the file as read
  }
  toml::table* pivot = root["pivot"].as_table();
  if (pivot == nullptr)
    pivot = root.insert_or_assign("pivot", toml::table{}).first->second.as_table();
  const auto vec = [](const core::Vec3& v) { return toml::array{v.x(), v.y(), v.z()}; };
  toml::array rows;
  for (int i = 0; i < 6; ++i) {
    toml::array row;
    for (int j = 0; j < 6; ++j) row.push_back(cov(i, j));
    rows.push_back(std::move(row));
  }
  pivot->erase("sigma_m");
  pivot->insert_or_assign("body_m", vec(p_B));
  pivot->insert_or_assign("camera_m", vec(p_C));
  pivot->insert_or_assign("covariance_m2", std::move(rows));
  pivot->insert_or_assign("refine", true);
  pivot->insert_or_assign("use_store", false);
  const std::size_t first_line = recording_toml.find('\n');
  std::ostringstream o;
  if (recording_toml.rfind('#', 0) == 0 && first_line != std::string::npos)
    o << recording_toml.substr(0, first_line + 1);
  o << "# [pivot] body_m, camera_m, covariance_m2, refine: the pivot the run started with, from "
       "the calibration store\n"
    << toml::toml_formatter{root} << "\n";
  return o.str();
}

Config defaultConfig() {
  Config c;
  // measurement_noise = "fixed" only: the joint multi-tag body pose is far better than
  // the paper's single-tag attitude (0.02 deg RMS per angle on the default simulated
  // testbed, 0.2 deg on the hard one), so 0.3 deg instead of EkfConfig's 1 deg.
  c.filter.meas_sigma_rad = core::Vec3::Constant(core::deg2rad(kDefaultMeasSigmaDeg));
  c.calibration.plate = core::defaultCalibrationPlate();
  return c;
}

bool parseConfig(const std::string& text, const std::string& path, Config& out,
                 std::string& error) {
  out = defaultConfig();
  out.path = path;
  toml::table root;
  try {
    root = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    error = path + ":" + std::to_string(e.source().begin.line) +
            ": malformed TOML: " + std::string(e.description());
    return false;
  }
  Parser p(path, out);
  p.checkKeys(root, "top level",
              {"camera", "detector", "tags", "filter", "outputs", "calibration", "realtime",
               "liveview", "pivot"});
  if (!p.failed())
    if (const toml::table* t = p.table(root, "camera")) p.parseCamera(*t);
  if (!p.failed())
    if (const toml::table* t = p.table(root, "detector")) p.parseDetector(*t);
  if (!p.failed())
    if (const toml::array* tags = p.tableArray(root, "tags", "[[tags]]")) {
      for (const toml::node& e : *tags)
        if (!p.parseTag(*e.as_table(), "[[tags]]", "R_body_tag", out.tags)) break;
      out.tags_given = !out.tags.empty();
    }
  if (!p.failed())
    if (const toml::table* t = p.table(root, "filter")) p.parseFilter(*t);
  if (!p.failed())
    if (const toml::array* outs = p.tableArray(root, "outputs", "[[outputs]]")) {
      for (const toml::node& e : *outs) {
        p.parseOutput(*e.as_table());
        if (p.failed()) break;
      }
    }
  if (!p.failed())
    if (const toml::table* t = p.table(root, "calibration")) p.parseCalibration(*t);
  if (!p.failed())
    if (const toml::table* t = p.table(root, "realtime")) p.parseRealtime(*t);
  if (!p.failed())
    if (const toml::table* t = p.table(root, "liveview")) p.parseLiveView(*t);
  if (!p.failed())
    if (const toml::table* t = p.table(root, "pivot")) p.parsePivot(*t);
  if (p.failed()) {
    error = p.error();
    return false;
  }
  out.recording_toml = recordingToml(root, path);
  return true;
}

bool checkTagLayout(const Config& config, std::string& error) {
  if (config.camera.kind == SourceKind::kSim || config.tags_given) return true;
  const std::string where = config.path.empty() ? std::string("configuration") : config.path;
  error = where + ":" + std::to_string(config.camera.line) + ": [camera] source: \"" +
          config.camera.source +
          "\" needs the tag layout: add [[tags]] entries (only \"sim\" has its own)";
  return false;
}

bool loadConfig(const std::string& path, Config& out, std::string& error) {
  std::string text;
  if (!readTextFile(path, "the configuration file", kMaxTextFileBytes, text, error)) return false;
  return parseConfig(text, path, out, error);
}

core::CameraIntrinsics configuredIntrinsics(const Config& config) {
  const CameraConfig& c = config.camera;
  core::CameraIntrinsics K;
  if (c.width) K.width = *c.width;
  if (c.height) K.height = *c.height;
  K.cx = 0.5 * (K.width - 1);
  K.cy = 0.5 * (K.height - 1);
  if (c.fx) K.fx = *c.fx;
  if (c.fy) K.fy = *c.fy;
  if (c.cx) K.cx = *c.cx;
  if (c.cy) K.cy = *c.cy;
  if (c.distortion) K.distortion = *c.distortion;
  return K;
}

bool intrinsicsKnown(const Config& config) {
  if (config.camera.kind == SourceKind::kSim) return true;
  const CameraConfig& c = config.camera;
  return c.fx && c.fy && c.cx && c.cy;
}

}  // namespace tagtruth::firmware
