#include "tagtruth/platform/replay/image_decode.hpp"

#include <png.h>
#include <turbojpeg.h>

#include <cstdio>
#include <cstring>

namespace tagtruth::platform {

namespace {

// Netpbm header: magic, width, height, maxval, separated by whitespace and comments,
// then exactly one whitespace byte before the raster.
struct PnmHeader {
  int channels = 0;
  int width = 0;
  int height = 0;
  int maxval = 0;
  std::size_t data_offset = 0;
};

bool pnmReadInt(const std::uint8_t* d, std::size_t n, std::size_t& pos, int& value) {
  for (;;) {
    while (pos < n && (d[pos] == ' ' || d[pos] == '\t' || d[pos] == '\r' || d[pos] == '\n')) ++pos;
    if (pos < n && d[pos] == '#') {
      while (pos < n && d[pos] != '\n') ++pos;
      continue;
    }
    break;
  }
  if (pos >= n || d[pos] < '0' || d[pos] > '9') return false;
  long v = 0;
  while (pos < n && d[pos] >= '0' && d[pos] <= '9') {
    v = v * 10 + (d[pos] - '0');
    if (v > 1000000) return false;
    ++pos;
  }
  value = static_cast<int>(v);
  return true;
}

bool parsePnm(const std::uint8_t* d, std::size_t n, PnmHeader& h, char* err, std::size_t es) {
  if (n < 2 || d[0] != 'P' || (d[1] != '5' && d[1] != '6')) {
    std::snprintf(err, es, "not a binary PGM/PPM (P5/P6) image");
    return false;
  }
  h.channels = d[1] == '5' ? 1 : 3;
  std::size_t pos = 2;
  if (!pnmReadInt(d, n, pos, h.width) || !pnmReadInt(d, n, pos, h.height) ||
      !pnmReadInt(d, n, pos, h.maxval) || pos >= n) {
    std::snprintf(err, es, "malformed PGM/PPM header");
    return false;
  }
  if (h.width <= 0 || h.height <= 0) {
    std::snprintf(err, es, "PGM/PPM header gives a zero size");
    return false;
  }
  if (h.maxval <= 0 || h.maxval > 255) {
    std::snprintf(err, es, "PGM/PPM maxval %d: only 8-bit images are supported", h.maxval);
    return false;
  }
  h.data_offset = pos + 1;  // the single whitespace byte after maxval
  return true;
}

bool pngSize(const std::uint8_t* d, std::size_t n, int& w, int& h, char* err, std::size_t es) {
  // Signature (8), IHDR length (4), "IHDR" (4), width (4), height (4).
  if (n < 24 || std::memcmp(d + 12, "IHDR", 4) != 0) {
    std::snprintf(err, es, "truncated PNG header");
    return false;
  }
  auto be32 = [](const std::uint8_t* p) {
    return (static_cast<std::uint32_t>(p[0]) << 24) | (static_cast<std::uint32_t>(p[1]) << 16) |
           (static_cast<std::uint32_t>(p[2]) << 8) | static_cast<std::uint32_t>(p[3]);
  };
  const std::uint32_t pw = be32(d + 16), ph = be32(d + 20);
  if (pw == 0 || ph == 0 || pw > 100000 || ph > 100000) {
    std::snprintf(err, es, "PNG header gives an invalid size %ux%u", pw, ph);
    return false;
  }
  w = static_cast<int>(pw);
  h = static_cast<int>(ph);
  return true;
}

}  // namespace

ImageKind sniffImageKind(const std::uint8_t* data, std::size_t size) {
  static constexpr std::uint8_t kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size >= 8 && std::memcmp(data, kPngMagic, 8) == 0) return ImageKind::kPng;
  if (size >= 3 && data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff) return ImageKind::kJpeg;
  if (size >= 2 && data[0] == 'P' && data[1] >= '1' && data[1] <= '7') return ImageKind::kPnm;
  return ImageKind::kUnknown;
}

JpegDecoder::JpegDecoder() : handle_(tjInitDecompress()) {}
JpegDecoder::~JpegDecoder() {
  if (handle_ != nullptr) tjDestroy(handle_);
}

namespace {

bool headerSize(JpegDecoder& jpeg, const std::uint8_t* data, std::size_t size, int& width,
                int& height, char* err, std::size_t err_size) {
  switch (sniffImageKind(data, size)) {
    case ImageKind::kPnm: {
      PnmHeader h;
      if (!parsePnm(data, size, h, err, err_size)) return false;
      width = h.width;
      height = h.height;
      return true;
    }
    case ImageKind::kPng:
      return pngSize(data, size, width, height, err, err_size);
    case ImageKind::kJpeg: {
      int subsamp = 0, colorspace = 0;
      if (jpeg.handle() == nullptr ||
          tjDecompressHeader3(jpeg.handle(), data, static_cast<unsigned long>(size), &width,
                              &height, &subsamp, &colorspace) != 0) {
        std::snprintf(err, err_size, "unreadable JPEG header (%s)",
                      jpeg.handle() ? tjGetErrorStr2(jpeg.handle()) : "no decoder");
        return false;
      }
      return true;
    }
    case ImageKind::kUnknown:
      break;
  }
  std::snprintf(err, err_size, size == 0 ? "empty file" : "not a PGM/PPM, PNG or JPEG image");
  return false;
}

}  // namespace

