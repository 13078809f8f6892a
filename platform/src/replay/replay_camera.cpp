#include "tagtruth/platform/replay/replay_camera.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "tagtruth/platform/replay/image_decode.hpp"

namespace tagtruth::platform {

namespace fs = std::filesystem;

struct ReplayCamera::Decoder {
  JpegDecoder jpeg;
};

namespace {

constexpr const char* kTimestampsFile = "timestamps.csv";

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

// Reads a whole file with POSIX calls into buf (which must be large enough); no heap.
bool readInto(const char* path, std::uint8_t* buf, std::size_t capacity, std::size_t& size,
              char* err, std::size_t es) {
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    std::snprintf(err, es, "cannot open: %s", std::strerror(errno));
    return false;
  }
  size = 0;
  for (;;) {
    if (size == capacity) {
      // The file grew since the folder was listed: one more byte means it no longer fits.
      std::uint8_t probe;
      const ssize_t extra = ::read(fd, &probe, 1);
      ::close(fd);
      if (extra > 0) {
        std::snprintf(err, es, "file grew after the folder was listed");
        return false;
      }
      return true;
    }
    const ssize_t n = ::read(fd, buf + size, capacity - size);
    if (n < 0) {
      if (errno == EINTR) continue;
      std::snprintf(err, es, "read error: %s", std::strerror(errno));
      ::close(fd);
      return false;
    }
    if (n == 0) break;
    size += static_cast<std::size_t>(n);
  }
  ::close(fd);
  return true;
}

// timestamps.csv: `frame,t_s` or, as recordings write it since UTC was added,
// `frame,t_s,utc_s` (utc_s: Unix seconds of the same instant; an empty cell: unknown).
struct ListedTime {
  double t_s = 0.0;
  double utc_s = 0.0;
  bool has_utc = false;
};

// A time cell: false when it is not a finite number.
bool parseTime(const std::string& value, double& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtod(value.c_str(), &end);
  return !value.empty() && end != value.c_str() && *end == '\0' && errno == 0 && std::isfinite(out);
}

// The first cell of a timestamps.csv row, the file name, and the rest of the row after its
// comma. A name may be quoted as in RFC 4180 ("a,b.png", "say ""hi"".png"), which is how a
// name with a comma or a quote is written; an unquoted name ends at the first comma.
bool splitNameCell(const std::string& row, std::string& name, std::string& rest) {
  name.clear();
  std::size_t after = 0;
  if (!row.empty() && row[0] == '"') {
    std::size_t i = 1;
    for (;; ++i) {
      if (i >= row.size()) return false;  // no closing quote
      if (row[i] != '"') {
        name += row[i];
        continue;
      }
      if (i + 1 < row.size() && row[i + 1] == '"') {
        name += '"';
        ++i;
        continue;
      }
      break;
    }
    std::size_t comma = i + 1;
    while (comma < row.size() && std::isspace(static_cast<unsigned char>(row[comma]))) ++comma;
    if (comma >= row.size() || row[comma] != ',') return false;
    after = comma + 1;
  } else {
    const std::size_t comma = row.find(',');
    if (comma == std::string::npos) return false;
    name = trim(row.substr(0, comma));
    after = comma + 1;
  }
  rest = trim(row.substr(after));
  return true;
}

bool parseTimestamps(const fs::path& file, std::map<std::string, ListedTime>& times,
                     std::vector<std::string>& order, std::string& error) {
  // A listing of 40 bytes a frame: 64 MiB is a day at 20 fps. Larger, or not a file
  // (a link to /dev/zero), is not a listing worth reading line by line.
  constexpr std::uintmax_t kMaxListingBytes = 64u * 1024u * 1024u;
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) {
    error = file.string() + ": not a regular file";
    return false;
  }
  if (const std::uintmax_t bytes = fs::file_size(file, ec); ec || bytes > kMaxListingBytes) {
    error = file.string() + ": " +
            (ec ? ec.message() : "larger than " + std::to_string(kMaxListingBytes) + " bytes");
    return false;
  }
  std::ifstream in(file);
  if (!in) {
    error = file.string() + ": cannot read";
    return false;
  }
  std::string line;
  int line_no = 0;
  bool header = false;
  bool with_utc = false;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = trim(line);
    if (t.empty()) continue;
    if (!header) {
      std::string compact;
      for (char c : t)
        if (!std::isspace(static_cast<unsigned char>(c))) compact += c;
      if (compact != "frame,t_s" && compact != "frame,t_s,utc_s") {
        error = file.string() + ":" + std::to_string(line_no) +
                ": expected the header 'frame,t_s' or 'frame,t_s,utc_s', got '" + t + "'";
        return false;
      }
      with_utc = compact == "frame,t_s,utc_s";
      header = true;
      continue;
    }
    std::string name, value;
    if (!splitNameCell(t, name, value)) {
      error = file.string() + ":" + std::to_string(line_no) +
              ": expected 'file,t_s' (a name with a comma in double quotes, \"\" for a quote), "
              "got '" +
              t + "'";
      return false;
    }
    ListedTime listed;
    const std::size_t second = value.find(',');
    const std::string utc_value = second == std::string::npos ? "" : trim(value.substr(second + 1));
    if (second != std::string::npos) value = trim(value.substr(0, second));
    double ts = 0.0;
    if (name.empty() || !parseTime(value, ts) || (second != std::string::npos && !with_utc)) {
      error = file.string() + ":" + std::to_string(line_no) + ": bad row '" + t +
              "' (expected a file name and a time in seconds)";
      return false;
    }
    listed.has_utc = !utc_value.empty();
    if (listed.has_utc && (!parseTime(utc_value, listed.utc_s) || listed.utc_s < 0.0)) {
      error = file.string() + ":" + std::to_string(line_no) + ": bad utc_s '" + utc_value +
              "' (expected Unix seconds, or an empty cell)";
      return false;
    }
    listed.t_s = ts;
    if (!(ts >= 0.0 && ts <= kMaxReplayTimeS)) {
      char range[200];
      std::snprintf(range, sizeof(range),
                    ": time %.17g is outside 0..%.0f s (seconds, not micro- or nanoseconds)", ts,
                    kMaxReplayTimeS);
      error = file.string() + ":" + std::to_string(line_no) + range;
      return false;
    }
    if (times.count(name) != 0) {
      error = file.string() + ":" + std::to_string(line_no) + ": '" + name + "' is listed twice";
      return false;
    }
    times[name] = listed;
    order.push_back(name);
  }
  if (!header) {
    error = file.string() + ": empty (expected the header 'frame,t_s')";
    return false;
  }
  return true;
}

}  // namespace

