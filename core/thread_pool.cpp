// The pool behind core/thread_pool.h. Eigen's ThreadPool (unsupported/Eigen/CXX11/ThreadPool, the
// pool the Tensor module's ThreadPoolDevice runs on with EIGEN_USE_THREADS) stays out of the
// public headers, so consumers do not compile the Tensor module. The loop below does not use
// ThreadPoolDevice::parallelFor: that one sizes its blocks from the thread count, which would make
// reductions depend on it.
#define EIGEN_USE_THREADS
#include "cvgnn/core/thread_pool.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <unsupported/Eigen/CXX11/ThreadPool>

#include "cvgnn/core/error.h"

namespace cvgnn::core {

namespace {

thread_local bool t_in_region = false;
thread_local int t_worker_slot = 0;

// 0 until the first set_num_threads or num_threads.
std::atomic<int> g_threads{0};

// The pool has num_threads() - 1 threads (the caller is the last one); rebuilt when the count
// changes.
std::mutex g_pool_mutex;
std::unique_ptr<Eigen::ThreadPool> g_pool;
int g_pool_threads = 0;

Eigen::ThreadPool& pool_for(int threads) {
  std::lock_guard<std::mutex> lock(g_pool_mutex);
  if (!g_pool || g_pool_threads != threads - 1) {
    g_pool.reset();
    g_pool = std::make_unique<Eigen::ThreadPool>(threads - 1);
    g_pool_threads = threads - 1;
  }
  return *g_pool;
}

struct RegionFlag {
  bool previous = t_in_region;
  RegionFlag() { t_in_region = true; }
  ~RegionFlag() { t_in_region = previous; }
};

}  // namespace

int parse_thread_count(const char* text, const char* what) {
  const std::string s = text ? text : "";
  errno = 0;
  char* end = nullptr;
  const long n = s.empty() ? 0 : std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || errno != 0 || n < 1 || n > kMaxThreads || !std::isdigit(s[0]))
    throw Error(std::string(what) + " = '" + s +
                "' is not a thread count (a whole number from 1 to " + std::to_string(kMaxThreads) +
                ")");
  return int(n);
}

int threads_from_environment(int fallback) {
  const char* text = std::getenv("CVGNN_NUM_THREADS");
  if (text == nullptr) return fallback;
  return parse_thread_count(text, "CVGNN_NUM_THREADS");
}

void set_num_threads(int n) {
  if (n < 1 || n > kMaxThreads)
    throw Error("set_num_threads: " + std::to_string(n) +
                " is not a thread count (a whole number from 1 to " + std::to_string(kMaxThreads) +
                ")");
  g_threads.store(n);
}

int num_threads() {
  int n = g_threads.load(std::memory_order_relaxed);
  if (n == 0) {
    n = threads_from_environment(1);
    int expected = 0;
    if (!g_threads.compare_exchange_strong(expected, n)) n = expected;
  }
  return n;
}

bool in_parallel_region() {
  return t_in_region;
}

int worker_slot() {
  return t_worker_slot;
}

ScopedThreadCount::ScopedThreadCount(int n) : previous_(num_threads()) {
  set_num_threads(n);
}
ScopedThreadCount::~ScopedThreadCount() {
  g_threads.store(previous_);
}

SerialRegion::SerialRegion() : previous_(t_in_region) {
  t_in_region = true;
}
SerialRegion::~SerialRegion() {
  t_in_region = previous_;
}

namespace detail {

void run_blocks(int64_t n, int64_t grain, BlockFunction fn) {
  const int64_t blocks = block_count(n, grain);
  const int threads = t_in_region ? 1 : num_threads();
  if (threads == 1) {
    for (int64_t b = 0; b < blocks; ++b) {
      const int64_t begin = b * grain, end = begin + grain < n ? begin + grain : n;
      fn.call(fn.object, b, begin, end);
    }
    return;
  }
  // Which thread runs a block is decided at run time; what a block computes is not. Task p (the
  // caller is task 0) starts on the p-th contiguous share of the blocks and then takes what is
  // left of the others', each share handed out by its own counter. Consecutive ops over the same
  // rows then mostly run a row on the core that wrote it (a shared counter dealt the blocks
  // alternately, and each op read half its input from the other core's cache), while a thread
  // that is held up still has its share finished by the others.
  const int tasks = int(std::min<int64_t>(threads, blocks));
  struct alignas(64) Share {
    std::atomic<int64_t> next;
    int64_t end;
  };
  // On the stack for up to 8 threads (no allocation per parallel op), else on the heap.
  Share on_stack[8];
  std::unique_ptr<Share[]> on_heap(tasks > 8 ? new Share[size_t(tasks)] : nullptr);
  Share* shares = tasks > 8 ? on_heap.get() : on_stack;
  for (int p = 0; p < tasks; ++p) {
    shares[p].next.store(blocks * p / tasks, std::memory_order_relaxed);
    shares[p].end = blocks * (p + 1) / tasks;
  }
  std::mutex error_mutex;
  std::exception_ptr error;
  int64_t error_block = blocks;
  auto work = [&](int task) {
    RegionFlag region;
    for (int k = 0; k < tasks; ++k) {
      Share& share = shares[(task + k) % tasks];
      for (int64_t b = share.next.fetch_add(1); b < share.end; b = share.next.fetch_add(1)) {
        const int64_t begin = b * grain, end = begin + grain < n ? begin + grain : n;
        try {
          fn.call(fn.object, b, begin, end);
        } catch (...) {
          std::lock_guard<std::mutex> lock(error_mutex);
          if (b < error_block) {
            error_block = b;
            error = std::current_exception();
          }
        }
      }
    }
  };
  const int helpers = tasks - 1;
  Eigen::ThreadPool& pool = pool_for(threads);
  Eigen::Barrier done(static_cast<unsigned>(helpers));
  for (int h = 0; h < helpers; ++h)
    pool.Schedule([&, h] {
      // Slot 1 + the pool thread's own index: fixed for the thread, distinct from the caller's 0.
      t_worker_slot = 1 + pool.CurrentThreadId();
      work(1 + h);
      done.Notify();
    });
  work(0);
  done.Wait();
  if (error) std::rethrow_exception(error);
}

}  // namespace detail

}  // namespace cvgnn::core
