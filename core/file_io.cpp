#include "cvgnn/core/file_io.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "cvgnn/core/error.h"

namespace cvgnn::core {

namespace {

std::string system_error(const std::string& what, int error) {
  return what + ": " + std::strerror(error);
}

const char* file_kind(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

std::string parent_directory(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

std::string base_name(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

// The process umask, read without changing it (umask(2) would race with other threads).
mode_t current_umask() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("Umask:", 0) == 0) return static_cast<mode_t>(std::stoul(line.substr(6), 0, 8));
  return 022;
}

class FileDescriptor {
 public:
  explicit FileDescriptor(int fd) : fd_(fd) {}
  ~FileDescriptor() {
    if (fd_ >= 0) ::close(fd_);
  }
  FileDescriptor(const FileDescriptor&) = delete;
  FileDescriptor& operator=(const FileDescriptor&) = delete;
  int get() const { return fd_; }
  // Closes now, reporting the error close(2) gives (a deferred write error on some filesystems).
  int close() {
    const int result = ::close(fd_);
    fd_ = -1;
    return result;
  }

 private:
  int fd_;
};

void write_all(int fd, const char* data, std::size_t size, const std::string& path) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw core::Error(system_error("writing " + path + " failed", errno));
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
}

}  // namespace

void write_file_atomically(const std::string& path, std::string_view contents) {
  if (path.empty()) throw core::Error("cannot write a file with an empty path");
  if (path.back() == '/') throw core::Error("cannot write " + path + ": it names a directory");
  struct stat existing {};
  bool replacing = false;
  if (::stat(path.c_str(), &existing) == 0) {
    if (!S_ISREG(existing.st_mode))
      throw core::Error("refusing to write " + path + ": it exists and is " +
                        file_kind(existing.st_mode) + ", not a regular file");
    replacing = true;
  } else if (errno != ENOENT) {
    throw core::Error(system_error("cannot write " + path, errno));
  }

  const std::string dir = parent_directory(path);
  std::string tmp = dir + "/." + base_name(path) + ".tmp.XXXXXX";
  std::vector<char> name(tmp.begin(), tmp.end());
  name.push_back('\0');
  FileDescriptor fd(::mkostemp(name.data(), O_CLOEXEC));
  if (fd.get() < 0)
    throw core::Error(
        system_error("cannot create a temporary file in " + dir + " for " + path, errno));
  tmp = name.data();
  try {
    const mode_t mode = replacing ? (existing.st_mode & 07777) : (0666 & ~current_umask());
    if (::fchmod(fd.get(), mode) != 0)
      throw core::Error(system_error("cannot set the mode of " + tmp, errno));
    write_all(fd.get(), contents.data(), contents.size(), tmp);
    if (::fsync(fd.get()) != 0)
      throw core::Error(system_error("fsync of " + tmp + " failed", errno));
    if (fd.close() != 0) throw core::Error(system_error("closing " + tmp + " failed", errno));
    if (::rename(tmp.c_str(), path.c_str()) != 0)
      throw core::Error(system_error("cannot rename " + tmp + " to " + path, errno));
  } catch (...) {
    ::unlink(tmp.c_str());
    throw;
  }
  // The rename is durable only once the directory entry is on disk.
  FileDescriptor dir_fd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (dir_fd.get() < 0 || ::fsync(dir_fd.get()) != 0)
    throw core::Error(
        system_error("fsync of directory " + dir + " (after writing " + path + ") failed", errno));
}

std::vector<std::string> remove_stale_temporaries(const std::string& path) {
  std::vector<std::string> removed;
  if (path.empty() || path.back() == '/') return removed;
  const std::string dir = parent_directory(path);
  // write_file_atomically's mkstemp names: exactly six characters after the prefix.
  std::string prefix = ".";
  prefix += base_name(path);
  prefix += ".tmp.";
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() != prefix.size() + 6 || name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string suffix = name.substr(prefix.size());
    if (!std::all_of(suffix.begin(), suffix.end(),
                     [](char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0; }))
      continue;
    const std::string full = dir + "/" + name;
    struct stat info {};
    if (::lstat(full.c_str(), &info) != 0 || !S_ISREG(info.st_mode)) continue;
    if (::unlink(full.c_str()) == 0) removed.push_back(full);
  }
  std::sort(removed.begin(), removed.end());
  return removed;
}

