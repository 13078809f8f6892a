// tagtruth calib show [--json] | export FILE | import FILE | erase [--yes] |
//                import-intrinsics FILE   [--config FILE] [--store PATH]
// The stored calibration record (calibration_store_access.hpp): read it, move it between
// boxes as a human-readable TOML file, erase it, or store camera intrinsics with it.
#include <toml++/toml.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <initializer_list>
#include <sstream>
#include <string>
#include <vector>

#include "app/args.hpp"
#include "app/commands.hpp"
#include "calibration/calibration_store_access.hpp"
#include "config/bounded_file.hpp"
#include "config/config.hpp"
#include "config/intrinsics_import.hpp"
#include "config/toml_fields.hpp"
#include "logging/json_text.hpp"
#include "tagtruth/core/estimation/pivot_prior.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/version.hpp"

namespace tagtruth::firmware {

namespace {

constexpr const char* kExportFormat = "tagtruth-calibration";
constexpr std::int64_t kExportFormatVersion = 1;
// An imported R_inertial_camera must be a rotation to this tolerance (exported files
// carry 17 significant digits; hand edits with 4-5 digits pass and are re-orthonormalised).
constexpr double kImportRotationTolerance = 1e-4;

void printCalibHelp(std::FILE* out) {
  std::fprintf(out,
               "usage: tagtruth calib <action> [--config FILE] [--store PATH]\n\n"
               "  show [--json]            the stored calibration (R_IC, Euler angles, residuals,\n"
               "                           intrinsics, time, camera)\n"
               "  export FILE              write it as a TOML file a human can read\n"
               "  import FILE              store a file written by export\n"
               "  erase [--yes]            erase both slots of the store\n"
               "  import-intrinsics FILE   store camera intrinsics from a ROS camera_info or\n"
               "                           OpenCV calibration YAML file with the calibration\n"
               "                           (drops a stored pivot: it was learnt with the old)\n"
               "  forget-pivot             drop the air bearing's pivot a run kept with the\n"
               "                           calibration (the next run learns it again)\n\n"
               "The store is [calibration] store of --config (default %s);\n"
               "--store PATH overrides it (mtd:/dev/mtdN for a Linux MTD partition).\n",
               kDefaultCalibrationStore);
}

// The shortest decimal text that reads back as exactly v (15 to 17 significant digits).
std::string num(double v) {
  char buf[40];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // keep TOML floats floats
  return s;
}

std::string utcText(std::int64_t unix_s) {
  const auto t = static_cast<std::time_t>(unix_s);
  std::tm tm{};
  char buf[40];
  if (gmtime_r(&t, &tm) == nullptr ||
      std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm) == 0)
    return "";
  return buf;
}

std::string quoted(const std::string& s) {  // a TOML basic string
  std::string o = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += static_cast<char>(c);
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      o += buf;
    } else {
      o += static_cast<char>(c);
    }
  }
  return o + "\"";
}

