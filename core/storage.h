// Storage<T>: the element buffer of a Tensor. A std::vector whose allocator keeps freed large
// blocks in a per-thread cache, so that a training loop that allocates the same activation and
// gradient sizes every step reuses memory that is already mapped instead of returning it to
// the OS and faulting it back in (page faults dominated large ops without it).
#pragma once

#include <cstddef>
#include <new>
#include <utility>
#include <vector>

namespace cvgnn::core {

namespace detail {
void* storage_allocate(std::size_t bytes);
void storage_deallocate(void* p, std::size_t bytes) noexcept;
}  // namespace detail

// Bytes currently held by the calling thread's cache (for tests and diagnostics).
std::size_t storage_cache_bytes();
// Returns every cached block of the calling thread to the system allocator.
void storage_cache_clear();

// Value-initialisation (vector(n), resize(n)) leaves elements uninitialised: Tensor zero-fills
// explicitly, and Tensor::uninitialized skips the fill for outputs a kernel writes in full (a
// memset of every op output would be a wasted pass over each of them). The element types are
// implicit-lifetime types, so the allocation itself creates them.
template <class T>
struct CachingAllocator {
  using value_type = T;
  CachingAllocator() = default;
  template <class U>
  CachingAllocator(const CachingAllocator<U>&) {}  // NOLINT: allocator rebinding
  T* allocate(std::size_t n) { return static_cast<T*>(detail::storage_allocate(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { detail::storage_deallocate(p, n * sizeof(T)); }
  template <class U>
  void construct(U*) noexcept {}
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <class U>
  bool operator==(const CachingAllocator<U>&) const {
    return true;
  }
};

template <class T>
using Storage = std::vector<T, CachingAllocator<T>>;

}  // namespace cvgnn::core
