#include "config/intrinsics_import.hpp"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "config/bounded_file.hpp"

namespace tagtruth::firmware {

namespace {

struct ImportError {
  std::string text;
};

class YamlReader {
 public:
  YamlReader(std::string path, const YAML::Node& root) : path_(std::move(path)), root_(root) {}

  [[noreturn]] void fail(const YAML::Node& at, const std::string& field,
                         const std::string& what) const {
    const int line = at.IsDefined() && at.Mark().line >= 0 ? at.Mark().line + 1 : 0;
    throw ImportError{path_ + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " +
                      field + ": " + what};
  }

  // The first of the keys present at the top level; undefined node when none is.
  YAML::Node first(std::initializer_list<const char*> keys, std::string& found) const {
    for (const char* k : keys) {
      const YAML::Node n = root_[k];
      if (n.IsDefined() && !n.IsNull()) {
        found = k;
        return n;
      }
    }
    return YAML::Node(YAML::NodeType::Undefined);
  }

  double number(const YAML::Node& n, const std::string& field) const {
    if (!n.IsScalar()) fail(n, field, "expected a number");
    try {
      const double v = n.as<double>();
      if (!std::isfinite(v)) fail(n, field, "expected a finite number, got " + n.Scalar());
      return v;
    } catch (const YAML::Exception&) {
      fail(n, field, "expected a number, got \"" + n.Scalar() + "\"");
    }
  }

  int positiveInt(const YAML::Node& n, const std::string& field) const {
    if (!n.IsScalar()) fail(n, field, "expected a whole number");
    try {
      const int v = n.as<int>();
      if (v <= 0) fail(n, field, "expected a positive whole number, got " + n.Scalar());
      return v;
    } catch (const YAML::Exception&) {
      fail(n, field, "expected a whole number, got \"" + n.Scalar() + "\"");
    }
  }

  // A matrix: an OpenCV/ROS map {rows, cols, data} or a bare sequence of numbers.
  // Returns its data in row-major order; rows/cols checked against the map's own.
  std::vector<double> matrix(const YAML::Node& n, const std::string& field, int& rows,
                             int& cols) const {
    YAML::Node data = n;
    rows = cols = -1;
    if (n.IsMap()) {
      if (n["rows"]) rows = positiveInt(n["rows"], field + ".rows");
      if (n["cols"]) cols = positiveInt(n["cols"], field + ".cols");
      if (n["dt"] && n["dt"].IsScalar() && n["dt"].Scalar() != "d" && n["dt"].Scalar() != "f")
        fail(n["dt"], field + ".dt", "expected d or f (a real matrix), got " + n["dt"].Scalar());
      data = n["data"];
      if (!data.IsDefined()) fail(n, field + ".data", "missing");
    }
    if (!data.IsSequence())
      fail(data, field + (n.IsMap() ? ".data" : ""), "expected a list of numbers");
    std::vector<double> v;
    for (std::size_t i = 0; i < data.size(); ++i)
      v.push_back(number(data[i], field + ".data[" + std::to_string(i) + "]"));
    if (rows > 0 && cols > 0 && static_cast<std::size_t>(rows * cols) != v.size())
      fail(data, field + ".data",
           "expected rows x cols = " + std::to_string(rows * cols) + " numbers, got " +
               std::to_string(v.size()));
    return v;
  }

  const std::string& path() const { return path_; }

