#include "cvgnn/core/storage.h"

#include <algorithm>
#include <new>
#include <unordered_map>

// Under AddressSanitizer a cached block is poisoned until it is handed out again, so that a
// pointer kept past its tensor's end (a stale view) is reported as it would be after free().
#if defined(__SANITIZE_ADDRESS__)
#define CVGNN_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define CVGNN_ASAN 1
#endif
#endif
#ifdef CVGNN_ASAN
#include <sanitizer/asan_interface.h>
#define CVGNN_POISON(p, n) ASAN_POISON_MEMORY_REGION(p, n)
#define CVGNN_UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION(p, n)
#else
#define CVGNN_POISON(p, n) ((void)(p), (void)(n))
#define CVGNN_UNPOISON(p, n) ((void)(p), (void)(n))
#endif

namespace cvgnn::core {

namespace {

// Small blocks go straight to operator new (malloc is fast for them); larger ones, rounded up
// to whole pages, are cached by exact size. The cache is per thread and bounded: by 1 GiB, or
// by 16 of the largest block it has seen when that is more. A training step on a million nodes
// frees and reallocates a dozen 256 MB tensors; with a fixed 1 GiB most would go back to the
// system and come back as first-touch page faults, which then dominate the step.
constexpr std::size_t kCacheMinBytes = 16 * 1024;
constexpr std::size_t kPage = 4096;
constexpr std::size_t kCacheMaxBytes = std::size_t(1) << 30;
constexpr std::size_t kCacheLargestBlocks = 16;
// Blocks are freed with the unsized ::operator delete: the sized one is declared only with
// sized deallocation (-fsized-deallocation), which clang 14 leaves off by default.

// Every block starts on a cache line. Eigen's kernels take other code paths for data that is
// not aligned to a full vector (a scalar peel before the packets); with fused multiply-adds
// those paths round differently, so the same product of the same values could differ in the
// last bit from run to run depending on where malloc placed a buffer.
constexpr std::align_val_t kAlign{64};

std::size_t rounded(std::size_t bytes) {
  return (bytes + kPage - 1) / kPage * kPage;
}

struct BlockCache {
  std::unordered_map<std::size_t, std::vector<void*>> free_blocks;
  std::size_t bytes = 0;
  std::size_t largest = 0;  // the largest block offered to the cache
  void clear() {
    for (auto& entry : free_blocks)
      for (void* p : entry.second) {
        CVGNN_UNPOISON(p, entry.first);
        ::operator delete(p, kAlign);
      }
    free_blocks.clear();
    bytes = 0;
  }
  ~BlockCache() { clear(); }
};

BlockCache& cache() {
  thread_local BlockCache instance;
  return instance;
}

}  // namespace

namespace detail {

void* storage_allocate(std::size_t bytes) {
  if (bytes < kCacheMinBytes) return ::operator new(bytes, kAlign);
  const std::size_t size = rounded(bytes);
  BlockCache& c = cache();
  auto it = c.free_blocks.find(size);
  if (it != c.free_blocks.end() && !it->second.empty()) {
    void* p = it->second.back();
    it->second.pop_back();
    c.bytes -= size;
    CVGNN_UNPOISON(p, size);
    return p;
  }
  return ::operator new(size, kAlign);
}

void storage_deallocate(void* p, std::size_t bytes) noexcept {
  if (bytes < kCacheMinBytes) {
    ::operator delete(p, kAlign);
    return;
  }
  const std::size_t size = rounded(bytes);
  BlockCache& c = cache();
  c.largest = std::max(c.largest, size);
  if (c.bytes + size > std::max(kCacheMaxBytes, kCacheLargestBlocks * c.largest)) {
    ::operator delete(p, kAlign);
    return;
  }
  try {
    c.free_blocks[size].push_back(p);
    c.bytes += size;
    CVGNN_POISON(p, size);
  } catch (...) {
    ::operator delete(p, kAlign);
  }
}

}  // namespace detail

std::size_t storage_cache_bytes() {
  return cache().bytes;
}
void storage_cache_clear() {
  cache().clear();
}

}  // namespace cvgnn::core
