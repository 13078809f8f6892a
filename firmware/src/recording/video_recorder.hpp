// Video of what the camera sees with the attitude burned into the corner (the paper's
// screenshot), as MJPEG in AVI. Runs on the live-view worker thread, never the loop.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "recording/avi_writer.hpp"
#include "recording/jpeg_codec.hpp"
#include "tagtruth/core/estimation/attitude_sample.hpp"

namespace tagtruth::firmware {

class VideoRecorder {
 public:
  [[nodiscard]] bool start(const std::string& path, int width, int height, double fps, int quality,
                           std::string& error);
  // Burns the attitude into a copy of the frame, encodes and appends it. Returns false
  // when the recording has stopped (disk full, ...): error() says why.
  bool addFrame(const std::uint8_t* pixels, int width, int height, int stride,
                const core::AttitudeSample& sample);
  // Finalises the file; returns the number of frames in it.
  std::uint32_t stop();

  [[nodiscard]] bool active() const { return avi_.isOpen(); }
  [[nodiscard]] std::uint32_t frames() const { return avi_.frames(); }
  [[nodiscard]] const std::string& error() const { return error_; }
  [[nodiscard]] const std::string& path() const { return avi_.path(); }

 private:
  AviWriter avi_;
  JpegEncoder encoder_;
  std::vector<std::uint8_t> scratch_, jpeg_;
  int width_ = 0, height_ = 0, quality_ = 80;
  std::string error_;
};

}  // namespace tagtruth::firmware
