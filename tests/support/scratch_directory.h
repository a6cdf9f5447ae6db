// A scratch directory for a test: unique per process and per instance, so that the tests of one
// program and the programs ctest -j runs side by side never share one, and removed with its
// contents when the object goes out of scope. Free of Catch2, so the fuzz targets use it too.
#pragma once

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <random>
#include <stdexcept>
#include <string>
#include <system_error>

namespace cvgnn::testing {

class ScratchDirectory {
 public:
  // Creates <temp>/cvgnn_<label>_<pid>_<counter>_<random>, empty. The random part keeps a
  // recycled pid from meeting a directory a killed run left behind.
  explicit ScratchDirectory(const std::string& label = "test") {
    static std::atomic<unsigned> counter{0};
    char suffix[9];
    std::snprintf(suffix, sizeof suffix, "%08x", static_cast<unsigned>(std::random_device{}()));
    path_ =
        std::filesystem::temp_directory_path() / ("cvgnn_" + label + "_" + std::to_string(owner_) +
                                                  "_" + std::to_string(counter++) + "_" + suffix);
    // Never take over (and later remove) a directory this object did not create.
    if (!std::filesystem::create_directory(path_))
      throw std::runtime_error("ScratchDirectory: " + path_.string() + " already exists");
  }
  ~ScratchDirectory() {
    // A forked child that exits normally leaves its parent's directory alone.
    if (::getpid() != owner_) return;
    std::error_code ec;  // a destructor must not throw; a leftover directory is harmless
    std::filesystem::remove_all(path_, ec);
  }
  ScratchDirectory(const ScratchDirectory&) = delete;
  ScratchDirectory& operator=(const ScratchDirectory&) = delete;

  const std::filesystem::path& path() const { return path_; }
  // An entry of the directory (not created).
  std::filesystem::path operator/(const std::filesystem::path& name) const { return path_ / name; }

 private:
  pid_t owner_ = ::getpid();
  std::filesystem::path path_;
};

}  // namespace cvgnn::testing
