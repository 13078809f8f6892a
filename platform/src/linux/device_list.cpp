#include "tagtruth/platform/linux/device_list.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace tagtruth::platform {

namespace {

std::string fromBytes(const std::uint8_t* bytes, std::size_t n) {
  std::size_t len = 0;
  while (len < n && bytes[len] != 0) ++len;
  return std::string(reinterpret_cast<const char*>(bytes), len);
}

std::string intervalText(const v4l2_fract& f) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.3f s (%.3f fps)",
                f.denominator ? static_cast<double>(f.numerator) / f.denominator : 0.0,
                f.numerator ? static_cast<double>(f.denominator) / f.numerator : 0.0);
  return buf;
}

void readIntervals(V4l2Io& io, int fd, std::uint32_t fourcc, V4l2FrameSizeInfo& size) {
  for (std::uint32_t i = 0; i < 64; ++i) {
    v4l2_frmivalenum fi{};
    fi.index = i;
    fi.pixel_format = fourcc;
    fi.width = static_cast<std::uint32_t>(size.width);
    fi.height = static_cast<std::uint32_t>(size.height);
    if (v4l2Ioctl(io, fd, VIDIOC_ENUM_FRAMEINTERVALS, &fi) == -1) break;
    if (fi.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
      if (fi.discrete.numerator != 0)
        size.fps.push_back(static_cast<double>(fi.discrete.denominator) / fi.discrete.numerator);
    } else {
      size.interval_range =
          (fi.type == V4L2_FRMIVAL_TYPE_CONTINUOUS ? "continuous " : "stepwise ") +
          intervalText(fi.stepwise.min) + " - " + intervalText(fi.stepwise.max);
      break;
    }
  }
}

}  // namespace

std::vector<std::string> listVideoDevices(const char* dir) {
  std::vector<std::pair<long, std::string>> found;
  if (DIR* d = opendir(dir)) {
    while (dirent* e = readdir(d)) {
      const char* name = e->d_name;
      if (std::strncmp(name, "video", 5) != 0) continue;
      char* end = nullptr;
      const long n = std::strtol(name + 5, &end, 10);
      if (end == name + 5 || *end != '\0') continue;
      found.emplace_back(n, std::string(dir) + "/" + name);
    }
    closedir(d);
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (auto& f : found) out.push_back(std::move(f.second));
  return out;
}

std::string v4l2ControlKey(const std::string& name) {
  std::string key;
  bool pending = false;
  for (const char c : name) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      if (pending && !key.empty()) key += '_';
      pending = false;
      key += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else {
      pending = true;
    }
  }
  return key;
}

V4l2DeviceInfo describeV4l2Device(V4l2Io& io, const std::string& path) {
  V4l2DeviceInfo info;
  info.path = path;
  const int fd = io.open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    info.error = std::string("cannot open: ") + std::strerror(errno);
    return info;
  }
  v4l2_capability cap{};
  if (v4l2Ioctl(io, fd, VIDIOC_QUERYCAP, &cap) == -1) {
    info.error = std::string("not a V4L2 device (VIDIOC_QUERYCAP: ") + std::strerror(errno) + ")";
    io.close(fd);
    return info;
  }
  info.driver = fromBytes(cap.driver, sizeof(cap.driver));
  info.card = fromBytes(cap.card, sizeof(cap.card));
  info.bus = fromBytes(cap.bus_info, sizeof(cap.bus_info));
  const std::uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  info.capture = (caps & V4L2_CAP_VIDEO_CAPTURE) != 0;

  if (info.capture) {
    for (std::uint32_t i = 0; i < 64; ++i) {
      v4l2_fmtdesc d{};
      d.index = i;
      d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (v4l2Ioctl(io, fd, VIDIOC_ENUM_FMT, &d) == -1) break;
      V4l2FormatInfo f;
      f.fourcc = d.pixelformat;
      f.description = fromBytes(d.description, sizeof(d.description));
      f.compressed = (d.flags & V4L2_FMT_FLAG_COMPRESSED) != 0;
      for (std::uint32_t k = 0; k < 256; ++k) {
        v4l2_frmsizeenum fs{};
        fs.index = k;
        fs.pixel_format = d.pixelformat;
        if (v4l2Ioctl(io, fd, VIDIOC_ENUM_FRAMESIZES, &fs) == -1) break;
        V4l2FrameSizeInfo s;
        if (fs.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
          s.width = static_cast<int>(fs.discrete.width);
          s.height = static_cast<int>(fs.discrete.height);
        } else {
          s.discrete = false;
          s.width = static_cast<int>(fs.stepwise.min_width);
          s.height = static_cast<int>(fs.stepwise.min_height);
          s.max_width = static_cast<int>(fs.stepwise.max_width);
          s.max_height = static_cast<int>(fs.stepwise.max_height);
          s.step_width = static_cast<int>(fs.stepwise.step_width);
          s.step_height = static_cast<int>(fs.stepwise.step_height);
        }
        readIntervals(io, fd, d.pixelformat, s);
        f.sizes.push_back(std::move(s));
        if (fs.type != V4L2_FRMSIZE_TYPE_DISCRETE) break;
      }
      info.formats.push_back(std::move(f));
    }
  }

  // Controls, in the driver's order (V4L2_CTRL_FLAG_NEXT_CTRL walks them all).
  std::uint32_t next = V4L2_CTRL_FLAG_NEXT_CTRL;
  for (int guard = 0; guard < 512; ++guard) {
    v4l2_queryctrl q{};
    q.id = next;
    if (v4l2Ioctl(io, fd, VIDIOC_QUERYCTRL, &q) == -1) break;
    next = q.id | V4L2_CTRL_FLAG_NEXT_CTRL;
    if ((q.flags & V4L2_CTRL_FLAG_DISABLED) != 0 || q.type == V4L2_CTRL_TYPE_CTRL_CLASS) continue;
    V4l2ControlInfo c;
    c.id = q.id;
    c.name = fromBytes(q.name, sizeof(q.name));
    c.key = v4l2ControlKey(c.name);
    c.type = q.type;
    c.minimum = q.minimum;
    c.maximum = q.maximum;
    c.step = q.step;
    c.default_value = q.default_value;
    c.inactive = (q.flags & V4L2_CTRL_FLAG_INACTIVE) != 0;
    v4l2_control v{};
    v.id = q.id;
    if (v4l2Ioctl(io, fd, VIDIOC_G_CTRL, &v) == 0) {
      c.value = v.value;
      c.has_value = true;
    }
    if (q.type == V4L2_CTRL_TYPE_MENU) {
      for (int m = q.minimum; m <= q.maximum && m - q.minimum < 64; ++m) {
        v4l2_querymenu qm{};
        qm.id = q.id;
        qm.index = static_cast<std::uint32_t>(m);
        if (v4l2Ioctl(io, fd, VIDIOC_QUERYMENU, &qm) == 0)
          c.menu.emplace_back(m, fromBytes(qm.name, sizeof(qm.name)));
      }
    }
    info.controls.push_back(std::move(c));
  }
  io.close(fd);
  return info;
}

