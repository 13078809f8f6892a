// Heap allocation counter for the no-heap tests (STYLE.md "Fixed allocation").
//
// alloc_counter.cpp replaces the global operator new/delete (every variant) and the C
// allocation functions (malloc, calloc, realloc, aligned_alloc, posix_memalign, memalign,
// valloc, pvalloc), forwarding to glibc's __libc_* functions and counting every
// allocation call. It is linked only into tests/alloc/test_*.cpp binaries, which are
// built only without sanitizers (the address sanitizer replaces the same functions).
#pragma once

#include <cstdint>

namespace tagtruth::testing {

// Number of allocation calls (operator new of any form, malloc, calloc, realloc,
// aligned_alloc, posix_memalign, memalign, valloc, pvalloc) since program start,
// from every thread. Deallocations are not counted.
[[nodiscard]] std::uint64_t allocationCount();

// Allocation calls made on a thread while it was inside a library region (below), from
// every thread: the part of allocationCount() that belongs to a library we do not own.
[[nodiscard]] std::uint64_t libraryAllocationCount();
// Marks the calling thread as inside (enter) or outside (leave) a call into a library
// whose allocations are its own (the AprilTag library). Per thread, so library calls on
// worker threads do not hide allocations made meanwhile on another thread.
void enterLibraryRegion();
void leaveLibraryRegion();

// Counts allocation calls made between construction and allocations().
class AllocationScope {
 public:
  AllocationScope();
  [[nodiscard]] std::uint64_t allocations() const;

 private:
  std::uint64_t start_;
};

}  // namespace tagtruth::testing