bool isReplayImageName(const std::string& name) {
  const std::size_t dot = name.rfind('.');
  if (dot == std::string::npos) return false;
  std::string ext = name.substr(dot + 1);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == "pgm" || ext == "ppm" || ext == "pnm" || ext == "png" || ext == "jpg" ||
         ext == "jpeg";
}

std::unique_ptr<ReplayCamera> ReplayCamera::open(const ReplayCameraOptions& options,
                                                 std::string& error) {
  const fs::path dir(options.directory);
  std::error_code ec;
  if (options.directory.empty()) {
    error = "replay: no folder given";
    return nullptr;
  }
  if (!fs::exists(dir, ec)) {
    error = "replay: folder '" + options.directory + "' does not exist";
    return nullptr;
  }
  if (!fs::is_directory(dir, ec)) {
    error = "replay: '" + options.directory + "' is not a folder";
    return nullptr;
  }
  if (!(options.fps > 0.0) || !std::isfinite(options.fps)) {
    error = "replay: fps must be > 0";
    return nullptr;
  }

  std::unique_ptr<ReplayCamera> cam(new ReplayCamera());
  cam->fps_ = options.fps;
  cam->log_ = options.log;

  std::map<std::string, ListedTime> times;
  std::vector<std::string> csv_order;
  const fs::path ts_file = dir / kTimestampsFile;
  if (fs::exists(ts_file, ec)) {
    if (!parseTimestamps(ts_file, times, csv_order, error)) return nullptr;
    cam->has_timestamps_ = true;
  }

  // The folder's images, and (with timestamps.csv) the names it lists: the union, in
  // lexical order without timestamps.csv and in time order with it, so a listed-but-
  // missing file is skipped at its place in the sequence.
  std::map<std::string, Item> items;
  std::size_t max_file = 0;
  fs::directory_iterator it(dir, ec);
  if (ec) {
    error = "replay: cannot list '" + options.directory + "': " + ec.message();
    return nullptr;
  }
  for (const fs::directory_entry& e : it) {
    const std::string name = e.path().filename().string();
    if (!isReplayImageName(name) || !e.is_regular_file(ec)) continue;
    Item item;
    item.name = name;
    item.path = e.path().string();
    const auto size = e.file_size(ec);
    if (!ec && size > maxImageFileBytes(options.max_pixels)) {
      item.too_large = true;  // skipped in acquire(); not a reason to size the file buffer
    } else if (!ec) {
      max_file = std::max<std::size_t>(max_file, static_cast<std::size_t>(size));
    }
    items[name] = item;
  }
  for (const std::string& name : csv_order) {
    auto found = items.find(name);
    if (found == items.end()) {
      Item item;
      item.name = name;
      item.path = (dir / name).string();
      item.listed_only = true;
      found = items.emplace(name, item).first;
    }
    found->second.t_s = times[name].t_s;
    found->second.utc_s = times[name].utc_s;
    found->second.has_utc = times[name].has_utc;
    found->second.has_time = true;
  }
  for (auto& [name, item] : items) cam->items_.push_back(item);
  // With timestamps.csv the frames play in the order of their times (names break ties
  // and place the unlisted ones, which are skipped, after them).
  if (cam->has_timestamps_)
    std::stable_sort(cam->items_.begin(), cam->items_.end(), [](const Item& a, const Item& b) {
      if (a.has_time != b.has_time) return a.has_time;
      return a.has_time && a.t_s < b.t_s;
    });
  if (cam->items_.empty()) {
    error = "replay: folder '" + options.directory +
            "' holds no images (.pgm .ppm .png .jpg, 8-bit grey or colour)";
    return nullptr;
  }

  cam->decoder_ = std::make_unique<Decoder>();
  if (cam->decoder_->jpeg.handle() == nullptr) {
    error = "replay: cannot create the JPEG decoder";
    return nullptr;
  }
  cam->file_buffer_.resize(std::max<std::size_t>(max_file, 1));

  // The frame size: the configured one, else the first image whose header reads.
  cam->width_ = options.width;
  cam->height_ = options.height;
  if (cam->width_ <= 0 || cam->height_ <= 0) {
    char err[256];
    for (const Item& item : cam->items_) {
      if (item.listed_only || item.too_large || !cam->readFile(item)) continue;
      int w = 0, h = 0;
      if (readImageSize(cam->decoder_->jpeg, cam->file_buffer_.data(), cam->file_size_, w, h, err,
                        sizeof(err), options.max_pixels)) {
        cam->width_ = w;
        cam->height_ = h;
        break;
      }
    }
    if (cam->width_ <= 0 || cam->height_ <= 0) {
      error = "replay: no readable image in '" + options.directory + "'";
      return nullptr;
    }
  }
  if (static_cast<std::int64_t>(cam->width_) * cam->height_ > options.max_pixels) {
    error = "replay: a " + std::to_string(cam->width_) + "x" + std::to_string(cam->height_) +
            " frame is more than the " + std::to_string(options.max_pixels) +
            " pixels allowed ([camera] max_pixels)";
    return nullptr;
  }
  cam->max_pixels_ = options.max_pixels;
  const int pool = std::max(1, options.pool_size);
  cam->pool_.assign(static_cast<std::size_t>(pool),
                    std::vector<std::uint8_t>(static_cast<std::size_t>(cam->width_) *
                                              static_cast<std::size_t>(cam->height_)));
  cam->in_use_.assign(static_cast<std::size_t>(pool), false);
  return cam;
}

