// MpiContext: the few collective and point-to-point operations the distributed sweep, the
// data-parallel trainer and the domain-decomposed swarm need, over MPI_COMM_WORLD. No public
// header includes mpi.h. Built without MPI (CVGNN_MPI=OFF), or run without an MPI launcher, it is
// a world of one rank and every operation is the identity, so the same code runs as one process.
//
// Reductions are deterministic: allreduce_sum_ordered gathers every rank's contribution and adds
// them in rank order 0, 1, ..., K-1 on every rank (as PyTorch DDP and Horovod fix their bucket
// order), so the result has the same bits on every rank and in every run, whatever reduction tree
// the MPI implementation would choose.
#pragma once

#include <atomic>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

namespace cvgnn::sim {

// Whether this library was built with MPI.
bool mpi_built();
// Whether the process was started by an MPI launcher (mpirun, mpiexec, srun): one of
// OMPI_COMM_WORLD_SIZE, PMI_SIZE, PMIX_RANK or PMI_RANK is set.
bool launched_by_mpi();

class MpiContext {
 public:
  // The world communicator. The first call initialises MPI (MPI_THREAD_MULTIPLE: the sweep's
  // job server runs in a thread) when the library was built with MPI and the process was
  // launched by mpirun; MPI is finalised at exit. Otherwise a world of one rank.
  static MpiContext& world();

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }
  bool distributed() const { return size_ > 1; }

  void barrier() const;
  // values <- sum over ranks, added in rank order (same bits on every rank).
  void allreduce_sum_ordered(std::span<double> values) const;
  double allreduce_sum(double value) const;
  int64_t allreduce_sum(int64_t value) const;
  int64_t allreduce_max(int64_t value) const;
  // bytes on `root` to every rank.
  void broadcast(std::string& bytes, int root = 0) const;
  // Each rank's bytes, on every rank, in rank order.
  std::vector<std::string> allgather(const std::string& bytes) const;
  // to_rank[r] goes to rank r; returns what each rank sent to this one (from_rank[r]).
  std::vector<std::string> alltoall(const std::vector<std::string>& to_rank) const;
  // Point to point (tags < 32768).
  void send(int destination, int tag, const std::string& bytes) const;
  std::string receive(int source, int tag, int* actual_source = nullptr) const;
  static constexpr int kAnySource = -1;

  // Ends every rank with `code` (after an error on one rank the others would wait forever).
  [[noreturn]] void abort(int code) const;

  // Payload bytes this rank has sent since the last reset_counters (allgather and broadcast
  // count what leaves this rank once per receiving rank; alltoall the bytes to other ranks).
  int64_t bytes_sent() const { return bytes_sent_; }
  int64_t messages_sent() const { return messages_sent_; }
  void reset_counters() {
    bytes_sent_ = 0;
    messages_sent_ = 0;
  }

  MpiContext(const MpiContext&) = delete;
  MpiContext& operator=(const MpiContext&) = delete;
  ~MpiContext();

 private:
  MpiContext();
  void count(int64_t bytes, int64_t messages) const {
    bytes_sent_ += bytes;
    messages_sent_ += messages;
  }
  int rank_ = 0, size_ = 1;
  [[maybe_unused]] bool initialised_ = false;  // read only in builds with MPI
  mutable std::atomic<int64_t> bytes_sent_{0}, messages_sent_{0};
};

// Byte packing for messages: trivially copyable values appended to and read from strings.
class ByteWriter {
 public:
  template <class T>
  void put(const T& value) {
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  template <class T>
  void put_span(std::span<const T> values) {
    put<uint64_t>(values.size());
    bytes_.append(reinterpret_cast<const char*>(values.data()), values.size_bytes());
  }
  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

class ByteReader {
 public:
  explicit ByteReader(const std::string& bytes) : bytes_(bytes) {}
  template <class T>
  T get() {
    T value;
    need(sizeof(T));
    std::memcpy(&value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return value;
  }
  template <class T>
  std::vector<T> get_vector() {
    const auto n = get<uint64_t>();
    need(n * sizeof(T));
    std::vector<T> out(n);
    std::memcpy(out.data(), bytes_.data() + at_, n * sizeof(T));
    at_ += n * sizeof(T);
    return out;
  }
  bool done() const { return at_ == bytes_.size(); }

 private:
  void need(std::size_t n) const;
  const std::string& bytes_;
  std::size_t at_ = 0;
};

}  // namespace cvgnn::sim