void printV4l2Device(const V4l2DeviceInfo& info, std::FILE* out) {
  if (!info.error.empty()) {
    std::fprintf(out, "%s: %s\n", info.path.c_str(), info.error.c_str());
    return;
  }
  std::fprintf(
      out, "%s: %s (driver %s, bus %s)%s\n", info.path.c_str(), info.card.c_str(),
      info.driver.c_str(), info.bus.c_str(),
      info.capture ? "" : " - not a video capture node (metadata?); not usable as a camera");
  if (info.capture) {
    std::fprintf(out, "  source = \"v4l2:%s\"\n", info.path.c_str());
    std::fprintf(out, "  formats:\n");
    for (std::size_t i = 0; i < info.formats.size(); ++i) {
      const V4l2FormatInfo& f = info.formats[i];
      char name[5];
      fourccToString(f.fourcc, name);
      std::fprintf(out, "    [%zu]: '%s' (%s%s)\n", i, name, f.description.c_str(),
                   f.compressed ? ", compressed" : "");
      for (const V4l2FrameSizeInfo& s : f.sizes) {
        if (s.discrete)
          std::fprintf(out, "        Size: Discrete %dx%d\n", s.width, s.height);
        else
          std::fprintf(out, "        Size: Stepwise %dx%d - %dx%d with step %d/%d\n", s.width,
                       s.height, s.max_width, s.max_height, s.step_width, s.step_height);
        for (const double fps : s.fps)
          std::fprintf(out, "            Interval: Discrete %.3fs (%.3f fps)\n", 1.0 / fps, fps);
        if (!s.interval_range.empty())
          std::fprintf(out, "            Interval: %s\n", s.interval_range.c_str());
      }
    }
  }
  std::fprintf(out, "  controls:\n");
  if (info.controls.empty()) std::fprintf(out, "    (none)\n");
  for (const V4l2ControlInfo& c : info.controls) {
    const char* type = c.type == V4L2_CTRL_TYPE_BOOLEAN   ? "bool"
                       : c.type == V4L2_CTRL_TYPE_MENU    ? "menu"
                       : c.type == V4L2_CTRL_TYPE_INTEGER ? "int"
                                                          : "other";
    std::fprintf(out, "    %26s 0x%08x (%s)", c.key.c_str(), c.id, type);
    if (c.type == V4L2_CTRL_TYPE_BOOLEAN)
      std::fprintf(out, " : default=%d", c.default_value);
    else
      std::fprintf(out, " : min=%d max=%d step=%d default=%d", c.minimum, c.maximum, c.step,
                   c.default_value);
    if (c.has_value) std::fprintf(out, " value=%d", c.value);
    if (c.inactive) std::fprintf(out, " flags=inactive");
    std::fputc('\n', out);
    for (const auto& m : c.menu) std::fprintf(out, "%34d: %s\n", m.first, m.second.c_str());
  }
}

}  // namespace tagtruth::platform
