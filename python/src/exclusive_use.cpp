#include "exclusive_use.h"

#include <mutex>
#include <stdexcept>
#include <unordered_map>

namespace cvgnn::python {

namespace {

struct Holders {
  std::thread::id writer;  // default id: no writer
  std::string write_call;
  int readers = 0;
  std::thread::id reader;  // the thread of the readers when they are all on one thread
  bool readers_on_several_threads = false;
};

std::mutex g_mutex;
std::unordered_map<const void*, Holders> g_holders;

}  // namespace

ExclusiveUse::ExclusiveUse(const void* object, const char* kind, const char* call, Access access)
    : object_(object), access_(access) {
  const std::thread::id self = std::this_thread::get_id();
  std::lock_guard<std::mutex> lock(g_mutex);
  Holders& h = g_holders[object];
  const std::string what = std::string(kind) + "." + call;
  auto refuse = [&](const std::string& why) {
    if (h.writer == std::thread::id() && h.readers == 0) g_holders.erase(object);
    throw std::runtime_error(what + ": " + why + "; a " + kind +
                             " is not thread-safe: give each thread its own, or wait for the "
                             "other call to return");
  };
  const bool writing = h.writer != std::thread::id();
  if (access == Access::Write) {
    if (writing && h.writer == self)
      refuse("called from inside " + h.write_call + " on the same " + kind);
    if (writing)
      refuse("the " + std::string(kind) + " is in use by another thread (" + h.write_call + ")");
    if (h.readers > 0 && (h.readers_on_several_threads || h.reader != self))
      refuse("the " + std::string(kind) + " is being read by another thread");
    if (h.readers > 0) refuse("called while the same thread reads the " + std::string(kind));
    h.writer = self;
    h.write_call = what;
  } else {
    if (writing && h.writer != self)
      refuse("the " + std::string(kind) + " is in use by another thread (" + h.write_call + ")");
    if (h.readers == 0)
      h.reader = self;
    else if (h.reader != self)
      h.readers_on_several_threads = true;
    ++h.readers;
  }
}

ExclusiveUse::~ExclusiveUse() {
  std::lock_guard<std::mutex> lock(g_mutex);
  auto it = g_holders.find(object_);
  if (it == g_holders.end()) return;
  Holders& h = it->second;
  if (access_ == Access::Write) {
    h.writer = std::thread::id();
    h.write_call.clear();
  } else if (--h.readers == 0) {
    h.readers_on_several_threads = false;
  }
  if (h.writer == std::thread::id() && h.readers == 0) g_holders.erase(it);
}

std::shared_mutex& autodiff_mutex() {
  static std::shared_mutex m;
  return m;
}

}  // namespace cvgnn::python
