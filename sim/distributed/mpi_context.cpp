#include "cvgnn/sim/distributed/mpi_context.h"

#include <cstdlib>
#include <limits>

#include "cvgnn/core/error.h"

#ifdef CVGNN_HAVE_MPI
#include <mpi.h>
#endif

namespace cvgnn::sim {

bool mpi_built() {
#ifdef CVGNN_HAVE_MPI
  return true;
#else
  return false;
#endif
}

bool launched_by_mpi() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "PMI_RANK"})
    if (std::getenv(name)) return true;
  return false;
}

void ByteReader::need(std::size_t n) const {
  if (n > bytes_.size() - at_)
    throw core::Error("MPI message: " + std::to_string(n) + " bytes wanted, " +
                      std::to_string(bytes_.size() - at_) + " left (a truncated message)");
}

MpiContext& MpiContext::world() {
  static MpiContext context;
  return context;
}

#ifdef CVGNN_HAVE_MPI

namespace {
void check(int code, const char* what) {
  if (code != MPI_SUCCESS) {
    char text[MPI_MAX_ERROR_STRING];
    int length = 0;
    MPI_Error_string(code, text, &length);
    throw core::Error(std::string("MPI: ") + what + " failed: " + std::string(text, length));
  }
}
int checked_count(std::size_t n) {
  if (n > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw core::Error("MPI: a message of " + std::to_string(n) + " bytes is over 2 GiB");
  return static_cast<int>(n);
}
}  // namespace

MpiContext::MpiContext() {
  if (!launched_by_mpi()) return;
  int already = 0;
  MPI_Initialized(&already);
  if (!already) {
    int provided = 0;
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_MULTIPLE, &provided), "MPI_Init_thread");
    initialised_ = true;
    if (provided < MPI_THREAD_MULTIPLE)
      throw core::Error("MPI: this MPI does not provide MPI_THREAD_MULTIPLE");
  }
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

MpiContext::~MpiContext() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (initialised_ && !finalized) MPI_Finalize();
}

void MpiContext::barrier() const {
  if (size_ > 1) check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
}

void MpiContext::allreduce_sum_ordered(std::span<double> values) const {
  if (size_ == 1) return;
  const int n = checked_count(values.size());
  std::vector<double> all(static_cast<std::size_t>(n) * size_);
  check(MPI_Allgather(values.data(), n, MPI_DOUBLE, all.data(), n, MPI_DOUBLE, MPI_COMM_WORLD),
        "MPI_Allgather");
  count(static_cast<int64_t>(values.size_bytes()) * (size_ - 1), size_ - 1);
  for (int k = 0; k < n; ++k) {
    double sum = all[k];  // rank 0's, then ranks 1, 2, ... in order
    for (int r = 1; r < size_; ++r) sum += all[static_cast<std::size_t>(r) * n + k];
    values[k] = sum;
  }
}

double MpiContext::allreduce_sum(double value) const {
  allreduce_sum_ordered(std::span<double>(&value, 1));
  return value;
}