std::string read_file(const std::string& path, std::size_t max_bytes) {
  if (path.empty()) throw core::Error("cannot read a file with an empty path");
  // O_NONBLOCK: opening a FIFO without a writer returns at once instead of waiting for one.
  FileDescriptor fd(::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY));
  if (fd.get() < 0) throw core::Error(system_error("cannot open " + path, errno));
  struct stat info {};
  if (::fstat(fd.get(), &info) != 0) throw core::Error(system_error("cannot stat " + path, errno));
  if (!S_ISREG(info.st_mode))
    throw core::Error("refusing to read " + path + ": it is " + file_kind(info.st_mode) +
                      ", not a regular file");
  const auto size = static_cast<std::uint64_t>(info.st_size);
  if (size > max_bytes)
    throw core::Error(path + " is " + std::to_string(size) + " bytes, more than the limit of " +
                      std::to_string(max_bytes) + " bytes");
  std::string out;
  out.resize(static_cast<std::size_t>(size));
  std::size_t have = 0;
  // Reads until end of file: a file that grew since fstat (or a /proc file, which reports size
  // 0) is read on up to one byte past the limit.
  const std::size_t cap = max_bytes == SIZE_MAX ? max_bytes : max_bytes + 1;
  for (;;) {
    if (have == out.size()) {
      if (out.size() >= cap) break;
      out.resize(std::min<std::size_t>(cap, std::max<std::size_t>(4096, 2 * have)));
    }
    const ssize_t n = ::read(fd.get(), out.data() + have, out.size() - have);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw core::Error(system_error("reading " + path + " failed", errno));
    }
    if (n == 0) break;
    have += static_cast<std::size_t>(n);
  }
  if (have > max_bytes)
    throw core::Error(path + " is more than the limit of " + std::to_string(max_bytes) + " bytes");
  out.resize(have);
  return out;
}

// ---- FileLock ----------------------------------------------------------------------------

FileLock::FileLock(std::string lock_path, std::string what) : path_(std::move(lock_path)) {
  // A holder releasing the lock removes the file; a process that opened the old file just
  // before may then lock an unlinked file, so a lock counts only if the path still names it.
  for (int attempt = 0; attempt < 100; ++attempt) {
    // O_NOFOLLOW: a symbolic link at the path is never followed; no O_TRUNC: a file that turns
    // out not to be a lock file of our own (a hard link to another file) is left as it was.
    const int fd = ::open(path_.c_str(),
                          O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK | O_NOCTTY, 0644);
    if (fd < 0) {
      const int error = errno;
      struct stat link {};
      if (::lstat(path_.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
        throw core::Error("refusing to use lock file " + path_ +
                          ": it is a symbolic link; remove it if no cvgnn process is running");
      throw core::Error(system_error("cannot create lock file " + path_, error));
    }
    struct stat locked {};
    if (::fstat(fd, &locked) != 0) {
      const int error = errno;
      ::close(fd);
      throw core::Error(system_error("cannot stat lock file " + path_, error));
    }
    if (S_ISREG(locked.st_mode) && locked.st_nlink == 0) {  // just removed by its holder
      ::close(fd);
      continue;
    }
    if (!S_ISREG(locked.st_mode) || locked.st_nlink != 1) {
      ::close(fd);
      throw core::Error(
          "refusing to use lock file " + path_ + ": it is " +
          (S_ISREG(locked.st_mode)
               ? "a regular file with " + std::to_string(locked.st_nlink) + " hard links"
               : std::string(file_kind(locked.st_mode))) +
          ", not a lock file of cvgnn's own; remove it if no cvgnn process is "
          "running");
    }
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
      const int error = errno;
      std::string holder;
      if (error == EWOULDBLOCK) {
        char text[32] = {};
        const ssize_t n = ::pread(fd, text, sizeof(text) - 1, 0);
        if (n > 0) holder = std::string(text, static_cast<std::size_t>(n));
        while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' '))
          holder.pop_back();
      }
      ::close(fd);
      if (error == EWOULDBLOCK)
        throw core::Error(what + " is in use by another cvgnn process" +
                          (holder.empty() ? std::string() : " (pid " + holder + ")") +
                          "; wait for it to finish or use another path (lock file " + path_ + ")");
      throw core::Error(system_error("cannot lock " + path_, error));
    }
    // Checked again under the lock: the path must still name this file, and nothing may have
    // linked it elsewhere in the meantime, before it is truncated.
    struct stat current {};
    if (::fstat(fd, &locked) == 0 && ::lstat(path_.c_str(), &current) == 0 &&
        locked.st_dev == current.st_dev && locked.st_ino == current.st_ino) {
      if (locked.st_nlink > 1) {
        ::close(fd);
        throw core::Error("refusing to use lock file " + path_ + ": it has " +
                          std::to_string(locked.st_nlink) +
                          " hard links; remove it if no cvgnn process is running");
      }
      const std::string pid = std::to_string(::getpid()) + "\n";
      if (::ftruncate(fd, 0) == 0) {
        [[maybe_unused]] const ssize_t written = ::pwrite(fd, pid.data(), pid.size(), 0);
      }
      fd_ = fd;
      return;
    }
    ::close(fd);
  }
  throw core::Error("cannot lock " + path_ + ": it keeps being replaced");
}