ReplayCamera::~ReplayCamera() = default;

hal::Status ReplayCamera::start() {
  started_ = true;
  return hal::Status::kOk;
}

void ReplayCamera::stop() {
  started_ = false;
}

bool ReplayCamera::readFile(const Item& item) {
  return readInto(item.path.c_str(), file_buffer_.data(), file_buffer_.size(), file_size_,
                  last_error_, sizeof(last_error_));
}

hal::Status ReplayCamera::skip(const Item& item, const char* what) {
  // what may point into last_error_: format through a local buffer.
  char reason[256];
  std::snprintf(reason, sizeof(reason), "%.255s", what);
  std::snprintf(last_error_, sizeof(last_error_), "%.200s: %.255s", item.name.c_str(), reason);
  ++stats_.errors;
  if (log_ != nullptr) std::fprintf(log_, "replay: skipped %s\n", last_error_);
  return hal::Status::kSkipped;
}

hal::Status ReplayCamera::acquire(hal::Frame& frame, int /*timeout_ms*/) {
  if (!started_) return hal::Status::kInvalidArgument;
  if (next_ >= items_.size()) return hal::Status::kEndOfStream;
  const std::size_t index = next_++;
  const Item& item = items_[index];

  if (item.listed_only) return skip(item, "listed in timestamps.csv but not in the folder");
  if (item.too_large) return skip(item, "file larger than an image of [camera] max_pixels");
  if (has_timestamps_ && !item.has_time) return skip(item, "no row in timestamps.csv");

  const double t_s = has_timestamps_ ? item.t_s : static_cast<double>(index) / fps_;
  const auto t_ns = static_cast<std::int64_t>(std::llround(t_s * 1e9));
  if (have_last_time_ && t_ns <= last_time_ns_) {
    char what[160];
    std::snprintf(what, sizeof(what), "timestamp %.9g s does not advance (previous frame %.9g s)",
                  t_s, static_cast<double>(last_time_ns_) * 1e-9);
    return skip(item, what);
  }

  int slot = -1;
  for (std::size_t i = 0; i < in_use_.size(); ++i) {
    if (!in_use_[i]) {
      slot = static_cast<int>(i);
      break;
    }
  }
  if (slot < 0) {
    --next_;  // nothing consumed: the caller must release a frame first
    return hal::Status::kWouldBlock;
  }

  if (!readFile(item)) return skip(item, last_error_);
  std::vector<std::uint8_t>& buf = pool_[static_cast<std::size_t>(slot)];
  int w = 0, h = 0;
  char err[256];
  if (!readImageSize(decoder_->jpeg, file_buffer_.data(), file_size_, w, h, err, sizeof(err),
                     max_pixels_))
    return skip(item, err);
  if (w != width_ || h != height_) {
    std::snprintf(err, sizeof(err), "size %dx%d, expected %dx%d", w, h, width_, height_);
    return skip(item, err);
  }
  if (!decodeGrey(decoder_->jpeg, file_buffer_.data(), file_size_, buf.data(), buf.size(), w, h,
                  err, sizeof(err)))
    return skip(item, err);

  in_use_[static_cast<std::size_t>(slot)] = true;
  last_time_ns_ = t_ns;
  have_last_time_ = true;
  frame.pixels = buf.data();
  frame.width = width_;
  frame.height = height_;
  frame.stride = width_;
  frame.format = hal::PixelFormat::kGrey8;
  frame.capture_time_ns = t_ns;
  frame.utc_ns = item.has_utc ? static_cast<std::int64_t>(std::llround(item.utc_s * 1e9)) : 0;
  frame.sequence = sequence_++;
  frame.buffer_index = slot;
  frame.name = item.name.c_str();
  ++stats_.delivered;
  return hal::Status::kOk;
}