void printText(const core::CalibrationRecord& r, const std::string& origin) {
  std::printf("calibration: %s\n", origin.c_str());
  if (r.has_extrinsics) {
    const core::Euler321 e = core::euler321FromRotation(r.R_IC);
    std::printf("R_IC (camera -> inertial):\n");
    for (int i = 0; i < 3; ++i)
      std::printf("  [ %11.8f %11.8f %11.8f ]\n", r.R_IC(i, 0), r.R_IC(i, 1), r.R_IC(i, 2));
    std::printf("3-2-1 Euler angles: roll %.4f deg, pitch %.4f deg, yaw %.4f deg\n",
                core::rad2deg(e.roll), core::rad2deg(e.pitch), core::rad2deg(e.yaw));
    std::printf("RMS residual %.4f deg over %zu placements\n", r.rms_deg, r.placement_count);
    for (std::size_t i = 0; i < r.placement_count; ++i) {
      const core::RecordPlacement& p = r.placements[i];
      std::printf(
          "  placement %zu: plate r:p:y %g:%g:%g deg, %u frames, %u tags, residual %.4f "
          "deg (leave-one-out %.4f)\n",
          i + 1, p.plate_attitude_deg.roll, p.plate_attitude_deg.pitch, p.plate_attitude_deg.yaw,
          p.frames, p.tags, p.residual_deg, p.loo_residual_deg);
    }
  } else {
    std::printf("no R_IC (intrinsics only): run tagtruth calibrate\n");
  }
  if (r.has_intrinsics) {
    const core::CameraIntrinsics& K = r.intrinsics;
    std::printf(
        "intrinsics: %dx%d fx %.4f fy %.4f cx %.4f cy %.4f distortion [%g %g %g %g %g]%s%s\n",
        K.width, K.height, K.fx, K.fy, K.cx, K.cy, K.distortion[0], K.distortion[1],
        K.distortion[2], K.distortion[3], K.distortion[4],
        r.intrinsics_source.length() ? " from " : "", r.intrinsics_source.c_str());
  } else {
    std::printf("intrinsics: not stored\n");
  }
  if (r.has_pivot) {
    const core::RecordPivot& p = r.pivot;
    const core::Vec3 sb = p.cov.diagonal().head<3>().cwiseSqrt() * 1e3;
    const core::Vec3 sc = p.cov.diagonal().tail<3>().cwiseSqrt() * 1e3;
    std::printf(
        "pivot: p_B [%.4f %.4f %.4f] m (sigma %.2f %.2f %.2f mm), p_C [%.4f %.4f %.4f] m "
        "(sigma %.2f %.2f %.2f mm), from %u frames of a run that ended %s\n",
        p.p_B.x(), p.p_B.y(), p.p_B.z(), sb.x(), sb.y(), sb.z(), p.p_C.x(), p.p_C.y(), p.p_C.z(),
        sc.x(), sc.y(), sc.z(), static_cast<unsigned>(p.frames), utcText(p.learnt_unix_s).c_str());
  } else {
    std::printf("pivot: none kept (a run with this calibration learns it and keeps it)\n");
  }
  std::printf("time: %s (%lld)\ncamera: %s\ntool: %s\n", utcText(r.time_unix_s).c_str(),
              static_cast<long long>(r.time_unix_s), r.camera.c_str(), r.tool_version.c_str());
}

void printJson(const core::CalibrationRecord& r, const std::string& store,
               const std::string& origin) {
  // The layout is by hand (one line per field, short objects inline); the strings are
  // the JSON library's.
  const auto str = [](const std::string& text) { return jsonText(nlohmann::ordered_json(text)); };
  std::string o = "{\n";
  o += "  \"store\": " + str(store) + ",\n";
  o += "  \"origin\": " + str(origin) + ",\n";
  o += std::string("  \"has_extrinsics\": ") + (r.has_extrinsics ? "true" : "false") + ",\n";
  if (r.has_extrinsics) {
    o += "  \"R_inertial_camera\": [";
    for (int i = 0; i < 3; ++i) {
      o += i ? ", [" : "[";
      for (int j = 0; j < 3; ++j) o += (j ? ", " : "") + num(r.R_IC(i, j));
      o += "]";
    }
    o += "],\n";
    const core::Euler321 e = core::euler321FromRotation(r.R_IC);
    o += "  \"euler_deg\": {\"roll\": " + num(core::rad2deg(e.roll)) +
         ", \"pitch\": " + num(core::rad2deg(e.pitch)) + ", \"yaw\": " + num(core::rad2deg(e.yaw)) +
         "},\n";
  } else {
    o += "  \"R_inertial_camera\": null,\n  \"euler_deg\": null,\n";
  }
  o += "  \"rms_deg\": " + num(r.rms_deg) + ",\n";
  o += "  \"residuals\": [";
  for (std::size_t i = 0; i < r.placement_count; ++i) {
    const core::RecordPlacement& p = r.placements[i];
    o += (i ? ",\n    " : "\n    ");
    o += "{\"roll_deg\": " + num(p.plate_attitude_deg.roll) +
         ", \"pitch_deg\": " + num(p.plate_attitude_deg.pitch) +
         ", \"yaw_deg\": " + num(p.plate_attitude_deg.yaw) +
         ", \"residual_deg\": " + num(p.residual_deg) +
         ", \"loo_residual_deg\": " + num(p.loo_residual_deg) +
         ", \"frames\": " + std::to_string(p.frames) + ", \"tags\": " + std::to_string(p.tags) +
         "}";
  }
  o += r.placement_count ? "\n  ],\n" : "],\n";
  if (r.has_intrinsics) {
    const core::CameraIntrinsics& K = r.intrinsics;
    o += "  \"intrinsics\": {\"width\": " + std::to_string(K.width) +
         ", \"height\": " + std::to_string(K.height) + ", \"fx\": " + num(K.fx) +
         ", \"fy\": " + num(K.fy) + ", \"cx\": " + num(K.cx) + ", \"cy\": " + num(K.cy) +
         ", \"distortion\": [";
    for (int i = 0; i < 5; ++i)
      o += (i ? ", " : "") + num(K.distortion[static_cast<std::size_t>(i)]);
    o += "], \"source\": " + str(r.intrinsics_source.c_str()) + "},\n";
  } else {
    o += "  \"intrinsics\": null,\n";
  }
  if (r.has_pivot) {
    const core::RecordPivot& p = r.pivot;
    const auto vec = [](const core::Vec3& v) {
      return "[" + num(v.x()) + ", " + num(v.y()) + ", " + num(v.z()) + "]";
    };
    o += "  \"pivot\": {\"p_B_m\": " + vec(p.p_B) + ", \"p_C_m\": " + vec(p.p_C) +
         ", \"frames\": " + std::to_string(p.frames) +
         ", \"learnt_unix_s\": " + std::to_string(p.learnt_unix_s) + ", \"covariance_m2\": [";
    for (int i = 0; i < 6; ++i) {
      o += i ? ", [" : "[";
      for (int j = 0; j < 6; ++j) o += (j ? ", " : "") + num(p.cov(i, j));
      o += "]";
    }
    o += "]},\n";
  } else {
    o += "  \"pivot\": null,\n";
  }
  o += "  \"time_unix_s\": " + std::to_string(r.time_unix_s) + ",\n";
  o += "  \"time_utc\": " + str(utcText(r.time_unix_s)) + ",\n";
  o += "  \"camera\": " + str(r.camera.c_str()) + ",\n";
  o += "  \"tool_version\": " + str(r.tool_version.c_str()) + "\n}\n";
  std::fputs(o.c_str(), stdout);
}

