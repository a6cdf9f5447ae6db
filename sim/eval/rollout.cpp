#include "cvgnn/sim/eval/rollout.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/env/frames.h"

namespace cvgnn::sim {
namespace {

// Writes the global accelerations for the swarm at one step into u, and how many agents were
// clipped into `saturated`.
using Actor = std::function<void(const Swarm&, const Observation&, std::vector<cdouble>& u,
                                 int64_t& saturated)>;

// The closest pair is within the communication graph whenever that has an edge (it holds every
// pair closer than R); only an edgeless swarm needs the general search.
double closest_pair(const SwarmState& s, const graph::EdgeList& comm) {
  return comm.size() > 0 ? min_edge_length(s.positions, comm) : min_pairwise_distance(s.positions);
}

// The velocity variance of the state after `step`; when it overflows, an error naming the agent
// with the largest velocity.
double checked_variance(const SwarmState& s, int64_t step, uint64_t seed) {
  const double variance = velocity_variance(s.velocities);
  if (std::isfinite(variance)) return variance;
  int64_t fastest = 0;
  for (int64_t i = 1; i < s.size(); ++i)
    if (std::abs(s.velocities[i]) > std::abs(s.velocities[fastest])) fastest = i;
  std::ostringstream msg;
  msg << "rollout (seed " << seed << "): the velocity variance "
      << (step == 0 ? "at the reset" : "after step " + std::to_string(step))
      << " is not finite: agent " << fastest << " has velocity " << s.velocities[fastest]
      << ", too large to square in double precision (reduce the reset velocity range vmax)";
  throw core::Error(msg.str());
}

RolloutResult run(const SwarmConfig& config, uint64_t seed, const Actor& act,
                  const RolloutOptions& options) {
  if (options.steps < 0)
    throw core::Error("rollout: steps = " + std::to_string(options.steps) + " is negative");
  Swarm swarm(config);
  swarm.reset(seed);
  RolloutResult result;
  result.seed = seed;
  result.reset_attempts = swarm.reset_attempts();
  const size_t steps = options.record_series ? static_cast<size_t>(options.steps) : 0;
  result.velocity_variance.reserve(steps);
  result.components.reserve(steps);
  result.near_collisions.reserve(steps);
  result.saturated.reserve(steps);
  if (options.record_trajectory) result.trajectory.states.push_back(swarm.state());
  if (options.on_state) options.on_state(0, swarm.state());
  result.final_variance = checked_variance(swarm.state(), 0, seed);

  Observation obs = observe(swarm.state(), config, 0);
  result.reset_components = component_stats(swarm.state().velocities, obs.edges);
  std::vector<cdouble> u;
  // Summed in step order, as episode_cost(velocity_variance) does.
  double cost = 0.0;
  for (int64_t t = 0; t < options.steps; ++t) {
    int64_t saturated = 0;
    act(swarm, obs, u, saturated);
    swarm.step(u);
    // The next step's observation doubles as this step's graph metrics.
    observe(swarm.state(), config, t + 1, obs);
    const SwarmState& s = swarm.state();
    const double variance = checked_variance(s, t + 1, seed);
    cost += variance;
    if (!std::isfinite(cost))
      throw core::Error("rollout (seed " + std::to_string(seed) +
                        "): the episode cost overflows at step " + std::to_string(t + 1));
    result.final_variance = variance;
    result.total_near_collisions += obs.near_collisions;
    if (options.record_series) {
      result.velocity_variance.push_back(variance);
      if (options.record_min_distance) result.min_distance.push_back(closest_pair(s, obs.edges));
      result.components.push_back(connected_components(s.size(), obs.edges));
      result.near_collisions.push_back(obs.near_collisions);
      result.saturated.push_back(saturated);
    }
    if (options.record_trajectory) {
      result.trajectory.states.push_back(s);
      result.trajectory.actions.push_back(u);
    }
    if (options.on_state) options.on_state(t + 1, s);
  }
  result.cost = cost;
  result.final_components = component_stats(swarm.state().velocities, obs.edges);
  return result;
}

}  // namespace

RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const Policy& policy,
                      const RolloutOptions& options) {
  if (!policy) throw core::Error("rollout: empty policy");
  Actor act = [&](const Swarm& swarm, const Observation& obs, std::vector<cdouble>& u,
                  int64_t& saturated) {
    const std::vector<cdouble> local = policy(obs);
    const int64_t n = swarm.num_agents();
    if (static_cast<int64_t>(local.size()) != n)
      throw core::Error("rollout: the policy returned " + std::to_string(local.size()) +
                        " actions for " + std::to_string(n) + " agents at step " +
                        std::to_string(obs.step) + " (seed " + std::to_string(seed) + ")");
    for (int64_t i = 0; i < n; ++i)
      if (!std::isfinite(local[i].real()) || !std::isfinite(local[i].imag())) {
        std::ostringstream msg;
        msg << "rollout: the policy output for agent " << i << " at step " << obs.step
            << " is not finite " << local[i] << " (seed " << seed << ")";
        throw core::Error(msg.str());
      }
    u = to_global_frame(local, swarm.state().thetas);
    if (options.clip_policy_actions)
      for (cdouble& a : u) {
        if (std::abs(a) > config.u_max) ++saturated;
        a = clip_norm(a, config.u_max);
      }
  };
  return run(config, seed, act, options);
}

RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const NominalController& controller,
                      const RolloutOptions& options) {
  NominalActions a;
  Actor act = [&](const Swarm& swarm, const Observation& obs, std::vector<cdouble>& u,
                  int64_t& saturated) {
    controller.compute(swarm.state(), &obs.edges, a);
    saturated = a.saturated;
    u.swap(a.global);  // a.global's buffer comes back next step
  };
  return run(config, seed, act, options);
}

// ---- TrajectoryCsvWriter ------------------------------------------------------------------------

namespace {
std::atomic<uint64_t> g_temp_files{0};
std::string errno_text() {
  return std::strerror(errno);
}
}  // namespace

TrajectoryCsvWriter::TrajectoryCsvWriter(std::string path, double dt)
    : path_(std::move(path)), dt_(dt) {
  if (path_.empty()) throw core::Error("trajectory CSV: the path is empty");
  struct stat st;
  if (::stat(path_.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
    throw core::Error(path_ + ": exists and is not a regular file; refusing to replace it");
  for (;;) {
    temp_path_ = path_ + ".tmp." + std::to_string(::getpid()) + "." +
                 std::to_string(g_temp_files.fetch_add(1));
    const int fd = ::open(temp_path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      file_ = ::fdopen(fd, "w");
      if (!file_) {
        const int saved = errno;
        ::close(fd);
        ::unlink(temp_path_.c_str());
        errno = saved;
        fail("cannot open");
      }
      break;
    }
    if (errno != EEXIST) {
      const std::string temp = temp_path_;
      temp_path_.clear();  // nothing to remove
      throw core::Error("cannot create " + temp + " (for " + path_ + "): " + errno_text());
    }
  }
  std::setvbuf(file_, nullptr, _IOFBF, 1 << 20);
  static constexpr char kHeader[] = "step,time,agent,x,y,vx,vy,theta\n";
  if (std::fputs(kHeader, file_) < 0) fail("write failed");
}

TrajectoryCsvWriter::~TrajectoryCsvWriter() {
  if (file_) std::fclose(file_);
  if (!committed_ && !temp_path_.empty()) ::unlink(temp_path_.c_str());
}

void TrajectoryCsvWriter::fail(const std::string& what) {
  throw core::Error(temp_path_ + " (for " + path_ + "): " + what + ": " + errno_text());
}

void TrajectoryCsvWriter::write(int64_t step, const SwarmState& s) {
  if (!file_) throw core::Error(path_ + ": the trajectory was already committed");
  std::ostringstream rows;
  rows << std::setprecision(10);
  for (int64_t i = 0; i < s.size(); ++i)
    rows << step << ',' << double(step) * dt_ << ',' << i << ',' << s.positions[i].real() << ','
         << s.positions[i].imag() << ',' << s.velocities[i].real() << ',' << s.velocities[i].imag()
         << ',' << s.thetas[i] << '\n';
  row_buffer_ = std::move(rows).str();
  if (std::fwrite(row_buffer_.data(), 1, row_buffer_.size(), file_) != row_buffer_.size())
    fail("write failed");
}

std::function<void(int64_t, const SwarmState&)> TrajectoryCsvWriter::callback() {
  return [this](int64_t step, const SwarmState& s) { write(step, s); };
}

void TrajectoryCsvWriter::commit() {
  if (!file_) throw core::Error(path_ + ": the trajectory was already committed");
  if (std::fflush(file_) != 0) fail("write failed");
  if (::fsync(::fileno(file_)) != 0) fail("fsync failed");
  std::FILE* f = file_;
  file_ = nullptr;
  if (std::fclose(f) != 0) fail("close failed");
  struct stat st;
  if (::stat(path_.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
    throw core::Error(path_ + ": exists and is not a regular file; refusing to replace it");
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) fail("rename failed");
  committed_ = true;
  // The rename is durable once the directory is on disk too.
  // (a path, not a string assignment: GCC 12 warns falsely on `dir = "."`, its bug 105651)
  std::filesystem::path dir = std::filesystem::path(path_).parent_path();
  if (dir.empty()) dir = std::filesystem::path(".");
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

EvaluationSummary summarize(const std::vector<RolloutResult>& results) {
  EvaluationSummary out;
  out.episodes = static_cast<int64_t>(results.size());
  std::vector<std::vector<double>> series;
  std::vector<double> costs, finals, floors, components, isolated, components_final, final_floors;
  for (const RolloutResult& r : results) {
    series.push_back(r.velocity_variance);
    costs.push_back(r.cost);
    if (!r.velocity_variance.empty()) finals.push_back(r.velocity_variance.back());
    out.near_collisions += r.total_near_collisions;
    if (r.reset_components) {
      floors.push_back(r.reset_components->floor);
      components.push_back(static_cast<double>(r.reset_components->components));
      isolated.push_back(static_cast<double>(r.reset_components->isolated));
    }
    if (!r.components.empty()) components_final.push_back(static_cast<double>(r.components.back()));
    if (r.final_components) final_floors.push_back(r.final_components->floor);
  }
  out.variance = summarize_series(series);
  out.cost = mean_std(costs);
  out.final_variance = mean_std(finals);
  if (!results.empty() && floors.size() == results.size())
    out.reset_components =
        ResetComponentsSummary{mean_std(floors), mean_std(components), mean_std(isolated)};
  if (!results.empty() && components_final.size() == results.size())
    out.components_final = mean_std(components_final);
  if (!results.empty() && final_floors.size() == results.size())
    out.component_floor_final = mean_std(final_floors);
  return out;
}

}  // namespace cvgnn::sim
