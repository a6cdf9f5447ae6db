#include "cvgnn/graph/radius_graph.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::graph {
namespace {

using core::Error;

// Cells are a hair larger than r so that rounding in the cell coordinate can never put two points
// closer than r (by the computed predicate) two cells apart: the margin 2^-20 dwarfs the relative
// rounding error of (x - xmin) / cell at coordinates up to kMaxCell.
constexpr double kCellMargin = 1.0 + 0x1.0p-20;
// Cell coordinates are clamped here; clamping is monotone and 1-Lipschitz, so neighbours stay in
// adjacent cells and only far outliers share a cell.
constexpr double kMaxCell = 0x1.0p26;

// r = +inf is allowed: it connects every pair (what torch_cluster gives for a radius beyond every
// distance).
void check_radius(double r, const char* op) {
  if (!(r > 0.0)) {
    std::ostringstream msg;
    msg << op << ": radius must be positive (or +inf for every pair), got " << r;
    throw Error(msg.str());
  }
}

// xy: interleaved x, y of n points. Rows in messages are offset by `row_offset`.
void check_finite_rows(const double* xy, int64_t n, int64_t row_offset, const char* op) {
  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(xy[2 * i]) || !std::isfinite(xy[2 * i + 1])) {
      std::ostringstream msg;
      msg << op << ": position row " << row_offset + i << " is not finite (" << xy[2 * i] << ", "
          << xy[2 * i + 1] << ")";
      throw Error(msg.str());
    }
  }
}

// |a - b| < r. Squared distances are exact enough and fast for moderate r; for r outside
// [1e-150, 1e150] they would underflow or overflow, so hypot decides there. r = +inf holds for
// every pair of finite points, even those whose distance overflows to +inf.
struct WithinRadius {
  explicit WithinRadius(double radius)
      : r(radius),
        r2(radius * radius),
        moderate(radius >= 1e-150 && radius <= 1e150),
        every_pair(std::isinf(radius)) {}
  bool operator()(const double* a, const double* b) const {
    if (every_pair) return true;
    double dx = a[0] - b[0], dy = a[1] - b[1];
    return moderate ? dx * dx + dy * dy < r2 : std::hypot(dx, dy) < r;
  }
  double r, r2;
  bool moderate, every_pair;
};

// O(n^2) fallback for coordinates so extreme (|x| near 1e308) that cell arithmetic overflows,
// and for r = +inf (every pair; the cell size is then infinite).
void append_all_pairs(const double* xy, int64_t n, int64_t offset, const WithinRadius& within,
                      EdgeList& out) {
  if (within.every_pair) {
    out.src.reserve(out.src.size() + static_cast<size_t>(n * (n - 1)));
    out.dst.reserve(out.dst.size() + static_cast<size_t>(n * (n - 1)));
  }
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < n; ++j)
      if (j != i && within(xy + 2 * i, xy + 2 * j)) {
        out.src.push_back(offset + j);
        out.dst.push_back(offset + i);
      }
}

// Open-addressing map from a cell key to a dense cell id; used when the bounding box holds far
// more cells than points (clusters, outliers), where a dense grid would waste memory and time.
class CellTable {
 public:
  explicit CellTable(int64_t n) {
    size_t capacity = 16;
    while (capacity < 2 * static_cast<size_t>(n)) capacity *= 2;
    keys_.assign(capacity, kEmpty);
    ids_.assign(capacity, -1);
    mask_ = capacity - 1;
  }
  // Id of `key`, inserting it with id `next_id` if absent.
  int64_t insert(int64_t key, int64_t next_id) {
    size_t slot = probe(key);
    if (keys_[slot] == kEmpty) {
      keys_[slot] = key;
      ids_[slot] = next_id;
    }
    return ids_[slot];
  }
  int64_t find(int64_t key) const { return ids_[probe(key)]; }

 private:
  static constexpr int64_t kEmpty = -1;
  size_t probe(int64_t key) const {
    // splitmix64 finaliser: cell keys of neighbouring cells differ in low bits only.
    uint64_t h = static_cast<uint64_t>(key);
    h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ULL;
    h = (h ^ (h >> 27)) * 0x94d049bb133111ebULL;
    h ^= h >> 31;
    size_t slot = h & mask_;
    while (keys_[slot] != kEmpty && keys_[slot] != key) slot = (slot + 1) & mask_;
    return slot;
  }
  std::vector<int64_t> keys_, ids_;
  size_t mask_ = 0;
};

// Scratch arrays reused across calls on the same thread: the simulator builds a graph every
// step, and fresh large allocations cost page faults that dominate the search itself.
struct Workspace {
  std::vector<int64_t> cx, cy, cell_id, cell_start, fill, sorted_index, found_start, degree;
  std::vector<int64_t> found;  // neighbours of each point, in cell order
  std::vector<double> sorted_xy;
};