std::string exportToml(const core::CalibrationRecord& r) {
  std::string o;
  o += "# tagtruth calibration record, written by `tagtruth calib export`.\n"
       "# `tagtruth calib import FILE` stores it again. R_inertial_camera maps camera\n"
       "# coordinates into the inertial frame (v_I = R * v_C); euler_deg and time_utc are\n"
       "# for reading only (R_inertial_camera and time_unix_s are what is imported).\n";
  o += std::string("format = \"") + kExportFormat + "\"\n";
  o += "format_version = " + std::to_string(kExportFormatVersion) + "\n";
  o += std::string("has_extrinsics = ") + (r.has_extrinsics ? "true" : "false") + "\n";
  if (r.has_extrinsics) {
    o += "R_inertial_camera = [\n";
    for (int i = 0; i < 3; ++i)
      o += "  [" + num(r.R_IC(i, 0)) + ", " + num(r.R_IC(i, 1)) + ", " + num(r.R_IC(i, 2)) + "],\n";
    o += "]\n";
    const core::Euler321 e = core::euler321FromRotation(r.R_IC);
    char buf[160];
    std::snprintf(buf, sizeof(buf), "euler_deg = { roll = %.6f, pitch = %.6f, yaw = %.6f }\n",
                  core::rad2deg(e.roll), core::rad2deg(e.pitch), core::rad2deg(e.yaw));
    o += buf;
  }
  o += "rms_deg = " + num(r.rms_deg) + "\n";
  o += "time_unix_s = " + std::to_string(r.time_unix_s) + "\n";
  o += "time_utc = " + quoted(utcText(r.time_unix_s)) + "\n";
  o += "camera = " + quoted(r.camera.c_str()) + "\n";
  o += "tool_version = " + quoted(r.tool_version.c_str()) + "\n";
  if (r.has_intrinsics) {
    const core::CameraIntrinsics& K = r.intrinsics;
    o += "\n[intrinsics]\n";
    o += "source = " + quoted(r.intrinsics_source.c_str()) + "\n";
    o += "width = " + std::to_string(K.width) + "\nheight = " + std::to_string(K.height) + "\n";
    o += "fx = " + num(K.fx) + "\nfy = " + num(K.fy) + "\ncx = " + num(K.cx) +
         "\ncy = " + num(K.cy) + "\n";
    o += "distortion = [";
    for (int i = 0; i < 5; ++i)
      o += (i ? ", " : "") + num(K.distortion[static_cast<std::size_t>(i)]);
    o += "]  # k1 k2 p1 p2 k3\n";
  }
  if (r.has_pivot) {
    const core::RecordPivot& p = r.pivot;
    o += "\n# the air bearing's pivot a run learnt with this calibration (metres, m^2); the\n"
         "# same keys in a configuration's [pivot] hold it by hand\n[pivot]\n";
    o += "body_m = [" + num(p.p_B.x()) + ", " + num(p.p_B.y()) + ", " + num(p.p_B.z()) + "]\n";
    o += "camera_m = [" + num(p.p_C.x()) + ", " + num(p.p_C.y()) + ", " + num(p.p_C.z()) + "]\n";
    o += "covariance_m2 = [\n";
    for (int i = 0; i < 6; ++i) {
      o += "  [";
      for (int j = 0; j < 6; ++j) o += (j ? ", " : "") + num(p.cov(i, j));
      o += "],\n";
    }
    o += "]\nframes = " + std::to_string(p.frames) +
         "\nlearnt_unix_s = " + std::to_string(p.learnt_unix_s) + "\n";
  }
  for (std::size_t i = 0; i < r.placement_count; ++i) {
    const core::RecordPlacement& p = r.placements[i];
    o += "\n[[placements]]\n";
    o += "roll_deg = " + num(p.plate_attitude_deg.roll) +
         "\npitch_deg = " + num(p.plate_attitude_deg.pitch) +
         "\nyaw_deg = " + num(p.plate_attitude_deg.yaw) + "\n";
    o += "residual_deg = " + num(p.residual_deg) +
         "\nloo_residual_deg = " + num(p.loo_residual_deg) + "\n";
    o += "frames = " + std::to_string(p.frames) + "\ntags = " + std::to_string(p.tags) + "\n";
  }
  return o;
}

