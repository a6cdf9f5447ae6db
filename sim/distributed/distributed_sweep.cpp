#include "cvgnn/sim/distributed/distributed_sweep.h"

#include "cvgnn/core/error.h"

namespace cvgnn::sim {
namespace {

constexpr int kRequestTag = 7101;  // worker -> rank 0: "next" or "done"
constexpr int kReplyTag = 7102;    // rank 0 -> worker: the job index

class MpiJobSource final : public SweepJobSource {
 public:
  explicit MpiJobSource(const MpiContext& context) : context_(context) {
    if (context_.is_root() && context_.size() > 1) server_ = std::thread([this] { serve(); });
  }
  ~MpiJobSource() override {
    if (server_.joinable()) server_.join();
  }

  std::size_t next(std::size_t count) override {
    std::size_t k;
    if (context_.is_root()) {
      k = take(count);
    } else {
      // One request in flight per rank: its reply is then the only message with the reply tag.
      std::lock_guard<std::mutex> lock(request_mutex_);
      ByteWriter request;
      request.put<uint8_t>(1);
      request.put<uint64_t>(count);
      context_.send(0, kRequestTag, request.bytes());
      const std::string reply = context_.receive(0, kReplyTag);
      ByteReader in(reply);
      k = in.get<uint64_t>();
    }
    if (k < count) ++taken_;
    return k;
  }

  bool finish_training() override {
    if (context_.is_root()) {
      if (server_.joinable()) server_.join();
      return true;
    }
    ByteWriter done;
    done.put<uint8_t>(0);
    done.put<uint64_t>(0);
    context_.send(0, kRequestTag, done.bytes());
    return false;
  }

  int64_t jobs_taken() const override { return taken_; }

 private:
  std::size_t take(std::size_t count) {
    std::size_t k = next_.load();
    while (k < count && !next_.compare_exchange_weak(k, k + 1)) {
    }
    return std::min(k, count);
  }

  // Answers requests until every other rank has said it is done.
  void serve() {
    int done = 0;
    while (done < context_.size() - 1) {
      int from = 0;
      const std::string message = context_.receive(MpiContext::kAnySource, kRequestTag, &from);
      ByteReader in(message);
      const auto kind = in.get<uint8_t>();
      const auto count = in.get<uint64_t>();
      if (kind == 0) {
        ++done;
        continue;
      }
      ByteWriter reply;
      reply.put<uint64_t>(take(count));
      context_.send(from, kReplyTag, reply.bytes());
    }
  }

  const MpiContext& context_;
  std::atomic<std::size_t> next_{0};
  std::atomic<int64_t> taken_{0};
  std::mutex request_mutex_;
  std::thread server_;
};

}  // namespace

std::shared_ptr<SweepJobSource> make_mpi_job_source(const MpiContext& context) {
  return std::make_shared<MpiJobSource>(context);
}

}  // namespace cvgnn::sim
