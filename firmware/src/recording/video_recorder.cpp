#include "recording/video_recorder.hpp"

#include <cstring>

#include "recording/overlay.hpp"

namespace tagtruth::firmware {

bool VideoRecorder::start(const std::string& path, int width, int height, double fps, int quality,
                          std::string& error) {
  stop();
  error_.clear();
  if (!avi_.open(path, width, height, fps)) {
    error = error_ = avi_.error();
    return false;
  }
  width_ = width;
  height_ = height;
  quality_ = quality;
  scratch_.resize(static_cast<std::size_t>(width) * height);
  return true;
}

bool VideoRecorder::addFrame(const std::uint8_t* pixels, int width, int height, int stride,
                             const core::AttitudeSample& sample) {
  if (!avi_.isOpen()) return false;
  if (width != width_ || height != height_) {
    error_ = "video: the frame size changed from " + std::to_string(width_) + "x" +
             std::to_string(height_) + " to " + std::to_string(width) + "x" +
             std::to_string(height) + "; recording stopped";
    avi_.close();
    return false;
  }
  for (int y = 0; y < height; ++y)
    std::memcpy(scratch_.data() + static_cast<long>(y) * width,
                pixels + static_cast<long>(y) * stride, static_cast<std::size_t>(width));
  drawAttitudeBox({scratch_.data(), width, height, width}, sample);
  if (!encoder_.encodeGrey(scratch_.data(), width, height, width, quality_, jpeg_)) {
    error_ = "video: " + encoder_.lastError();
    avi_.close();
    return false;
  }
  if (!avi_.writeFrame(jpeg_.data(), jpeg_.size())) {
    error_ = avi_.error();
    return false;
  }
  return true;
}

std::uint32_t VideoRecorder::stop() {
  const std::uint32_t n = avi_.frames();
  if (avi_.isOpen() && !avi_.close()) error_ = avi_.error();
  return n;
}

}  // namespace tagtruth::firmware
