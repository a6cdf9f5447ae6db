// Reading and writing whole files safely.
#pragma once

#include <cstdint>
#include <string>

namespace cvgnn::nn {

// Writes `contents` to `path` through a temporary file in the same directory and a rename, so
// a reader never sees a half-written file.
void write_file_atomically(const std::string& path, const std::string& contents);
// Reads a regular file of at most max_bytes; throws core::Error naming the file otherwise.
std::string read_file(const std::string& path, int64_t max_bytes = int64_t(1) << 30);

}  // namespace cvgnn::nn