// Appends the edges among the n points `xy` (already checked finite), with node ids offset by
// `offset`, sorted by (dst, src).
void append_radius_edges(const double* xy, int64_t n, int64_t offset, double r, EdgeList& out) {
  if (n <= 1) return;
  const WithinRadius within(r);
  double xmin = xy[0], xmax = xy[0], ymin = xy[1], ymax = xy[1];
  for (int64_t i = 1; i < n; ++i) {
    xmin = std::min(xmin, xy[2 * i]);
    xmax = std::max(xmax, xy[2 * i]);
    ymin = std::min(ymin, xy[2 * i + 1]);
    ymax = std::max(ymax, xy[2 * i + 1]);
  }
  const double cell = r * kCellMargin;
  const double qx_max = (xmax - xmin) / cell, qy_max = (ymax - ymin) / cell;
  if (!std::isfinite(xmax - xmin) || !std::isfinite(ymax - ymin) || !std::isfinite(cell) ||
      !std::isfinite(qx_max) || !std::isfinite(qy_max)) {
    append_all_pairs(xy, n, offset, within, out);
    return;
  }
  auto cell_coord = [](double q) { return static_cast<int64_t>(std::min(q, kMaxCell)); };
  const int64_t gx = cell_coord(qx_max) + 1, gy = cell_coord(qy_max) + 1;
  const bool dense = gx * gy <= 2 * n + 64;

  // A reference, so the parallel blocks below use this thread's workspace, not their own.
  thread_local Workspace workspace;
  Workspace& w = workspace;
  w.cx.resize(n);
  w.cy.resize(n);
  w.cell_id.resize(n);
  for (int64_t i = 0; i < n; ++i) {
    w.cx[i] = cell_coord((xy[2 * i] - xmin) / cell);
    w.cy[i] = cell_coord((xy[2 * i + 1] - ymin) / cell);
  }
  auto key_of = [gx](int64_t x, int64_t y) { return y * gx + x; };
  int64_t num_cells = 0;
  CellTable table(dense ? 0 : n);
  if (dense) {
    num_cells = gx * gy;
    for (int64_t i = 0; i < n; ++i) w.cell_id[i] = key_of(w.cx[i], w.cy[i]);
  } else {
    for (int64_t i = 0; i < n; ++i) {
      w.cell_id[i] = table.insert(key_of(w.cx[i], w.cy[i]), num_cells);
      if (w.cell_id[i] == num_cells) ++num_cells;
    }
  }

  // Counting sort by cell (stable, so each cell lists its points in index order), with the
  // coordinates copied into cell order so the inner loop reads contiguous memory.
  w.cell_start.assign(num_cells + 1, 0);
  for (int64_t i = 0; i < n; ++i) ++w.cell_start[w.cell_id[i] + 1];
  for (int64_t c = 0; c < num_cells; ++c) w.cell_start[c + 1] += w.cell_start[c];
  w.fill.assign(w.cell_start.begin(), w.cell_start.end() - 1);
  w.sorted_index.resize(n);
  w.sorted_xy.resize(2 * n);
  for (int64_t i = 0; i < n; ++i) {
    int64_t slot = w.fill[w.cell_id[i]]++;
    w.sorted_index[slot] = i;
    w.sorted_xy[2 * slot] = xy[2 * i];
    w.sorted_xy[2 * slot + 1] = xy[2 * i + 1];
  }

  // Search in cell order (neighbouring cells' points are then close in memory), collecting each
  // point's neighbours; then place them at the point's position in (dst, src) order. In the
  // dense grid the three cells of a row are consecutive in cell order, so each row is one
  // contiguous run of candidates; the predicate is applied without a branch.
  // Points in cell order run in fixed blocks on the library's pool: each block collects its
  // points' neighbours in its own list (found_start relative to it), and the lists are joined
  // in block order, which is the serial order.
  auto search = [&](int64_t s_begin, int64_t s_end, std::vector<int64_t>& list) {
    int64_t found = 0;
    auto scan = [&](int64_t self, const double* p, int64_t first, int64_t last) {
      if (static_cast<int64_t>(list.size()) < found + (last - first))
        list.resize(std::max<int64_t>(2 * list.size(), found + (last - first)));
      int64_t* out_slot = list.data();
      const int64_t* index = w.sorted_index.data();
      const double* q = w.sorted_xy.data();
      for (int64_t t = first; t < last; ++t) {
        out_slot[found] = index[t];
        found += static_cast<int64_t>(within(p, q + 2 * t) & (t != self));
      }
    };
    for (int64_t s = s_begin; s < s_end; ++s) {
      const int64_t i = w.sorted_index[s];
      const double* p = w.sorted_xy.data() + 2 * s;
      w.found_start[s] = found;
      const int64_t y_end = std::min(w.cy[i] + 1, gy - 1), x_end = std::min(w.cx[i] + 1, gx - 1);
      const int64_t x_begin = std::max<int64_t>(w.cx[i] - 1, 0);
      for (int64_t y = std::max<int64_t>(w.cy[i] - 1, 0); y <= y_end; ++y) {
        if (dense) {
          scan(s, p, w.cell_start[key_of(x_begin, y)], w.cell_start[key_of(x_end, y) + 1]);
          continue;
        }
        for (int64_t x = x_begin; x <= x_end; ++x) {
          const int64_t c = table.find(key_of(x, y));
          if (c >= 0) scan(s, p, w.cell_start[c], w.cell_start[c + 1]);
        }
      }
      w.degree[i] = found - w.found_start[s];
    }
    return found;
  };
  w.found_start.resize(n + 1);
  w.degree.resize(n);
  constexpr int64_t kPointsPerBlock = 4096;
  const int64_t blocks = core::block_count(n, kPointsPerBlock);
  int64_t found = 0;
  if (blocks == 1) {
    found = search(0, n, w.found);
  } else {
    std::vector<std::vector<int64_t>> lists(static_cast<size_t>(blocks));
    std::vector<int64_t> counts(static_cast<size_t>(blocks));
    core::parallel_for_blocks(n, kPointsPerBlock, [&](int64_t b, int64_t begin, int64_t end) {
      counts[size_t(b)] = search(begin, end, lists[size_t(b)]);
    });
    for (int64_t b = 0; b < blocks; ++b) found += counts[size_t(b)];
    if (static_cast<int64_t>(w.found.size()) < found) w.found.resize(found);
    int64_t at = 0;
    for (int64_t b = 0; b < blocks; ++b) {
      for (int64_t s = b * kPointsPerBlock, end = std::min(n, s + kPointsPerBlock); s < end; ++s)
        w.found_start[s] += at;
      std::copy_n(lists[size_t(b)].data(), counts[size_t(b)], w.found.data() + at);
      at += counts[size_t(b)];
    }
  }
  w.found_start[n] = found;

  // Transpose into (dst, src) order without sorting: the relation is symmetric (the predicate
  // is exactly symmetric in a and b), so walking sources j in ascending order and appending j to
  // each neighbour's bucket fills every bucket already sorted.
  const size_t base = out.src.size();
  out.src.resize(base + found);
  out.dst.resize(base + found);
  int64_t running = static_cast<int64_t>(base);
  for (int64_t i = 0; i < n; ++i) {
    std::fill(out.dst.data() + running, out.dst.data() + running + w.degree[i], offset + i);
    const int64_t d = w.degree[i];
    w.degree[i] = running;  // now the next free slot of bucket i
    running += d;
  }
  w.fill.resize(n);  // reused as slot_of: original index -> cell-order slot
  for (int64_t s = 0; s < n; ++s) w.fill[w.sorted_index[s]] = s;
  for (int64_t j = 0; j < n; ++j) {
    const int64_t s = w.fill[j];
    for (int64_t k = w.found_start[s]; k < w.found_start[s + 1]; ++k)
      out.src[w.degree[w.found[k]]++] = offset + j;
  }
}

