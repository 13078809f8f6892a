// Recording of raw frames in the replay format of DESIGN.md ("Recorded frames"): a
// folder of PGM images in lexical order, timestamps.csv with the header `frame,t_s,utc_s`,
// and config.toml, the configuration the run used, so the session can be replayed with
// `tagtruth replay DIR` and other filter settings.
//
// The loop calls offer() for every frame: it copies the pixels into a free slot of a
// fixed ring (allocated at construction) and returns; it never waits, and when the
// writer falls behind the frame is counted as dropped. A writer thread writes each image
// to a temporary name, renames it, then appends its line to timestamps.csv, so the
// listing never names a half-written image; on a write error (disk full, folder gone)
// the partial image is removed, timestamps.csv is cut back to its last complete line,
// and recording stops with a message.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <semaphore>
#include <string>
#include <thread>
#include <vector>

#include "tagtruth/hal/camera.hpp"

namespace tagtruth::firmware {

struct RawRecorderStatus {
  bool active = false;
  std::string directory;
  std::uint64_t written = 0;  // images complete and listed in timestamps.csv
  std::uint64_t dropped = 0;  // frames offered while the ring was full
  std::string error;          // why the last recording stopped early ("" if it did not)
};

class RawRecorder {
 public:
  // Frames up to max_width x max_height; `slots` frames of buffering.
  RawRecorder(int max_width, int max_height, int slots = 8);
  ~RawRecorder();
  RawRecorder(const RawRecorder&) = delete;
  RawRecorder& operator=(const RawRecorder&) = delete;

  // Starts recording into `directory` (created if missing; an existing recording there
  // is refused). `config_text` is written to config.toml.
  [[nodiscard]] bool start(const std::string& directory, const std::string& config_text,
                           std::string& error);
  // Writes the frames still queued, then stops. Returns the number of images written.
  std::uint64_t stop();

  // Loop thread: never blocks. Does nothing when not recording.
  // capture_utc_ns: the frame's Unix time (AttitudeSample::capture_utc_ns), 0 unknown.
  void offer(const hal::Frame& frame, std::int64_t capture_utc_ns = 0);

  [[nodiscard]] bool active() const { return active_.load(std::memory_order_acquire); }
  [[nodiscard]] RawRecorderStatus status() const;

 private:
  struct Slot {
    std::vector<std::uint8_t> pixels;
    int width = 0, height = 0;
    std::int64_t capture_time_ns = 0;
    std::int64_t capture_utc_ns = 0;
  };
  void writerLoop();
  bool writeOne(const Slot& slot);
  void fail(const std::string& message);

  const int max_width_, max_height_;
  std::vector<Slot> ring_;
  std::atomic<std::uint64_t> head_{0};  // next slot the loop fills
  std::atomic<std::uint64_t> tail_{0};  // next slot the writer takes
  std::counting_semaphore<1 << 20> pending_{0};
  std::atomic<bool> active_{false};
  std::atomic<bool> stopping_{false};
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<std::uint64_t> written_{0};
  std::thread writer_;

  mutable std::mutex status_mutex_;  // directory_, error_ (never taken by offer())
  std::string directory_, error_;
  int timestamps_fd_ = -1;
  std::uint64_t timestamps_size_ = 0;
  std::uint64_t next_index_ = 0;
};

}  // namespace tagtruth::firmware
