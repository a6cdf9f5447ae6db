// Safe file input and output: atomic, durable writes; bounded reads of regular files only;
// exclusive locks between cvgnn processes; CRC-32 checksums (zlib).
//
//   core::write_file_atomically("out/model.json", text);   // all or nothing, even after a crash
//   std::string text = core::read_file("out/model.json");  // at most kDefaultMaxReadBytes
//   core::FileLock lock = core::FileLock::directory("ckpt"); // held until `lock` is destroyed
//   uint32_t crc = core::crc32(text);
//
// Every failure throws core::Error naming the file and the reason (strerror where the system
// gave one). POSIX only (flock, fsync, mkstemp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace cvgnn::core {

// The default limit of read_file: 4 GiB, about 160 million real parameters in a model file
// (~25 bytes of JSON each) and about 75 million in a training checkpoint (the model and Adam's
// two moments); callers that know a tighter bound pass it. The limit is there so that a
// mistaken or hostile path (a huge file) fails at once instead of filling memory.
inline constexpr std::size_t kDefaultMaxReadBytes = std::size_t(4) << 30;

// Writes `contents` to `path` so that a reader (or a crash at any moment) sees either the old
// file or the whole new one: a temporary file with a unique name in the same directory
// (mkstemp), written in full and fsync'ed, renamed over `path`, then the directory fsync'ed.
// A new file gets mode 0666 less the umask; a replaced file keeps its mode. Refused (core::Error):
// an empty path, and a destination that exists and is not a regular file (a directory, a device
// such as /dev/full, a FIFO, a socket); a symbolic link to a regular file is replaced by the file.
void write_file_atomically(const std::string& path, std::string_view contents);

// Removes the temporary files an interrupted write_file_atomically of `path` left beside it
// (regular files named exactly ".<name>.tmp." and six letters or digits) and returns their
// paths. The caller must hold the lock of `path` (FileLock::output, or a lock of its
// directory), so that no other writer can be using them.
std::vector<std::string> remove_stale_temporaries(const std::string& path);

// The whole content of the regular file `path`. Refused (core::Error naming the file): a file
// that cannot be opened, is not a regular file (a FIFO, a device such as /dev/zero, a directory;
// checked before any read, and the open never blocks), or is larger than `max_bytes`.
std::string read_file(const std::string& path, std::size_t max_bytes = kDefaultMaxReadBytes);

// An exclusive, non-blocking advisory lock (flock) on a lock file, held for the object's
// lifetime, so that two cvgnn processes never write the same checkpoint directory or output at
// once. A second holder, in this process or another, gets core::Error "<what> is in use by
// another cvgnn process (pid N)". The lock file holds the holder's pid and is removed on release
// (safely: a holder checks that the file it locked is still the one at the path). A lock path
// that is a symbolic link, a hard link (more than one link) or not a regular file is refused
// and never written through.
class FileLock {
 public:
  // Locks `lock_path` (created if missing), reporting conflicts as `what`.
  FileLock(std::string lock_path, std::string what);
  // A lock on directory `dir` (created if missing): `dir`/.lock.
  static FileLock directory(const std::string& dir);
  // A lock on output file `path`: `path`.lock beside it (its directory must exist).
  static FileLock output(const std::string& path);

  FileLock(FileLock&& other) noexcept;
  FileLock& operator=(FileLock&& other) noexcept;
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock();

  const std::string& path() const { return path_; }

 private:
  void release() noexcept;
  std::string path_;
  int fd_ = -1;
};

// CRC-32 (zlib's, the one of gzip and PNG) of `size` bytes at `data`, continuing from
// `previous` (0 to start): crc32(ab) == crc32(b, crc32(a)).
uint32_t crc32(const void* data, std::size_t size, uint32_t previous = 0);
inline uint32_t crc32(std::string_view bytes, uint32_t previous = 0) {
  return crc32(bytes.data(), bytes.size(), previous);
}
// The CRC-32 of the first `bytes` bytes of file `path` (core::Error if it is shorter).
uint32_t crc32_of_file(const std::string& path, std::uint64_t bytes);
// Eight lower-case hex digits.
std::string crc32_hex(uint32_t crc);

}  // namespace cvgnn::core
