// The native telemetry decoder (core/telemetry_packet.cpp, what `tagtruth listen` and a
// lab's receiver run on every datagram) and the serial link's COBS framing
// (core/cobs.cpp) on arbitrary bytes. A packet that decodes re-encodes to one that decodes.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <span>

#include "tagtruth/core/wire/cobs.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tagtruth::core;
  const std::span<const std::uint8_t> bytes(data, size);
  TelemetryPacket packet;
  if (decodeTelemetry(bytes, packet) == TelemetryDecodeStatus::kOk) {
    std::array<std::uint8_t, kTelemetryMaxPacketSize> again{};
    TelemetryPacket back;
    const std::size_t n = encodeTelemetry(packet, again);
    if (n != size || decodeTelemetry(std::span<const std::uint8_t>(again.data(), n), back) !=
                         TelemetryDecodeStatus::kOk)
      std::abort();
  }
  std::array<std::uint8_t, 512> frame{};
  const std::ptrdiff_t n = cobsDecode(bytes, frame);
  if (n > static_cast<std::ptrdiff_t>(frame.size())) std::abort();
  return 0;
}