std::vector<double> positions_xy(const core::Tensor<double>& positions, const char* op) {
  if (positions.rank() != 2 || positions.dim(1) != 2)
    throw Error(std::string(op) + ": positions must have shape [N, 2], got " +
                positions.shape().to_string());
  return std::vector<double>(positions.data(), positions.data() + positions.numel());
}

std::vector<double> positions_xy(const core::Tensor<float>& positions, const char* op) {
  if (positions.rank() != 2 || positions.dim(1) != 2)
    throw Error(std::string(op) + ": positions must have shape [N, 2], got " +
                positions.shape().to_string());
  return std::vector<double>(positions.data(), positions.data() + positions.numel());
}

void single(const double* xy, int64_t n, double r, EdgeList& out) {
  constexpr const char* op = "radius_graph";
  check_radius(r, op);
  check_finite_rows(xy, n, 0, op);
  out.src.clear();
  out.dst.clear();
  append_radius_edges(xy, n, 0, r, out);
}

EdgeList single(const double* xy, int64_t n, double r) {
  EdgeList out;
  single(xy, n, r, out);
  return out;
}

EdgeList batched(const std::vector<double>& xy, const std::vector<int64_t>& ptr, double r) {
  constexpr const char* op = "radius_graph (batched)";
  check_radius(r, op);
  const int64_t n = static_cast<int64_t>(xy.size() / 2);
  if (ptr.empty() || ptr.front() != 0 || ptr.back() != n)
    throw Error(std::string(op) + ": ptr must start at 0 and end at the number of rows " +
                std::to_string(n) + (ptr.empty() ? " (ptr is empty)" : ""));
  for (size_t b = 0; b + 1 < ptr.size(); ++b)
    if (ptr[b + 1] < ptr[b])
      throw Error(std::string(op) + ": ptr decreases at graph " + std::to_string(b) + " (" +
                  std::to_string(ptr[b]) + " -> " + std::to_string(ptr[b + 1]) + ")");
  check_finite_rows(xy.data(), n, 0, op);
  EdgeList out;
  for (size_t b = 0; b + 1 < ptr.size(); ++b)
    append_radius_edges(xy.data() + 2 * ptr[b], ptr[b + 1] - ptr[b], ptr[b], r, out);
  return out;
}

}  // namespace

