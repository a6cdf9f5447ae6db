// core/file_io.h: atomic writes that refuse non-regular destinations, bounded reads of regular
// files only (never blocking on a FIFO), exclusive locks between processes, CRC-32.
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "cvgnn/core/error.h"
#include "cvgnn/core/file_io.h"
#include "support/nn_support.h"

using namespace cvgnn;
namespace fs = std::filesystem;

namespace {

// An empty directory in this process's scratch directory (removed at exit).
fs::path scratch(const std::string& name) {
  static const testing::ScratchDirectory root("file_io");
  fs::path p = root / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::vector<std::string> names_in(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_CASE("write_file_atomically writes, replaces and leaves no temporary file", "[file_io]") {
  const fs::path dir = scratch("write");
  const std::string path = (dir / "a.json").string();
  core::write_file_atomically(path, "first");
  CHECK(core::read_file(path) == "first");
  fs::permissions(path, fs::perms(0640));
  const std::string big(1 << 20, 'x');
  core::write_file_atomically(path, big);
  CHECK(core::read_file(path) == big);
  CHECK(fs::status(path).permissions() == fs::perms(0640));  // a replaced file keeps its mode
  core::write_file_atomically(path, "");
  CHECK(core::read_file(path).empty());
  CHECK(names_in(dir) == std::vector<std::string>{"a.json"});
  // A path without a directory part lands in the current directory (relative names work).
  const fs::path cwd = fs::current_path();
  fs::current_path(dir);
  core::write_file_atomically("b.txt", "b");
  fs::current_path(cwd);
  CHECK(core::read_file((dir / "b.txt").string()) == "b");
  fs::remove_all(dir);
}

TEST_CASE("write_file_atomically refuses what it must not replace", "[file_io][errors]") {
  const fs::path dir = scratch("refuse");
  CHECK_THROWS_WITH(core::write_file_atomically("", "x"), Catch::Contains("empty path"));

  const std::string fifo = (dir / "fifo").string();
  REQUIRE(::mkfifo(fifo.c_str(), 0644) == 0);
  CHECK_THROWS_WITH(core::write_file_atomically(fifo, "x"),
                    Catch::Contains(fifo) && Catch::Contains("a FIFO"));
  CHECK(fs::is_fifo(fifo));  // still the FIFO, not replaced by a regular file

  const std::string sub = (dir / "sub").string();
  fs::create_directories(sub);
  CHECK_THROWS_WITH(core::write_file_atomically(sub, "x"), Catch::Contains("a directory"));
  CHECK(fs::is_directory(sub));
  CHECK_THROWS_WITH(core::write_file_atomically(sub + "/", "x"), Catch::Contains("directory"));

  // A character device like /dev/full (1, 7): a node of our own, where the system allows one.
  const std::string device = (dir / "full").string();
  if (::mknod(device.c_str(), S_IFCHR | 0666, makedev(1, 7)) == 0) {
    CHECK_THROWS_WITH(core::write_file_atomically(device, "x"),
                      Catch::Contains("a character device"));
    CHECK(fs::is_character_file(device));
  }
  CHECK_THROWS_WITH(core::write_file_atomically((dir / "missing" / "a.json").string(), "x"),
                    Catch::Contains("temporary file"));
  // No temporary file is left behind by any refusal.
  for (const std::string& name : names_in(dir)) CHECK(name.find(".tmp.") == std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("read_file refuses non-regular and oversized files at once", "[file_io][errors]") {
  const fs::path dir = scratch("read");
  const std::string fifo = (dir / "fifo").string();
  REQUIRE(::mkfifo(fifo.c_str(), 0644) == 0);
  // No writer: a blocking open would wait forever.
  CHECK_THROWS_WITH(core::read_file(fifo), Catch::Contains(fifo) && Catch::Contains("a FIFO"));
  CHECK_THROWS_WITH(core::read_file("/dev/zero"),
                    Catch::Contains("/dev/zero") && Catch::Contains("character device"));
  CHECK_THROWS_WITH(core::read_file(dir.string()), Catch::Contains("a directory"));
  CHECK_THROWS_WITH(core::read_file((dir / "none").string()),
                    Catch::Contains("cannot open") && Catch::Contains("none"));
  CHECK_THROWS_WITH(core::read_file(""), Catch::Contains("empty path"));

  const std::string path = (dir / "f").string();
  core::write_file_atomically(path, std::string(1000, 'a'));
  CHECK(core::read_file(path, 1000).size() == 1000);
  CHECK_THROWS_WITH(core::read_file(path, 999),
                    Catch::Contains(path) && Catch::Contains("limit of 999 bytes"));
  // Files that report size 0 (procfs) are read to their end all the same.
  CHECK(core::read_file("/proc/self/status").find("Pid:") != std::string::npos);
  CHECK_THROWS_WITH(core::read_file("/proc/self/status", 8), Catch::Contains("limit of 8 bytes"));
  fs::remove_all(dir);
}

TEST_CASE("FileLock is exclusive between holders and processes", "[file_io][lock]") {
  const fs::path dir = scratch("lock");
  const std::string ckpt = (dir / "ckpt" / "nested").string();
  {
    core::FileLock lock = core::FileLock::directory(ckpt);  // creates the directory
    CHECK(fs::is_directory(ckpt));
    CHECK(fs::exists(ckpt + "/.lock"));
    CHECK_THROWS_WITH(core::FileLock::directory(ckpt),
                      Catch::Contains("directory " + ckpt) &&
                          Catch::Contains("in use by another cvgnn process (pid " +
                                          std::to_string(::getpid()) + ")"));
    // Another process sees the lock too.
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      int code = 0;
      try {
        core::FileLock other = core::FileLock::directory(ckpt);
      } catch (const core::Error&) {
        code = 3;
      }
      ::_exit(code);
    }
    int status = 0;
    REQUIRE(::waitpid(child, &status, 0) == child);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 3);
    // A moved lock stays held.
    core::FileLock moved = std::move(lock);
    CHECK_THROWS(core::FileLock::directory(ckpt));
  }
  CHECK_FALSE(fs::exists(ckpt + "/.lock"));  // released and removed
  core::FileLock again = core::FileLock::directory(ckpt);

  const std::string out = (dir / "model.json").string();
  {
    core::FileLock lock = core::FileLock::output(out);
    CHECK(lock.path() == out + ".lock");
    CHECK_THROWS_WITH(core::FileLock::output(out), Catch::Contains(out + " is in use"));
  }
  CHECK_NOTHROW(core::FileLock::output(out));
  const std::string plain_file = (dir / "file").string();
  core::write_file_atomically(plain_file, "x");
  CHECK_THROWS_WITH(core::FileLock::directory(plain_file), Catch::Contains("directory"));
  fs::remove_all(dir);
}

TEST_CASE("crc32 is zlib's CRC-32 and continues across pieces", "[file_io][checksum]") {
  CHECK(core::crc32(std::string_view("123456789")) == 0xCBF43926u);  // the standard check value
  CHECK(core::crc32(std::string_view("")) == 0u);
  CHECK(core::crc32_hex(0xCBF43926u) == "cbf43926");
  CHECK(core::crc32_hex(0x1u) == "00000001");
  CVGNN_PROPERTY_GENERATOR(gen, 51);
  const fs::path dir = scratch("crc");
  for (int trial = 0; trial < 50; ++trial) {
    std::string bytes(gen.below(5000), '\0');
    for (char& c : bytes) c = static_cast<char>(gen.below(256));
    const std::size_t cut = bytes.empty() ? 0 : gen.below(bytes.size() + 1);
    const std::string_view all(bytes), head = all.substr(0, cut), tail = all.substr(cut);
    CHECK(core::crc32(tail, core::crc32(head)) == core::crc32(all));
    if (!bytes.empty()) {
      std::string flipped = bytes;
      flipped[gen.below(bytes.size())] ^= static_cast<char>(1 << gen.below(8));
      CHECK(core::crc32(std::string_view(flipped)) != core::crc32(all));  // CRC-32 finds 1-bit flips
    }
    const std::string path = (dir / "f").string();
    core::write_file_atomically(path, bytes);
    CHECK(core::crc32_of_file(path, cut) == core::crc32(head));
    CHECK_THROWS_WITH(core::crc32_of_file(path, bytes.size() + 1), Catch::Contains("shorter"));
  }
  fs::remove_all(dir);
}

TEST_CASE("a lock file that is a hard or symbolic link is refused and never written through",
          "[file_io][lock]") {
  const fs::path dir = scratch("lock_links");
  const std::string precious = (dir / "precious.txt").string();
  core::write_file_atomically(precious, "do not overwrite");
  const fs::path ckpt = dir / "ckpt";
  fs::create_directories(ckpt);

  fs::create_hard_link(precious, ckpt / ".lock");
  CHECK_THROWS_WITH(core::FileLock::directory(ckpt.string()),
                    Catch::Contains((ckpt / ".lock").string()) && Catch::Contains("hard links"));
  CHECK(core::read_file(precious) == "do not overwrite");
  fs::remove(ckpt / ".lock");

  fs::create_symlink(precious, ckpt / ".lock");
  CHECK_THROWS_WITH(core::FileLock::directory(ckpt.string()),
                    Catch::Contains((ckpt / ".lock").string()) && Catch::Contains("symbolic link"));
  CHECK(core::read_file(precious) == "do not overwrite");
  // A dangling link is not followed to create its target either.
  const std::string out = (dir / "model.json").string();
  fs::create_symlink(dir / "created_through_link", out + ".lock");
  CHECK_THROWS_WITH(core::FileLock::output(out), Catch::Contains("symbolic link"));
  CHECK_FALSE(fs::exists(dir / "created_through_link"));

  // An output lock beside a hard link of another file: the same.
  fs::remove(out + ".lock");
  fs::create_hard_link(precious, out + ".lock");
  CHECK_THROWS_WITH(core::FileLock::output(out), Catch::Contains("hard links"));
  CHECK(core::read_file(precious) == "do not overwrite");
  CHECK(fs::hard_link_count(precious) == 2);
  fs::remove_all(dir);
}

TEST_CASE("remove_stale_temporaries removes exactly the temporaries of one destination",
          "[file_io][stale]") {
  const fs::path dir = scratch("stale");
  const std::string path = (dir / "m.json").string();
  core::write_file_atomically(path, "model");
  const std::vector<std::string> stale = {".m.json.tmp.AbC123", ".m.json.tmp.zzzzzz"};
  const std::vector<std::string> kept = {
      ".m.json.tmp.AbC12",       // five characters: not a mkstemp name
      ".m.json.tmp.AbC1234",     // seven
      ".m.json.tmp.AbC-12",      // not a letter or digit
      "m.json.tmp.AbC123",       // no leading dot
      ".other.json.tmp.AbC123",  // another destination
      ".m.json.lock.tmp.AbC123"};
  for (const auto& name : stale) core::write_file_atomically((dir / name).string(), "partial");
  for (const auto& name : kept) core::write_file_atomically((dir / name).string(), "other");
  fs::create_directories(dir / ".m.json.tmp.Dir123");  // a directory is never removed
  const std::vector<std::string> removed = core::remove_stale_temporaries(path);
  CHECK(removed == std::vector<std::string>{(dir / stale[0]).string(), (dir / stale[1]).string()});
  for (const auto& name : stale) CHECK_FALSE(fs::exists(dir / name));
  for (const auto& name : kept) CHECK(fs::exists(dir / name));
  CHECK(fs::is_directory(dir / ".m.json.tmp.Dir123"));
  CHECK(core::read_file(path) == "model");
  CHECK(core::remove_stale_temporaries(path).empty());
  // A destination in the current directory, and one whose directory does not exist.
  const fs::path cwd = fs::current_path();
  fs::current_path(dir);
  core::write_file_atomically(".b.txt.tmp.Q1w2E3", "partial");
  CHECK(core::remove_stale_temporaries("b.txt") == std::vector<std::string>{"./.b.txt.tmp.Q1w2E3"});
  fs::current_path(cwd);
  CHECK(core::remove_stale_temporaries((dir / "missing" / "x.json").string()).empty());
  fs::remove_all(dir);
}