 private:
  std::string path_;
  YAML::Node root_;
};

void parseRoot(const YAML::Node& root, const std::string& path, bool opencv,
               ImportedIntrinsics& out) {
  YamlReader in(path, root);
  if (!root.IsMap()) in.fail(root, "file", "expected a YAML mapping of calibration fields");
  out = ImportedIntrinsics{};
  out.format = opencv ? "OpenCV" : "ROS camera_info";
  core::CameraIntrinsics& K = out.intrinsics;

  std::string key;
  YAML::Node w = in.first({"image_width", "width", "imageWidth"}, key);
  if (!w.IsDefined())
    in.fail(root, "image_width", "missing (the image size the calibration is for)");
  K.width = in.positiveInt(w, key);
  YAML::Node h = in.first({"image_height", "height", "imageHeight"}, key);
  if (!h.IsDefined()) in.fail(root, "image_height", "missing");
  K.height = in.positiveInt(h, key);

  if (root["camera_name"] && root["camera_name"].IsScalar())
    out.camera_name = root["camera_name"].Scalar();

  YAML::Node km = in.first({"camera_matrix", "K", "cameraMatrix", "k"}, key);
  if (!km.IsDefined()) in.fail(root, "camera_matrix", "missing (expected camera_matrix or K)");
  int rows = 0, cols = 0;
  const std::vector<double> k = in.matrix(km, key, rows, cols);
  if (k.size() != 9 || (rows > 0 && rows != 3) || (cols > 0 && cols != 3))
    in.fail(km, key, "expected a 3x3 matrix (9 numbers), got " + std::to_string(k.size()));
  K.fx = k[0];
  K.fy = k[4];
  K.cx = k[2];
  K.cy = k[5];
  if (!(K.fx >= core::kMinFocalPx && K.fx <= core::kMaxFocalPx && K.fy >= core::kMinFocalPx &&
        K.fy <= core::kMaxFocalPx))
    in.fail(km, key, "focal lengths must be within 1..1e6 px");
  if (!(std::abs(K.cx) <= core::kMaxPrincipalPointPx &&
        std::abs(K.cy) <= core::kMaxPrincipalPointPx))
    in.fail(km, key, "principal point must be within 1e6 px of the image");
  if (std::abs(k[1]) > 1e-9 * K.fx)
    in.fail(km, key, "non-zero skew (K[0][1]) is not supported by the pinhole model");
  if (k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || std::abs(k[8] - 1.0) > 1e-9)
    in.fail(km, key, "expected the last row [0 0 1] and K[1][0] = 0");

  if (root["distortion_model"]) {
    const YAML::Node m = root["distortion_model"];
    const std::string model = m.IsScalar() ? m.Scalar() : "";
    if (model != "plumb_bob" && model != "rational_polynomial")
      in.fail(m, "distortion_model",
              "'" + model +
                  "' is not supported (plumb_bob, i.e. OpenCV's k1 k2 p1 p2 k3, or "
                  "rational_polynomial with k4..k6 = 0)");
  }
  YAML::Node dm = in.first(
      {"distortion_coefficients", "D", "dist_coeffs", "distCoeffs", "distortion", "d"}, key);
  K.distortion = {0, 0, 0, 0, 0};
  if (dm.IsDefined()) {
    const std::vector<double> d = in.matrix(dm, key, rows, cols);
    if (d.size() != 0 && d.size() != 4 && d.size() != 5 && d.size() != 8 && d.size() != 12 &&
        d.size() != 14)
      in.fail(dm, key, "expected 4, 5 or 8 coefficients, got " + std::to_string(d.size()));
    for (std::size_t i = 5; i < d.size(); ++i)
      if (d[i] != 0.0)
        in.fail(dm, key,
                "coefficient " + std::to_string(i) +
                    " is non-zero: only OpenCV's 5-term model (k1 k2 p1 p2 k3) is supported");
    for (std::size_t i = 0; i < d.size() && i < 5; ++i) K.distortion[i] = d[i];
  }
  if (K.cx < -0.5 || K.cx > K.width - 0.5 || K.cy < -0.5 || K.cy > K.height - 0.5)
    in.fail(km, key,
            "principal point lies outside the " + std::to_string(K.width) + "x" +
                std::to_string(K.height) + " image");
}

}  // namespace

bool parseIntrinsicsYaml(const std::string& text, const std::string& path, ImportedIntrinsics& out,
                         std::string& error) {
  // cv::FileStorage writes "%YAML:1.0", which is not YAML 1.2 syntax for the directive:
  // blank that line out (keeping line numbers) and parse the rest as ordinary YAML.
  std::string body = text;
  const bool opencv = body.rfind("%YAML:", 0) == 0;
  if (opencv) {
    const std::size_t eol = body.find('\n');
    body.replace(0, eol == std::string::npos ? body.size() : eol, "#");
  }
  try {
    const YAML::Node root = YAML::Load(body);
    parseRoot(root, path, opencv, out);
    return true;
  } catch (const ImportError& e) {
    error = e.text;
  } catch (const YAML::Exception& e) {
    error = path + (e.mark.line >= 0 ? ":" + std::to_string(e.mark.line + 1) : std::string()) +
            ": YAML syntax error: " + e.msg;
  }
  return false;
}

bool importIntrinsicsFile(const std::string& path, ImportedIntrinsics& out, std::string& error) {
  std::string text;
  if (!readTextFile(path, "the intrinsics file", kMaxTextFileBytes, text, error)) return false;
  return parseIntrinsicsYaml(text, path, out, error);
}

}  // namespace tagtruth::firmware
