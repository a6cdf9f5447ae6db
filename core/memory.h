// How much memory this process may use, for estimates that refuse work before allocating it
// (the command line's, a Graph's node arrays, the Python API's swarms).
#pragma once

#include <string>

namespace cvgnn::core {

// Physical memory, or a smaller cgroup limit (cgroup v2 memory.max or v1 limit_in_bytes); read
// once. +inf when the system does not say.
double usable_memory_bytes();

// "3.2 GB", "512 KB": three significant digits, decimal units from B to EB.
std::string readable_bytes(double bytes);

}  // namespace cvgnn::core