// Parses an exported file back into a record; errors name file:line and the key. Every key
// of the format is required but the read-only ones (euler_deg, time_utc) and the strings.
class ImportParser : public toml_fields::TomlErrors {
 public:
  using TomlErrors::TomlErrors;

  bool parse(const toml::table& root, core::CalibrationRecord& r) {
    if (!keys(root, "",
              {"format", "format_version", "has_extrinsics", "R_inertial_camera", "euler_deg",
               "rms_deg", "time_unix_s", "time_utc", "camera", "tool_version", "intrinsics",
               "placements", "pivot"}))
      return false;
    const toml::node* fmt = root.get("format");
    if (fmt == nullptr || fmt->value<std::string>() != std::string(kExportFormat))
      return fail(
          fmt ? fmt : &root, "format",
          std::string("expected \"") + kExportFormat + "\" (a file written by calib export)");
    std::int64_t version = 0;
    if (!integer(root, "format_version", "", version, 1, kExportFormatVersion)) return false;
    const toml::node* he = root.get("has_extrinsics");
    if (he == nullptr || !he->is_boolean())
      return fail(he ? he : &root, "has_extrinsics", "expected true or false");
    r.has_extrinsics = he->as_boolean()->get();
    if (r.has_extrinsics) {
      if (!parseExtrinsics(root, r)) return false;
    } else if (root.get("R_inertial_camera") != nullptr) {
      return fail(root.get("R_inertial_camera"), "R_inertial_camera",
                  "given with has_extrinsics = false");
    }
    if (!number(root, "rms_deg", "", r.rms_deg)) return false;
    if (r.rms_deg < 0) return fail(root.get("rms_deg"), "rms_deg", "must not be negative");
    if (!integer(root, "time_unix_s", "", r.time_unix_s, 0, INT64_MAX)) return false;
    if (!text(root, "camera", "", r.camera) || !text(root, "tool_version", "", r.tool_version))
      return false;
    if (const toml::node* in = root.get("intrinsics"))
      if (!parseIntrinsics(*in, r)) return false;
    r.placement_count = 0;
    if (const toml::node* pn = root.get("placements"))
      if (!parsePlacements(*pn, r)) return false;
    r.has_pivot = false;
    if (const toml::node* pv = root.get("pivot"))
      if (!parsePivot(*pv, r)) return false;
    return true;
  }

