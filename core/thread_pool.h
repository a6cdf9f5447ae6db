// The library's one thread pool (an Eigen::ThreadPool from the Tensor module, created lazily) and
// the deterministic parallel loop every parallel kernel runs on.
//
// Determinism: parallel_for(n, grain, fn) cuts [0, n) into blocks [b grain, min(n, (b+1) grain))
// whose boundaries depend only on n and grain, never on the thread count; threads only decide
// which block runs where. A kernel whose blocks write disjoint outputs, or a reduction that keeps
// one partial result per block and combines them in block order (parallel_reduce), gives the same
// bits at any thread count.
//
//   core::set_num_threads(2);                      // or CVGNN_NUM_THREADS=2 in the environment
//   core::parallel_for(n, 4096, [&](int64_t begin, int64_t end) {
//     for (int64_t i = begin; i < end; ++i) y[i] = f(x[i]);
//   });
#pragma once

#include <cstdint>
#include <type_traits>
#include <utility>
#include <vector>

namespace cvgnn::core {

// Sets the library's thread count (the caller plus n - 1 pool threads); n >= 1, else
// core::Error. Not to be called while a parallel_for runs.
void set_num_threads(int n);

// The library's thread count: the last set_num_threads, else CVGNN_NUM_THREADS from the
// environment (a whole number in [1, kMaxThreads]; anything else is a core::Error naming the
// variable), else 1.
int num_threads();

// The thread count CVGNN_NUM_THREADS asks for, or `fallback` when it is unset.
// core::Error when it is set to anything but a whole number in [1, kMaxThreads].
int threads_from_environment(int fallback);

// Parses a thread count given as text (a command-line flag, the environment): a whole number in
// [1, kMaxThreads], else core::Error naming `what`.
int parse_thread_count(const char* text, const char* what);

inline constexpr int kMaxThreads = 1024;

// True inside a parallel_for block (on any thread): nested parallel_for calls run inline there.
bool in_parallel_region();

// Blocks of [0, n) at grain `grain` (>= 1): ceil(n / grain).
inline int64_t block_count(int64_t n, int64_t grain) {
  return n <= 0 ? 0 : (n + grain - 1) / grain;
}

namespace detail {
// A non-owning reference to a callable void(int64_t block, int64_t begin, int64_t end).
struct BlockFunction {
  void* object;
  void (*call)(void*, int64_t, int64_t, int64_t);
};
template <class Fn>
[[gnu::noinline]] void call_block(void* object, int64_t block, int64_t begin, int64_t end) {
  (*static_cast<Fn*>(object))(block, begin, end);
}
// Runs every block of [0, n), on the pool with the caller taking part when there is more than one
// thread and the caller is not inside a block already, else inline in block order; rethrows the
// exception of the lowest-numbered block that threw. Each of the T threads starts on its own
// contiguous share of the blocks (the caller on the first) and then helps with the others'.
void run_blocks(int64_t n, int64_t grain, BlockFunction fn);
}  // namespace detail

// fn(block, begin, end) for every block of [0, n) (block = begin / grain), on the pool when there
// is more than one block and more than one thread, inline otherwise. With more than one block
// every block runs through the same out-of-line instance of fn at any thread count: GCC may
// vectorise (and contract) a loop inlined into its caller differently from the same loop behind
// a call, which would make the bits depend on the path taken.
template <class F>
void parallel_for_blocks(int64_t n, int64_t grain, F&& fn) {
  if (grain < 1) grain = 1;
  if (n <= grain) {
    if (n > 0) fn(int64_t(0), int64_t(0), n);
    return;
  }
  using Fn = std::remove_reference_t<F>;
  detail::run_blocks(n, grain,
                     {const_cast<void*>(static_cast<const void*>(&fn)), &detail::call_block<Fn>});
}

// fn(begin, end) for every block of [0, n).
template <class F>
void parallel_for(int64_t n, int64_t grain, F&& fn) {
  parallel_for_blocks(n, grain, [&fn](int64_t, int64_t begin, int64_t end) { fn(begin, end); });
}

// combine(...combine(combine(init, part_0), part_1)..., part_last) with part_b = partial(begin,
// end) of block b: the same split and the same order of combination at any thread count.
template <class T, class Partial, class Combine>
T parallel_reduce(int64_t n, int64_t grain, T init, Partial&& partial, Combine&& combine) {
  if (grain < 1) grain = 1;
  if (n <= grain) return n > 0 ? combine(std::move(init), partial(int64_t(0), n)) : init;
  std::vector<T> parts(static_cast<std::size_t>(block_count(n, grain)), init);
  parallel_for_blocks(n, grain, [&](int64_t b, int64_t begin, int64_t end) {
    parts[static_cast<std::size_t>(b)] = partial(begin, end);
  });
  T total = std::move(init);
  for (T& part : parts) total = combine(std::move(total), std::move(part));
  return total;
}

// Elements per block of the elementwise kernels: tensors of up to this many elements (a
// paper-size graph's features) run inline, as one loop.
inline constexpr int64_t kElementsPerBlock = int64_t(1) << 15;

// f(i) for every i in [0, n), in blocks of kElementsPerBlock: for kernels where element i writes
// only output i.
template <class F>
void parallel_elementwise(int64_t n, F&& f) {
  parallel_for(n, kElementsPerBlock, [&f](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) f(i);
  });
}

// Which of the num_threads() threads runs the calling code: 0 outside the pool's threads (the
// caller of a parallel_for), 1 .. num_threads() - 1 on them. For per-thread scratch state (one
// policy per thread), never for what a block computes.
int worker_slot();

// Sets the library's thread count for its lifetime and restores the previous one after.
class ScopedThreadCount {
 public:
  explicit ScopedThreadCount(int n);
  ~ScopedThreadCount();
  ScopedThreadCount(const ScopedThreadCount&) = delete;
  ScopedThreadCount& operator=(const ScopedThreadCount&) = delete;

 private:
  int previous_;
};

// Makes the calling thread's nested parallel_for calls run inline while it lives: for work that
// is itself one of several running side by side (an evaluation episode, a sweep job).
class SerialRegion {
 public:
  SerialRegion();
  ~SerialRegion();
  SerialRegion(const SerialRegion&) = delete;
  SerialRegion& operator=(const SerialRegion&) = delete;

 private:
  bool previous_;
};

}  // namespace cvgnn::core
