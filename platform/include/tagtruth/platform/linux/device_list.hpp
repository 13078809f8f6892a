// What a V4L2 device offers, as `v4l2-ctl --list-formats-ext --list-ctrls-menus` shows it:
// pixel formats with their frame sizes and intervals, and the controls with ranges,
// current values and menu items. Read through the V4l2Io seam, so `tagtruth cameras` is
// tested against the simulated driver.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "tagtruth/platform/linux/v4l2_io.hpp"

namespace tagtruth::platform {

struct V4l2FrameSizeInfo {
  bool discrete = true;
  int width = 0;  // discrete size, or the minimum of a stepwise/continuous range
  int height = 0;
  int max_width = 0;
  int max_height = 0;
  int step_width = 0;
  int step_height = 0;
  std::vector<double> fps;     // discrete intervals of this size as frames per second
  std::string interval_range;  // stepwise/continuous intervals, as text
};

struct V4l2FormatInfo {
  std::uint32_t fourcc = 0;
  std::string description;
  bool compressed = false;
  std::vector<V4l2FrameSizeInfo> sizes;
};

struct V4l2ControlInfo {
  std::uint32_t id = 0;
  std::string name;  // the driver's name, "Focus, Automatic Continuous"
  std::string key;   // v4l2-ctl's name, "focus_automatic_continuous"
  std::uint32_t type = 0;
  int minimum = 0;
  int maximum = 0;
  int step = 0;
  int default_value = 0;
  int value = 0;
  bool has_value = false;
  bool inactive = false;
  std::vector<std::pair<int, std::string>> menu;
};

struct V4l2DeviceInfo {
  std::string path;
  std::string error;  // non-empty: could not be opened or queried
  std::string driver;
  std::string card;
  std::string bus;
  bool capture = false;  // a video capture node (UVC cameras also have metadata nodes)
  std::vector<V4l2FormatInfo> formats;
  std::vector<V4l2ControlInfo> controls;
};

// The video* entries of `dir`, as full paths in numeric order (video2 before video10).
[[nodiscard]] std::vector<std::string> listVideoDevices(const char* dir = "/dev");

// v4l2-ctl's control key: lower case, runs of other characters replaced by one '_'.
[[nodiscard]] std::string v4l2ControlKey(const std::string& name);

[[nodiscard]] V4l2DeviceInfo describeV4l2Device(V4l2Io& io, const std::string& path);

void printV4l2Device(const V4l2DeviceInfo& info, std::FILE* out);

}  // namespace tagtruth::platform
