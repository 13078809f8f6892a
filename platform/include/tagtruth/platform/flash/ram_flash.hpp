// NOR-style flash in RAM, with fault injection for the power-loss tests: a power cut
// at the N-th program or erase operation, which then completes only part of its work
// (a torn page program: some bytes written, one byte with only some bits cleared; an
// erase that stopped half way: part of the sector 0xFF, part old). After the cut the
// device answers kDeviceLost until restorePower(), as a board would until it reboots.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tagtruth/hal/flash.hpp"

namespace tagtruth::platform::flash {

// What the interrupted operation managed to do before the power went.
struct PowerCut {
  std::uint64_t at_operation = 0;  // index among program() and erase() calls, from 0
  // program: bytes [0, bytes_done) of the request are written; erase: bytes
  // [0, bytes_done) of the sector are 0xFF, the rest keeps its old contents.
  std::size_t bytes_done = 0;
  // program only: the next byte gets these bits of its new value applied (the bits
  // to clear that were cleared before the cut). 0 = that byte untouched.
  std::uint8_t partial_bits = 0;
};

class RamFlash final : public hal::FlashDevice {
 public:
  explicit RamFlash(hal::FlashGeometry geometry);

  [[nodiscard]] hal::FlashGeometry geometry() const override { return geometry_; }
  [[nodiscard]] hal::Status read(std::uint32_t addr, std::span<std::uint8_t> out) override;
  [[nodiscard]] hal::Status program(std::uint32_t addr,
                                    std::span<const std::uint8_t> data) override;
  [[nodiscard]] hal::Status erase(std::uint32_t sector) override;
  [[nodiscard]] const char* lastError() const override { return error_.c_str(); }

  // Arms a power cut; the operation counter keeps running from its current value.
  void armPowerCut(const PowerCut& cut);
  void disarm() { armed_ = false; }
  // The power comes back: operations work again (the cut operation stays half done).
  void restorePower() { powered_ = true; }
  [[nodiscard]] bool powered() const { return powered_; }
  // program() and erase() calls so far (counted whether or not they succeeded).
  [[nodiscard]] std::uint64_t operationCount() const { return operations_; }

  // Direct access for tests (bit flips, snapshots).
  [[nodiscard]] std::vector<std::uint8_t>& bytes() { return cells_; }
  [[nodiscard]] const std::vector<std::uint8_t>& bytes() const { return cells_; }

 private:
  [[nodiscard]] bool beginOperation(bool& cut_now);

  hal::FlashGeometry geometry_;
  std::vector<std::uint8_t> cells_;
  std::uint64_t operations_ = 0;
  PowerCut cut_;
  bool armed_ = false;
  bool powered_ = true;
  std::string error_;
};

}  // namespace tagtruth::platform::flash