 private:
  bool keys(const toml::table& t, const std::string& section,
            std::initializer_list<const char*> allowed) {
    const toml::key* k = toml_fields::unknownKey(t, allowed);
    if (k == nullptr) return true;
    return fail(t.get(k->str()), section + std::string(k->str()), "unknown key");
  }
  bool number(const toml::table& t, const char* key, const std::string& section, double& v) {
    const toml::node* n = t.get(key);
    if (n == nullptr) return fail(&t, section + key, "missing");
    const std::optional<double> d = toml_fields::finiteNumber(*n);
    if (!d) return fail(n, section + key, "expected a number");
    v = *d;
    return true;
  }
  bool integer(const toml::table& t, const char* key, const std::string& section, std::int64_t& v,
               std::int64_t lo, std::int64_t hi) {
    const toml::node* n = t.get(key);
    if (n == nullptr) return fail(&t, section + key, "missing");
    const std::optional<std::int64_t> i = toml_fields::integerIn(*n, lo, hi);
    if (!i)
      return fail(
          n, section + key,
          "expected a whole number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    v = *i;
    return true;
  }
  bool text(const toml::table& t, const char* key, const std::string& section,
            core::RecordText& out) {
    const toml::node* n = t.get(key);
    if (n == nullptr) return true;
    const toml::value<std::string>* s = n->as_string();
    if (s == nullptr) return fail(n, section + key, "expected a string");
    if (!out.assign(s->get().c_str()))
      return fail(n, section + key,
                  "longer than " + std::to_string(core::kRecordTextCapacity - 1) + " bytes");
    return true;
  }

  // R_inertial_camera (a rotation to kImportRotationTolerance) and, when given, the
  // euler_deg written beside it, which must agree.
  bool parseExtrinsics(const toml::table& root, core::CalibrationRecord& r) {
    const toml::node* rn = root.get("R_inertial_camera");
    if (rn == nullptr) return fail(&root, "R_inertial_camera", "missing");
    const toml::array* rows = rn->as_array();
    if (rows == nullptr || rows->size() != 3)
      return fail(rn, "R_inertial_camera", "expected three rows");
    core::Mat3 R;
    for (std::size_t i = 0; i < 3; ++i) {
      const toml::array* row = (*rows)[i].as_array();
      if (row == nullptr || row->size() != 3)
        return fail(rn, "R_inertial_camera",
                    "row " + std::to_string(i + 1) + ": expected three numbers");
      for (std::size_t j = 0; j < 3; ++j) {
        const std::optional<double> d = toml_fields::finiteNumber((*row)[j]);
        if (!d)
          return fail(&(*row)[j], "R_inertial_camera",
                      "row " + std::to_string(i + 1) + ": expected numbers");
        R(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = *d;
      }
    }
    const double err = (R * R.transpose() - core::Mat3::Identity()).cwiseAbs().maxCoeff();
    if (err > kImportRotationTolerance ||
        std::abs(R.determinant() - 1.0) > kImportRotationTolerance)
      return fail(rn, "R_inertial_camera", "not a rotation matrix (R R^T != I or det != 1)");
    r.R_IC = core::orthonormalize(R);
    if (const toml::table* e = root.get_as<toml::table>("euler_deg")) {
      double roll = 0, pitch = 0, yaw = 0;
      if (!keys(*e, "euler_deg.", {"roll", "pitch", "yaw"}) ||
          !number(*e, "roll", "euler_deg.", roll) || !number(*e, "pitch", "euler_deg.", pitch) ||
          !number(*e, "yaw", "euler_deg.", yaw))
        return false;
      const core::Mat3 Re = core::rotationFromEuler321(
          {core::deg2rad(roll), core::deg2rad(pitch), core::deg2rad(yaw)});
      if (core::rad2deg(core::rotationAngleBetween(Re, r.R_IC)) > 0.01)
        return fail(e, "euler_deg", "disagrees with R_inertial_camera (edit one, not both)");
    }
    return true;
  }

  bool parseIntrinsics(const toml::node& in, core::CalibrationRecord& r) {
    const toml::table* t = in.as_table();
    if (t == nullptr) return fail(&in, "intrinsics", "expected a table");
    if (!keys(*t, "intrinsics.",
              {"source", "width", "height", "fx", "fy", "cx", "cy", "distortion"}))
      return false;
    core::CameraIntrinsics& K = r.intrinsics;
    std::int64_t w = 0, h = 0;
    if (!integer(*t, "width", "intrinsics.", w, 1, 65535) ||
        !integer(*t, "height", "intrinsics.", h, 1, 65535) ||
        !number(*t, "fx", "intrinsics.", K.fx) || !number(*t, "fy", "intrinsics.", K.fy) ||
        !number(*t, "cx", "intrinsics.", K.cx) || !number(*t, "cy", "intrinsics.", K.cy) ||
        !text(*t, "source", "intrinsics.", r.intrinsics_source))
      return false;
    K.width = static_cast<int>(w);
    K.height = static_cast<int>(h);
    if (!(K.fx >= core::kMinFocalPx && K.fx <= core::kMaxFocalPx && K.fy >= core::kMinFocalPx &&
          K.fy <= core::kMaxFocalPx))
      return fail(t, "intrinsics.fx", "focal lengths must be within 1..1e6 px");
    K.distortion = {0, 0, 0, 0, 0};
    if (const toml::node* d = t->get("distortion")) {
      const toml::array* a = d->as_array();
      if (a == nullptr || a->size() != 5)
        return fail(d, "intrinsics.distortion", "expected 5 numbers");
      for (std::size_t i = 0; i < 5; ++i) {
        const std::optional<double> v = toml_fields::finiteNumber((*a)[i]);
        if (!v) return fail(d, "intrinsics.distortion", "expected 5 numbers");
        K.distortion[i] = *v;
      }
    }
    r.has_intrinsics = true;
    return true;
  }

  bool vector3(const toml::table& t, const char* key, core::Vec3& v) {
    const toml::node* n = t.get(key);
    if (n == nullptr) return fail(&t, std::string("pivot.") + key, "missing");
    const toml::array* a = n->as_array();
    if (a == nullptr || a->size() != 3)
      return fail(n, std::string("pivot.") + key, "expected 3 numbers (metres)");
    for (std::size_t i = 0; i < 3; ++i) {
      const std::optional<double> d = toml_fields::finiteNumber((*a)[i]);
      if (!d) return fail(n, std::string("pivot.") + key, "expected 3 numbers (metres)");
      v[static_cast<Eigen::Index>(i)] = *d;
    }
    return true;
  }

  bool parsePivot(const toml::node& pv, core::CalibrationRecord& r) {
    const toml::table* t = pv.as_table();
    if (t == nullptr) return fail(&pv, "pivot", "expected a table");
    if (!keys(*t, "pivot.", {"body_m", "camera_m", "covariance_m2", "frames", "learnt_unix_s"}))
      return false;
    core::RecordPivot& p = r.pivot;
    std::int64_t frames = 0;
    if (!vector3(*t, "body_m", p.p_B) || !vector3(*t, "camera_m", p.p_C) ||
        !integer(*t, "frames", "pivot.", frames, 0, 65535) ||
        !integer(*t, "learnt_unix_s", "pivot.", p.learnt_unix_s, 0, INT64_MAX))
      return false;
    p.frames = static_cast<std::uint16_t>(frames);
    const toml::node* cn = t->get("covariance_m2");
    if (cn == nullptr) return fail(t, "pivot.covariance_m2", "missing");
    const toml::array* rows = cn->as_array();
    if (rows == nullptr || rows->size() != 6)
      return fail(cn, "pivot.covariance_m2", "expected six rows of six numbers (m^2)");
    for (std::size_t i = 0; i < 6; ++i) {
      const toml::array* row = (*rows)[i].as_array();
      if (row == nullptr || row->size() != 6)
        return fail(cn, "pivot.covariance_m2", "expected six rows of six numbers (m^2)");
      for (std::size_t j = 0; j < 6; ++j) {
        const std::optional<double> d = toml_fields::finiteNumber((*row)[j]);
        if (!d) return fail(&(*row)[j], "pivot.covariance_m2", "expected numbers");
        p.cov(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = *d;
      }
    }
    switch (core::checkPivotCovariance(p.cov, p.cov)) {
      case core::PivotCovarianceCheck::kNotSymmetric:
        return fail(cn, "pivot.covariance_m2", "not symmetric");
      case core::PivotCovarianceCheck::kNotPositiveDefinite:
        return fail(cn, "pivot.covariance_m2", "not positive definite");
      case core::PivotCovarianceCheck::kOk:
        break;
    }
    r.has_pivot = true;
    return true;
  }

  bool parsePlacements(const toml::node& pn, core::CalibrationRecord& r) {
    const toml::array* a = pn.as_array();
    if (a == nullptr || !a->is_array_of_tables())
      return fail(&pn, "placements", "expected [[placements]] tables");
    if (a->size() > core::kMaxRecordPlacements)
      return fail(&pn, "placements", "at most " + std::to_string(core::kMaxRecordPlacements));
    for (const toml::node& e : *a) {
      const toml::table& t = *e.as_table();
      core::RecordPlacement& p = r.placements[r.placement_count++];
      std::int64_t frames = 0, tags = 0;
      if (!keys(t, "placements.",
                {"roll_deg", "pitch_deg", "yaw_deg", "residual_deg", "loo_residual_deg", "frames",
                 "tags"}) ||
          !number(t, "roll_deg", "placements.", p.plate_attitude_deg.roll) ||
          !number(t, "pitch_deg", "placements.", p.plate_attitude_deg.pitch) ||
          !number(t, "yaw_deg", "placements.", p.plate_attitude_deg.yaw) ||
          !number(t, "residual_deg", "placements.", p.residual_deg) ||
          !number(t, "loo_residual_deg", "placements.", p.loo_residual_deg) ||
          !integer(t, "frames", "placements.", frames, 0, 65535) ||
          !integer(t, "tags", "placements.", tags, 0, 65535))
        return false;
      p.frames = static_cast<std::uint16_t>(frames);
      p.tags = static_cast<std::uint16_t>(tags);
    }
    return true;
  }
};

bool confirm(const std::string& question) {
  std::printf("%s [y/N] ", question.c_str());
  std::fflush(stdout);
  char buf[64];
  if (std::fgets(buf, sizeof(buf), stdin) == nullptr) return false;
  return buf[0] == 'y' || buf[0] == 'Y';
}

}  // namespace

int cmdCalib(int argc, char** argv) {
  std::string action, file, config_path, store_override;
  bool json = false, yes = false;
  std::vector<std::string> positionals;  // ACTION [FILE]
  ArgParser args("tagtruth calib", " (try --help)");
  args.help(printCalibHelp)
      .flag({"--json"}, json)
      .flag({"--yes", "-y"}, yes)
      .option({"--config"}, config_path)
      .option({"--store"}, store_override)
      .positionals(positionals, 2,
                   [](const std::vector<std::string>&, const std::string& extra) {
                     return "unexpected argument '" + extra + "'";
                   })
      .loneDashIsOption(true);
  int exit_code = kExitOk;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (positionals.size() > 0) action = positionals[0];
  if (positionals.size() > 1) file = positionals[1];
  const bool needs_file = action == "export" || action == "import" || action == "import-intrinsics";
  const bool known =
      needs_file || action == "show" || action == "erase" || action == "forget-pivot";
  if (!known) {
    std::fprintf(stderr,
                 action.empty() ? "tagtruth calib: missing action\n"
                                : "tagtruth calib: unknown action '%s'\n",
                 action.c_str());
    printCalibHelp(stderr);
    return kExitBadConfig;
  }
  if (needs_file && file.empty()) {
    std::fprintf(stderr, "tagtruth calib %s: missing FILE\n", action.c_str());
    return kExitBadConfig;
  }
  if (!needs_file && !file.empty()) {
    std::fprintf(stderr, "tagtruth calib %s: unexpected argument '%s'\n", action.c_str(),
                 file.c_str());
    return kExitBadConfig;
  }
  std::string store = kDefaultCalibrationStore;
  if (!config_path.empty()) {
    Config config;
    std::string error;
    if (!loadConfig(config_path, config, error)) {
      std::fprintf(stderr, "tagtruth calib: %s\n", error.c_str());
      return kExitBadConfig;
    }
    store = config.calibration.store;
  }
  if (!store_override.empty()) store = store_override;

  std::string msg;
  if (action == "show" || action == "export") {
    core::CalibrationRecord r;
    const StoreReadResult s = readCalibrationRecord(store, r, msg);
    if (s != StoreReadResult::kOk) {
      std::fprintf(stderr, "tagtruth calib %s: %s\n", action.c_str(), msg.c_str());
      return kExitFailure;
    }
    if (action == "show") {
      if (json)
        printJson(r, store, msg);
      else
        printText(r, "store " + store + ": " + msg);
      return kExitOk;
    }
    std::ofstream out(file, std::ios::trunc);
    out << exportToml(r);
    out.close();
    if (!out) {
      std::fprintf(stderr, "tagtruth calib export: cannot write '%s': %s\n", file.c_str(),
                   std::strerror(errno));
      return kExitFailure;
    }
    std::printf("exported %s to %s\n", msg.c_str(), file.c_str());
    return kExitOk;
  }
  if (action == "import") {
    toml::table root;
    std::string text, read_error;
    if (!readTextFile(file, "the calibration file", kMaxTextFileBytes, text, read_error)) {
      std::fprintf(stderr, "tagtruth calib import: %s\n", read_error.c_str());
      return kExitBadConfig;
    }
    try {
      root = toml::parse(text, file);
    } catch (const toml::parse_error& e) {
      std::fprintf(stderr, "tagtruth calib import: %s:%d: %s\n", file.c_str(),
                   static_cast<int>(e.source().begin.line), std::string(e.description()).c_str());
      return kExitBadConfig;
    }
    core::CalibrationRecord r;
    ImportParser p(file);
    if (!p.parse(root, r)) {
      std::fprintf(stderr, "tagtruth calib import: %s\n", p.error().c_str());
      return kExitBadConfig;
    }
    if (!writeCalibrationRecord(store, r, msg)) {
      std::fprintf(stderr, "tagtruth calib import: %s\n", msg.c_str());
      return kExitFailure;
    }
    std::printf("imported %s: %s\n", file.c_str(), msg.c_str());
    return kExitOk;
  }
  if (action == "erase") {
    if (!yes && !confirm("erase the calibration in " + store + "?")) {
      std::printf("not erased\n");
      return kExitFailure;
    }
    if (!eraseCalibrationStore(store, msg)) {
      std::fprintf(stderr, "tagtruth calib erase: %s\n", msg.c_str());
      return kExitFailure;
    }
    std::printf("%s\n", msg.c_str());
    return kExitOk;
  }
  if (action == "forget-pivot") {
    core::CalibrationRecord r;
    if (readCalibrationRecord(store, r, msg) != StoreReadResult::kOk) {
      std::fprintf(stderr, "tagtruth calib forget-pivot: %s\n", msg.c_str());
      return kExitFailure;
    }
    if (!r.has_pivot) {
      std::printf("no pivot kept in %s: nothing to forget\n", store.c_str());
      return kExitOk;
    }
    r.has_pivot = false;
    if (!writeCalibrationRecord(store, r, msg)) {
      std::fprintf(stderr, "tagtruth calib forget-pivot: %s\n", msg.c_str());
      return kExitFailure;
    }
    std::printf("pivot forgotten, the calibration kept: %s\n", msg.c_str());
    return kExitOk;
  }
  // import-intrinsics
  ImportedIntrinsics imp;
  if (!importIntrinsicsFile(file, imp, msg)) {
    std::fprintf(stderr, "tagtruth calib import-intrinsics: %s\n", msg.c_str());
    return kExitBadConfig;
  }
  core::CalibrationRecord r;
  const StoreReadResult s = readCalibrationRecord(store, r, msg);
  if (s == StoreReadResult::kError) {
    std::fprintf(stderr, "tagtruth calib import-intrinsics: %s\n", msg.c_str());
    return kExitFailure;
  }
  if (s == StoreReadResult::kEmpty) {
    r = core::CalibrationRecord{};
    r.time_unix_s = static_cast<std::int64_t>(std::time(nullptr));
    (void)r.tool_version.assign(kNameAndVersion);
    (void)r.camera.assign(imp.camera_name.c_str());
  } else if (r.has_extrinsics) {
    std::printf(
        "note: the stored R_IC was estimated with the previous intrinsics; run "
        "tagtruth calibrate again for the best result\n");
  }
  if (r.has_pivot)
    std::printf(
        "note: the pivot kept with the calibration was learnt with the previous "
        "intrinsics; it is dropped and the next run learns it again\n");
  r.has_pivot = false;
  r.has_intrinsics = true;
  r.intrinsics = imp.intrinsics;
  (void)r.intrinsics_source.assign(file.c_str());
  if (!writeCalibrationRecord(store, r, msg)) {
    std::fprintf(stderr, "tagtruth calib import-intrinsics: %s\n", msg.c_str());
    return kExitFailure;
  }
  const core::CameraIntrinsics& K = imp.intrinsics;
  std::printf("imported %s intrinsics from %s: %dx%d fx %.4f fy %.4f cx %.4f cy %.4f; %s\n",
              imp.format.c_str(), file.c_str(), K.width, K.height, K.fx, K.fy, K.cx, K.cy,
              msg.c_str());
  return kExitOk;
}

}  // namespace tagtruth::firmware
