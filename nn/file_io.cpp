#include "cvgnn/nn/file_io.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cvgnn/core/error.h"

namespace cvgnn::nn {

void write_file_atomically(const std::string& path, const std::string& contents) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw core::Error("cannot open " + tmp + " for writing");
    out << contents;
    out.flush();
    if (!out) throw core::Error("writing " + tmp + " failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw core::Error("cannot rename " + tmp + " to " + path);
  }
}

std::string read_file(const std::string& path, int64_t max_bytes) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) throw core::Error("cannot open " + path);
  if (!std::filesystem::is_regular_file(status))
    throw core::Error(path + " is not a regular file");
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) throw core::Error("cannot read the size of " + path);
  if (static_cast<int64_t>(size) > max_bytes)
    throw core::Error(path + " has " + std::to_string(size) + " bytes, more than the limit of " +
                      std::to_string(max_bytes));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw core::Error("cannot open " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace cvgnn::nn
