// Replaces the global allocation functions to count heap use (see alloc_counter.hpp).
//
// Every replacement forwards to glibc's internal entry points (__libc_malloc and friends),
// so memory obtained through any route can be released through any other, exactly as
// with the unreplaced library. operator new calls __libc_malloc directly rather than our
// malloc, so one operator new counts once.
#include "alloc_counter.hpp"

#include <atomic>
#include <cerrno>
#include <cstddef>
#include <cstdlib>
#include <new>

extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* ptr, std::size_t size);
void __libc_free(void* ptr);
void* __libc_memalign(std::size_t alignment, std::size_t size);
}

namespace {

constinit std::atomic<std::uint64_t> gAllocations{0};
constinit std::atomic<std::uint64_t> gOwnAllocations{0};
constinit thread_local int tLibraryDepth = 0;
constinit thread_local bool tWatched = false;

void countOne() {
  gAllocations.fetch_add(1, std::memory_order_relaxed);
  if (tWatched && tLibraryDepth == 0) gOwnAllocations.fetch_add(1, std::memory_order_relaxed);
}

bool isPowerOfTwo(std::size_t v) {
  return v != 0 && (v & (v - 1)) == 0;
}

void* allocateOrNull(std::size_t size, std::size_t alignment) {
  countOne();
  if (size == 0) size = 1;  // operator new must return a unique non-null pointer
  if (alignment <= alignof(std::max_align_t)) return __libc_malloc(size);
  return __libc_memalign(alignment, size);
}

void* allocateOrThrow(std::size_t size, std::size_t alignment) {
  for (;;) {
    void* p = allocateOrNull(size, alignment);
    if (p != nullptr) return p;
    std::new_handler handler = std::get_new_handler();
    if (handler == nullptr) throw std::bad_alloc();
    handler();
  }
}

}  // namespace

namespace tagtruth::testing {

std::uint64_t allocationCount() {
  return gAllocations.load(std::memory_order_relaxed);
}

std::uint64_t ownAllocationCount() {
  return gOwnAllocations.load(std::memory_order_relaxed);
}

void watchThisThread() {
  tWatched = true;
}

void enterLibraryRegion() {
  tWatched = true;
  ++tLibraryDepth;
}

void leaveLibraryRegion() {
  --tLibraryDepth;
}

AllocationScope::AllocationScope() : start_(allocationCount()) {}

std::uint64_t AllocationScope::allocations() const {
  return allocationCount() - start_;
}

}  // namespace tagtruth::testing

// ---- C allocation functions ---------------------------------------------------------

extern "C" {

void* malloc(std::size_t size) {
  countOne();
  return __libc_malloc(size);
}

void* calloc(std::size_t count, std::size_t size) {
  countOne();
  return __libc_calloc(count, size);
}

void* realloc(void* ptr, std::size_t size) {
  countOne();
  return __libc_realloc(ptr, size);
}

void free(void* ptr) {
  __libc_free(ptr);
}

void* memalign(std::size_t alignment, std::size_t size) {
  countOne();
  return __libc_memalign(alignment, size);
}

void* aligned_alloc(std::size_t alignment, std::size_t size) {
  countOne();
  return __libc_memalign(alignment, size);
}

int posix_memalign(void** out, std::size_t alignment, std::size_t size) {
  countOne();
  if (!isPowerOfTwo(alignment) || alignment % sizeof(void*) != 0) return EINVAL;
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}

void* valloc(std::size_t size) {
  countOne();
  return __libc_memalign(4096, size);
}

void* pvalloc(std::size_t size) {
  countOne();
  constexpr std::size_t kPage = 4096;
  return __libc_memalign(kPage, (size + kPage - 1) / kPage * kPage);
}

}  // extern "C"

// ---- C++ operator new / delete ------------------------------------------------------

void* operator new(std::size_t size) {
  return allocateOrThrow(size, 0);
}
void* operator new[](std::size_t size) {
  return allocateOrThrow(size, 0);
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return allocateOrNull(size, 0);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return allocateOrNull(size, 0);
}
void* operator new(std::size_t size, std::align_val_t al) {
  return allocateOrThrow(size, static_cast<std::size_t>(al));
}
void* operator new[](std::size_t size, std::align_val_t al) {
  return allocateOrThrow(size, static_cast<std::size_t>(al));
}
void* operator new(std::size_t size, std::align_val_t al, const std::nothrow_t&) noexcept {
  return allocateOrNull(size, static_cast<std::size_t>(al));
}
void* operator new[](std::size_t size, std::align_val_t al, const std::nothrow_t&) noexcept {
  return allocateOrNull(size, static_cast<std::size_t>(al));
}

void operator delete(void* p) noexcept {
  __libc_free(p);
}
void operator delete[](void* p) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  __libc_free(p);
}
