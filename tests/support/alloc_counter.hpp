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

// Telling our allocations from a library's when both run on several threads: a thread is
// "ours" once it called watchThisThread() or entered a library region (it calls into the
// library on our behalf: the loop thread, the tracking detector's workers). The library's
// own threads (AprilTag's worker pool) never do, so everything they allocate is the
// library's. ownAllocationCount() counts allocations on our threads outside library
// regions, from every thread.
void watchThisThread();
void enterLibraryRegion();
void leaveLibraryRegion();
[[nodiscard]] std::uint64_t ownAllocationCount();

// Counts allocation calls made between construction and allocations().
class AllocationScope {
 public:
  AllocationScope();
  [[nodiscard]] std::uint64_t allocations() const;

 private:
  std::uint64_t start_;
};

}  // namespace tagtruth::testing