bool readImageSize(JpegDecoder& jpeg, const std::uint8_t* data, std::size_t size, int& width,
                   int& height, char* err, std::size_t err_size, std::int64_t max_pixels) {
  if (!headerSize(jpeg, data, size, width, height, err, err_size)) return false;
  if (width <= 0 || height <= 0 ||
      static_cast<std::int64_t>(width) * static_cast<std::int64_t>(height) > max_pixels) {
    std::snprintf(err, err_size,
                  "header gives %dx%d pixels, more than the %lld allowed ([camera] max_pixels)",
                  width, height, static_cast<long long>(max_pixels));
    return false;
  }
  return true;
}

bool decodeGrey(JpegDecoder& jpeg, const std::uint8_t* data, std::size_t size, std::uint8_t* out,
                std::size_t capacity, int& width, int& height, char* err, std::size_t err_size) {
  if (!readImageSize(jpeg, data, size, width, height, err, err_size)) return false;
  const std::size_t pixels = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  if (pixels > capacity) {
    std::snprintf(err, err_size, "image %dx%d is larger than the frame buffers", width, height);
    return false;
  }
  switch (sniffImageKind(data, size)) {
    case ImageKind::kPnm: {
      PnmHeader h;
      if (!parsePnm(data, size, h, err, err_size)) return false;
      const std::size_t need = pixels * static_cast<std::size_t>(h.channels);
      if (size < h.data_offset || size - h.data_offset < need) {
        std::snprintf(err, err_size, "truncated PGM/PPM raster (%zu of %zu bytes)",
                      size < h.data_offset ? 0 : size - h.data_offset, need);
        return false;
      }
      const std::uint8_t* src = data + h.data_offset;
      // maxval < 255 is rescaled so that the detector's thresholds see the full range.
      const int maxval = h.maxval;
      if (h.channels == 1) {
        if (maxval == 255) {
          std::memcpy(out, src, pixels);
        } else {
          for (std::size_t i = 0; i < pixels; ++i)
            out[i] = static_cast<std::uint8_t>((src[i] * 255 + maxval / 2) / maxval);
        }
      } else {
        // BT.601 luma in fixed point (weights * 2^16 sum to 65536).
        for (std::size_t i = 0; i < pixels; ++i) {
          const std::uint32_t y =
              19595u * src[3 * i] + 38470u * src[3 * i + 1] + 7471u * src[3 * i + 2] + 32768u;
          std::uint32_t v = y >> 16;
          if (maxval != 255)
            v = (v * 255u + static_cast<std::uint32_t>(maxval) / 2u) /
                static_cast<std::uint32_t>(maxval);
          out[i] = static_cast<std::uint8_t>(v > 255u ? 255u : v);
        }
      }
      return true;
    }
    case ImageKind::kPng: {
      png_image image;
      std::memset(&image, 0, sizeof(image));
      image.version = PNG_IMAGE_VERSION;
      if (png_image_begin_read_from_memory(&image, data, size) == 0) {
        std::snprintf(err, err_size, "unreadable PNG (%s)", image.message);
        png_image_free(&image);
        return false;
      }
      image.format = PNG_FORMAT_GRAY;
      if (static_cast<int>(image.width) != width || static_cast<int>(image.height) != height) {
        png_image_free(&image);
        std::snprintf(err, err_size, "inconsistent PNG header");
        return false;
      }
      if (png_image_finish_read(&image, nullptr, out, static_cast<png_int_32>(width), nullptr) ==
          0) {
        std::snprintf(err, err_size, "corrupt PNG (%s)", image.message);
        png_image_free(&image);
        return false;
      }
      png_image_free(&image);
      return true;
    }
    case ImageKind::kJpeg: {
      if (tjDecompress2(jpeg.handle(), data, static_cast<unsigned long>(size), out, width, width,
                        height, TJPF_GRAY, TJFLAG_ACCURATEDCT) != 0) {
        // Warnings too (a truncated file decodes with its missing part grey): a frame
        // with invented pixels would give a wrong pose, so it is skipped.
        std::snprintf(err, err_size, "corrupt JPEG (%s)", tjGetErrorStr2(jpeg.handle()));
        return false;
      }
      return true;
    }
    case ImageKind::kUnknown:
      break;
  }
  std::snprintf(err, err_size, "not a PGM/PPM, PNG or JPEG image");
  return false;
}

}  // namespace tagtruth::platform