void ReplayCamera::release(const hal::Frame& frame) {
  if (frame.buffer_index >= 0 && static_cast<std::size_t>(frame.buffer_index) < in_use_.size())
    in_use_[static_cast<std::size_t>(frame.buffer_index)] = false;
}

bool probeImage(const std::string& path, ImageInfo& info, std::string& error,
                std::int64_t max_pixels) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec) {
    error = path + ": " + ec.message();
    return false;
  }
  if (size > maxImageFileBytes(max_pixels)) {
    error = path + ": file larger than an image of " + std::to_string(max_pixels) + " pixels";
    return false;
  }
  std::vector<std::uint8_t> data(static_cast<std::size_t>(size));
  std::size_t got = 0;
  char err[256];
  if (!readInto(path.c_str(), data.data(), data.size(), got, err, sizeof(err))) {
    error = path + ": " + err;
    return false;
  }
  JpegDecoder jpeg;
  if (!readImageSize(jpeg, data.data(), got, info.width, info.height, err, sizeof(err),
                     max_pixels)) {
    error = path + ": " + err;
    return false;
  }
  return true;
}

bool loadGreyImage(const std::string& path, std::vector<std::uint8_t>& pixels, int& width,
                   int& height, std::string& error, std::int64_t max_pixels) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    error = path + ": " + (fs::exists(path, ec) ? "not a regular file" : "no such file");
    return false;
  }
  const auto size = fs::file_size(path, ec);
  if (ec) {
    error = path + ": " + ec.message();
    return false;
  }
  if (size > maxImageFileBytes(max_pixels)) {
    error = path + ": file larger than an image of " + std::to_string(max_pixels) + " pixels";
    return false;
  }
  std::vector<std::uint8_t> data(static_cast<std::size_t>(size));
  std::size_t got = 0;
  char err[256];
  if (!readInto(path.c_str(), data.data(), data.size(), got, err, sizeof(err))) {
    error = path + ": " + err;
    return false;
  }
  JpegDecoder jpeg;
  if (!readImageSize(jpeg, data.data(), got, width, height, err, sizeof(err), max_pixels)) {
    error = path + ": " + err;
    return false;
  }
  pixels.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), 0);
  if (!decodeGrey(jpeg, data.data(), got, pixels.data(), pixels.size(), width, height, err,
                  sizeof(err))) {
    error = path + ": " + err;
    return false;
  }
  return true;
}

}  // namespace tagtruth::platform