FileLock FileLock::directory(const std::string& dir) {
  if (dir.empty()) throw core::Error("cannot lock a directory with an empty path");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw core::Error("cannot create directory " + dir + ": " + ec.message());
  struct stat info {};
  if (::stat(dir.c_str(), &info) != 0 || !S_ISDIR(info.st_mode))
    throw core::Error(dir + " is not a directory");
  return FileLock(dir + "/.lock", "directory " + dir);
}

FileLock FileLock::output(const std::string& path) {
  if (path.empty()) throw core::Error("cannot lock an output with an empty path");
  return FileLock(path + ".lock", path);
}

FileLock::FileLock(FileLock&& other) noexcept : path_(std::move(other.path_)), fd_(other.fd_) {
  other.fd_ = -1;
}

FileLock& FileLock::operator=(FileLock&& other) noexcept {
  if (this != &other) {
    release();
    path_ = std::move(other.path_);
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

FileLock::~FileLock() {
  release();
}

void FileLock::release() noexcept {
  if (fd_ < 0) return;
  ::unlink(path_.c_str());  // while still locked: no one else holds this file
  ::close(fd_);
  fd_ = -1;
}

// ---- CRC-32 ------------------------------------------------------------------------------

uint32_t crc32(const void* data, std::size_t size, uint32_t previous) {
  auto crc = static_cast<uLong>(previous);
  const auto* bytes = static_cast<const Bytef*>(data);
  while (size > 0) {  // zlib takes 32-bit lengths
    const auto chunk = static_cast<uInt>(std::min<std::size_t>(size, std::size_t(1) << 30));
    crc = ::crc32(crc, bytes, chunk);
    bytes += chunk;
    size -= chunk;
  }
  return static_cast<uint32_t>(crc);
}

uint32_t crc32_of_file(const std::string& path, std::uint64_t bytes) {
  FileDescriptor fd(::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY));
  if (fd.get() < 0) throw core::Error(system_error("cannot open " + path, errno));
  struct stat info {};
  if (::fstat(fd.get(), &info) != 0 || !S_ISREG(info.st_mode))
    throw core::Error("refusing to read " + path + ": not a regular file");
  std::vector<char> chunk(std::size_t(1) << 20);
  uint32_t crc = 0;
  std::uint64_t left = bytes;
  while (left > 0) {
    const ssize_t n = ::read(fd.get(), chunk.data(), std::min<std::uint64_t>(left, chunk.size()));
    if (n < 0) {
      if (errno == EINTR) continue;
      throw core::Error(system_error("reading " + path + " failed", errno));
    }
    if (n == 0)
      throw core::Error(path + " is shorter (" + std::to_string(bytes - left) +
                        " bytes) than the " + std::to_string(bytes) + " bytes expected");
    crc = crc32(chunk.data(), static_cast<std::size_t>(n), crc);
    left -= static_cast<std::uint64_t>(n);
  }
  return crc;
}

std::string crc32_hex(uint32_t crc) {
  char text[9];
  std::snprintf(text, sizeof(text), "%08x", crc);
  return text;
}

}  // namespace cvgnn::core
