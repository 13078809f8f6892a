// Decoding of recorded frames into 8-bit luma (PGM/PPM, PNG, JPEG), from memory.
//
// Colour is converted to luma: PPM with BT.601 weights (0.299, 0.587, 0.114); PNG by
// libpng's simplified API (PNG_FORMAT_GRAY); JPEG by taking the decoded Y plane
// (libturbojpeg TJPF_GRAY, accurate DCT), as the AprilTag library's own pjpeg does.
// Errors are written into a caller's char buffer so the replay loop's error path does
// not allocate either.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tagtruth::platform {

enum class ImageKind { kUnknown, kPnm, kPng, kJpeg };

// From the first bytes (magic numbers), not the file name.
[[nodiscard]] ImageKind sniffImageKind(const std::uint8_t* data, std::size_t size);

// A libturbojpeg decompressor handle, created once and reused for every image.
class JpegDecoder {
 public:
  JpegDecoder();
  ~JpegDecoder();
  JpegDecoder(const JpegDecoder&) = delete;
  JpegDecoder& operator=(const JpegDecoder&) = delete;
  [[nodiscard]] void* handle() const { return handle_; }

 private:
  void* handle_ = nullptr;
};

// The largest image accepted unless configured otherwise ([camera] max_pixels): an 8K
// frame is 33 Mpx. A header is checked against it before any buffer is sized from it, so
// a 100000x100000 claim is a message, not a 10 GB allocation.
inline constexpr std::int64_t kDefaultMaxImagePixels = 40'000'000;

// The largest file worth reading for an image of max_pixels: colour PPM (3 bytes a
// pixel) plus room for a header; compressed formats are smaller.
[[nodiscard]] constexpr std::uint64_t maxImageFileBytes(std::int64_t max_pixels) {
  return 3u * static_cast<std::uint64_t>(max_pixels) + 1024u * 1024u;
}

// Reads the image size from the header. Returns false with a message in err, also when
// width x height exceeds max_pixels.
[[nodiscard]] bool readImageSize(JpegDecoder& jpeg, const std::uint8_t* data, std::size_t size,
                                 int& width, int& height, char* err, std::size_t err_size,
                                 std::int64_t max_pixels = kDefaultMaxImagePixels);

// Decodes into out (rows of `width` bytes, stride = width). capacity is out's size in
// bytes: an image that does not fit is an error. Returns false with a message in err.
[[nodiscard]] bool decodeGrey(JpegDecoder& jpeg, const std::uint8_t* data, std::size_t size,
                              std::uint8_t* out, std::size_t capacity, int& width, int& height,
                              char* err, std::size_t err_size);

}  // namespace tagtruth::platform