int64_t MpiContext::allreduce_sum(int64_t value) const {
  if (size_ == 1) return value;
  int64_t out = 0;
  check(MPI_Allreduce(&value, &out, 1, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
  count(sizeof(value), 1);
  return out;
}

int64_t MpiContext::allreduce_max(int64_t value) const {
  if (size_ == 1) return value;
  int64_t out = 0;
  check(MPI_Allreduce(&value, &out, 1, MPI_INT64_T, MPI_MAX, MPI_COMM_WORLD), "MPI_Allreduce");
  count(sizeof(value), 1);
  return out;
}

void MpiContext::broadcast(std::string& bytes, int root) const {
  if (size_ == 1) return;
  uint64_t n = bytes.size();
  check(MPI_Bcast(&n, 1, MPI_UINT64_T, root, MPI_COMM_WORLD), "MPI_Bcast");
  bytes.resize(n);
  check(MPI_Bcast(bytes.data(), checked_count(n), MPI_BYTE, root, MPI_COMM_WORLD), "MPI_Bcast");
  if (rank_ == root) count(static_cast<int64_t>(n + sizeof(n)) * (size_ - 1), 2 * (size_ - 1));
}

std::vector<std::string> MpiContext::allgather(const std::string& bytes) const {
  if (size_ == 1) return {bytes};
  std::vector<int> counts(size_), offsets(size_);
  const int mine = checked_count(bytes.size());
  check(MPI_Allgather(&mine, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD),
        "MPI_Allgather");
  std::size_t total = 0;
  for (int r = 0; r < size_; ++r) {
    offsets[r] = checked_count(total);
    total += static_cast<std::size_t>(counts[r]);
  }
  std::string all(total, '\0');
  check(MPI_Allgatherv(bytes.data(), mine, MPI_BYTE, all.data(), counts.data(), offsets.data(),
                       MPI_BYTE, MPI_COMM_WORLD),
        "MPI_Allgatherv");
  count(static_cast<int64_t>(bytes.size() + sizeof(int)) * (size_ - 1), 2 * (size_ - 1));
  std::vector<std::string> out(size_);
  for (int r = 0; r < size_; ++r) out[r] = all.substr(offsets[r], counts[r]);
  return out;
}

std::vector<std::string> MpiContext::alltoall(const std::vector<std::string>& to_rank) const {
  if (static_cast<int>(to_rank.size()) != size_)
    throw core::Error("MpiContext::alltoall: " + std::to_string(to_rank.size()) + " messages for " +
                      std::to_string(size_) + " ranks");
  if (size_ == 1) return to_rank;
  std::vector<int> send_counts(size_), send_offsets(size_), receive_counts(size_),
      receive_offsets(size_);
  std::string send;
  for (int r = 0; r < size_; ++r) {
    send_offsets[r] = checked_count(send.size());
    send_counts[r] = checked_count(to_rank[r].size());
    send += to_rank[r];
  }
  check(MPI_Alltoall(send_counts.data(), 1, MPI_INT, receive_counts.data(), 1, MPI_INT,
                     MPI_COMM_WORLD),
        "MPI_Alltoall");
  std::size_t total = 0;
  for (int r = 0; r < size_; ++r) {
    receive_offsets[r] = checked_count(total);
    total += static_cast<std::size_t>(receive_counts[r]);
  }
  std::string received(total, '\0');
  check(
      MPI_Alltoallv(send.data(), send_counts.data(), send_offsets.data(), MPI_BYTE, received.data(),
                    receive_counts.data(), receive_offsets.data(), MPI_BYTE, MPI_COMM_WORLD),
      "MPI_Alltoallv");
  int64_t sent = 0, messages = 0;
  for (int r = 0; r < size_; ++r)
    if (r != rank_) {
      sent += send_counts[r] + static_cast<int64_t>(sizeof(int));
      messages += send_counts[r] > 0 ? 2 : 1;
    }
  count(sent, messages);
  std::vector<std::string> out(size_);
  for (int r = 0; r < size_; ++r) out[r] = received.substr(receive_offsets[r], receive_counts[r]);
  return out;
}

void MpiContext::send(int destination, int tag, const std::string& bytes) const {
  check(MPI_Send(bytes.data(), checked_count(bytes.size()), MPI_BYTE, destination, tag,
                 MPI_COMM_WORLD),
        "MPI_Send");
  count(static_cast<int64_t>(bytes.size()), 1);
}

std::string MpiContext::receive(int source, int tag, int* actual_source) const {
  MPI_Status status;
  const int from = source == kAnySource ? MPI_ANY_SOURCE : source;
  check(MPI_Probe(from, tag, MPI_COMM_WORLD, &status), "MPI_Probe");
  int n = 0;
  MPI_Get_count(&status, MPI_BYTE, &n);
  std::string bytes(static_cast<std::size_t>(n), '\0');
  check(MPI_Recv(bytes.data(), n, MPI_BYTE, status.MPI_SOURCE, tag, MPI_COMM_WORLD,
                 MPI_STATUS_IGNORE),
        "MPI_Recv");
  if (actual_source) *actual_source = status.MPI_SOURCE;
  return bytes;
}

void MpiContext::abort(int code) const {
  if (size_ > 1) MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

#else  // one process

MpiContext::MpiContext() = default;
MpiContext::~MpiContext() = default;
void MpiContext::barrier() const {}
void MpiContext::allreduce_sum_ordered(std::span<double>) const {}
double MpiContext::allreduce_sum(double value) const {
  return value;
}
int64_t MpiContext::allreduce_sum(int64_t value) const {
  return value;
}
int64_t MpiContext::allreduce_max(int64_t value) const {
  return value;
}
void MpiContext::broadcast(std::string&, int) const {}
std::vector<std::string> MpiContext::allgather(const std::string& bytes) const {
  return {bytes};
}
std::vector<std::string> MpiContext::alltoall(const std::vector<std::string>& to_rank) const {
  if (to_rank.size() != 1)
    throw core::Error("MpiContext::alltoall: " + std::to_string(to_rank.size()) +
                      " messages for 1 rank");
  return to_rank;
}
void MpiContext::send(int, int, const std::string&) const {
  throw core::Error("MpiContext::send: a world of one rank has no other rank");
}
std::string MpiContext::receive(int, int, int*) const {
  throw core::Error("MpiContext::receive: a world of one rank has no other rank");
}
void MpiContext::abort(int code) const {
  std::exit(code);
}

#endif

}  // namespace cvgnn::sim
