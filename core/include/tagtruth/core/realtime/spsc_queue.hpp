// Fixed-capacity lock-free single-producer/single-consumer ring (in the spirit of ETL's
// queue_spsc_atomic): one thread pushes, one other thread pops, no locks, no heap.
//
// The producer owns write_, the consumer owns read_. Each publishes its index with a
// release store and reads the other's with an acquire load, so an element written before
// the producer's store of write_ is visible to the consumer that loads it (and a slot the
// consumer has finished with is visible as free to the producer). One slot is kept empty
// to tell full from empty without a shared counter.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <type_traits>

namespace tagtruth::core {

template <typename T, std::size_t Capacity>
class SpscQueue {
  static_assert(Capacity >= 1, "SpscQueue needs room for at least one element");
  static_assert(std::is_trivially_copyable_v<T> || std::is_nothrow_move_assignable_v<T>,
                "elements are moved in and out of the ring without exceptions");

 public:
  static constexpr std::size_t kCapacity = Capacity;

  // Producer side. False when full (the element is not taken).
  [[nodiscard]] bool push(const T& value) noexcept {
    const std::size_t w = write_.load(std::memory_order_relaxed);
    const std::size_t next = advance(w);
    if (next == read_.load(std::memory_order_acquire)) return false;
    slots_[w] = value;
    write_.store(next, std::memory_order_release);
    return true;
  }

  // Consumer side. False when empty.
  [[nodiscard]] bool pop(T& out) noexcept {
    const std::size_t r = read_.load(std::memory_order_relaxed);
    if (r == write_.load(std::memory_order_acquire)) return false;
    out = std::move(slots_[r]);
    read_.store(advance(r), std::memory_order_release);
    return true;
  }

  // Either side: a snapshot, exact only when the other side is idle.
  [[nodiscard]] bool empty() const noexcept {
    return read_.load(std::memory_order_acquire) == write_.load(std::memory_order_acquire);
  }
  [[nodiscard]] std::size_t size() const noexcept {
    const std::size_t w = write_.load(std::memory_order_acquire);
    const std::size_t r = read_.load(std::memory_order_acquire);
    return w >= r ? w - r : w + kSlots - r;
  }

 private:
  static constexpr std::size_t kSlots = Capacity + 1;
  static constexpr std::size_t advance(std::size_t i) noexcept {
    return i + 1 == kSlots ? 0 : i + 1;
  }

  // Separate cache lines: the two indices are written by different cores.
  static constexpr std::size_t kLine = 64;
  alignas(kLine) std::atomic<std::size_t> write_{0};
  alignas(kLine) std::atomic<std::size_t> read_{0};
  alignas(kLine) std::array<T, kSlots> slots_{};
};

}  // namespace tagtruth::core