EdgeList radius_graph(const core::Tensor<double>& positions, double r) {
  if (positions.rank() != 2 || positions.dim(1) != 2)
    throw Error("radius_graph: positions must have shape [N, 2], got " +
                positions.shape().to_string());
  return single(positions.data(), positions.dim(0), r);
}

EdgeList radius_graph(const core::Tensor<float>& positions, double r) {
  std::vector<double> xy = positions_xy(positions, "radius_graph");
  return single(xy.data(), static_cast<int64_t>(xy.size() / 2), r);
}

void radius_graph(std::span<const std::complex<double>> points, double r, EdgeList& out) {
  single(reinterpret_cast<const double*>(points.data()), static_cast<int64_t>(points.size()), r,
         out);
}

EdgeList radius_graph(std::span<const std::complex<double>> points, double r) {
  // std::complex<double> is laid out as double[2] (real, imag), guaranteed by the standard.
  return single(reinterpret_cast<const double*>(points.data()), static_cast<int64_t>(points.size()),
                r);
}

EdgeList radius_graph(const core::Tensor<double>& positions, const std::vector<int64_t>& ptr,
                      double r) {
  return batched(positions_xy(positions, "radius_graph (batched)"), ptr, r);
}

EdgeList radius_graph(const core::Tensor<float>& positions, const std::vector<int64_t>& ptr,
                      double r) {
  return batched(positions_xy(positions, "radius_graph (batched)"), ptr, r);
}

void detail::stable_key_order(const int64_t* key, int64_t count, int64_t n,
                              std::vector<int64_t>& ptr, std::vector<int64_t>& order) {
  int64_t descents = 0;  // branch-free, so the check vectorises
  for (int64_t i = 1; i < count; ++i) descents += key[i] < key[i - 1];
  ptr.resize(size_t(n) + 1);
  order.clear();
  if (descents == 0) {
    // ptr[v] = the number of keys below v. Sorted, key v's last position + 1 is that count for
    // v + 1: stores only, branch-free (counting increments would chain on one counter through
    // each run of equal keys, and a search mispredicts at every run's end); then a running
    // maximum carries the count over keys that do not occur.
    int64_t* p = ptr.data();
    std::fill(p, p + n + 1, int64_t(0));
    for (int64_t i = 0; i < count; ++i) p[key[i] + 1] = i + 1;
    for (int64_t v = 1; v <= n; ++v) p[v] = std::max(p[v], p[v - 1]);
    return;
  }
  std::fill(ptr.begin(), ptr.end(), int64_t(0));
  for (int64_t i = 0; i < count; ++i) ++ptr[size_t(key[i]) + 1];
  for (int64_t i = 0; i < n; ++i) ptr[size_t(i) + 1] += ptr[size_t(i)];
  order.resize(size_t(count));
  std::vector<int64_t> next(ptr.begin(), ptr.end() - 1);
  for (int64_t i = 0; i < count; ++i) order[size_t(next[size_t(key[i])]++)] = i;
}

IncomingEdges incoming_edges(const EdgeList& edges, int64_t num_nodes, const char* nodes) {
  const int64_t e = edges.size();
  if (int64_t(edges.src.size()) != e)
    throw core::Error("incoming_edges: " + std::to_string(edges.src.size()) + " sources for " +
                      std::to_string(e) + " destinations");
  for (int64_t k = 0; k < e; ++k) {
    const int64_t i = edges.dst[size_t(k)], j = edges.src[size_t(k)];
    if (i < 0 || i >= num_nodes || j < 0 || j >= num_nodes)
      throw core::Error("edge " + std::to_string(k) + " (" + std::to_string(j) + " -> " +
                        std::to_string(i) + ") is out of range for " + std::to_string(num_nodes) +
                        " " + nodes);
  }
  IncomingEdges in;
  detail::stable_key_order(edges.dst.data(), e, num_nodes, in.ptr, in.order);
  return in;
}

}  // namespace cvgnn::graph
