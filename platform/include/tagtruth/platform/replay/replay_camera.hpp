// Replay camera: recorded frames from a folder (DESIGN.md "Interfaces users see").
//
// A folder of 8-bit grey or colour images (PGM/PPM, PNG or JPEG) in lexical order of
// file name, and optionally timestamps.csv with the header `frame,t_s` (file name,
// capture time in seconds). Without timestamps.csv, frame i is at i / fps.
//
// Bad items do not stop a replay: a missing or unreadable image, a wrong size, a
// timestamp that does not advance, or a timestamps.csv row naming a missing file is
// reported on the log stream with the file name, counted in CameraStats::errors, and
// acquire() returns Status::kSkipped for it. The run goes on with the next file.
//
// Memory: the folder is listed, and every buffer (a fixed pool of frame buffers, one
// file buffer as large as the largest file, the decoder handles) is allocated in open().
// acquire() reads with POSIX read() into those buffers. PGM/PPM decoding allocates
// nothing; libpng's simplified API and libturbojpeg allocate internally per image.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "tagtruth/hal/camera.hpp"
#include "tagtruth/platform/replay/image_decode.hpp"

namespace tagtruth::platform {

struct ReplayCameraOptions {
  std::string directory;
  double fps = 30.0;  // frame spacing when there is no timestamps.csv
  int width = 0;      // expected size; 0 = the size of the first readable image
  int height = 0;
  int pool_size = 2;  // frame buffers lent at once
  // Images over this many pixels (by their header) and files too large to hold one are
  // skipped before anything is sized from them.
  std::int64_t max_pixels = kDefaultMaxImagePixels;
  std::FILE* log = stderr;  // where skipped items are reported (nullptr: silent)
};

// Decoded image size and channel count, read from a file's header only.
struct ImageInfo {
  int width = 0;
  int height = 0;
};

class ReplayCamera final : public hal::Camera {
 public:
  // Lists the folder, reads timestamps.csv, sizes and allocates every buffer. Returns
  // nullptr with a one-line message when the folder is missing, has no images, or
  // timestamps.csv is malformed.
  [[nodiscard]] static std::unique_ptr<ReplayCamera> open(const ReplayCameraOptions& options,
                                                          std::string& error);
  ~ReplayCamera() override;
  ReplayCamera(const ReplayCamera&) = delete;
  ReplayCamera& operator=(const ReplayCamera&) = delete;

  [[nodiscard]] hal::Status start() override;
  void stop() override;
  [[nodiscard]] hal::Status acquire(hal::Frame& frame, int timeout_ms) override;
  void release(const hal::Frame& frame) override;
  [[nodiscard]] hal::CameraStats stats() const override { return stats_; }
  [[nodiscard]] const char* lastError() const override { return last_error_; }

  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] std::size_t itemCount() const { return items_.size(); }
  [[nodiscard]] bool hasTimestamps() const { return has_timestamps_; }

 private:
  struct Item {
    std::string name;  // file name inside the folder
    std::string path;  // full path
    double t_s = 0.0;
    double utc_s = 0.0;  // timestamps.csv's utc_s, when has_utc
    bool has_utc = false;
    bool has_time = false;     // timestamps.csv gave this file a time
    bool listed_only = false;  // named in timestamps.csv but not present in the folder
    bool too_large = false;    // larger than an image of max_pixels can be
  };
  struct Decoder;  // libturbojpeg handle, kept out of the header

  ReplayCamera() = default;
  hal::Status skip(const Item& item, const char* what);
  bool readFile(const Item& item);
  bool decode(const Item& item, std::uint8_t* out, int& w, int& h);

  std::vector<Item> items_;
  std::size_t next_ = 0;
  bool has_timestamps_ = false;
  double fps_ = 30.0;
  int width_ = 0;
  int height_ = 0;
  std::int64_t max_pixels_ = kDefaultMaxImagePixels;
  std::vector<std::uint8_t> file_buffer_;
  std::size_t file_size_ = 0;
  std::vector<std::vector<std::uint8_t>> pool_;
  std::vector<bool> in_use_;
  std::unique_ptr<Decoder> decoder_;
  std::uint64_t sequence_ = 0;
  std::int64_t last_time_ns_ = 0;
  bool have_last_time_ = false;
  bool started_ = false;
  std::FILE* log_ = stderr;
  hal::CameraStats stats_;
  char last_error_[512] = "";
};

// Reads only the header of a PGM/PPM, PNG or JPEG file to learn its size.
[[nodiscard]] bool probeImage(const std::string& path, ImageInfo& info, std::string& error,
                              std::int64_t max_pixels = kDefaultMaxImagePixels);

// True for the file extensions the replay camera reads (.pgm .ppm .pnm .png .jpg .jpeg,
// any case).
[[nodiscard]] bool isReplayImageName(const std::string& name);

// Decodes one image file to 8-bit luma in a new buffer (for `tagtruth detect` and tests;
// allocates). Colour is converted to luma.
[[nodiscard]] bool loadGreyImage(const std::string& path, std::vector<std::uint8_t>& pixels,
                                 int& width, int& height, std::string& error,
                                 std::int64_t max_pixels = kDefaultMaxImagePixels);

// timestamps.csv times, in seconds: a clock's seconds (the monotonic clock's, or Unix
// time up to the year 2096), within what nanoseconds in 64 bits hold. Microseconds or
// nanoseconds written as seconds fall outside and are refused with a message.
inline constexpr double kMaxReplayTimeS = 4.0e9;

}  // namespace tagtruth::platform
