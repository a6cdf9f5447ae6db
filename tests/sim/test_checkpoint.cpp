// Training checkpoints (sim/train/checkpoint.h): every damaged or inconsistent checkpoint is refused
// with an error naming the file, one trainer per directory, the replay log stays bounded, a run
// killed at any moment resumes to the same weights, and diverging training fails loudly.
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

#include "cvgnn/core/error.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/train/checkpoint.h"
#include "cvgnn/sim/train/dagger.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// The tiny configuration with fewer agents, steps and updates: the kill-and-resume tests train
// it many times.
DaggerConfig small_config(const std::string& arch = "invariant") {
  DaggerConfig c = testing::tiny_dagger_config(arch);
  c.env.num_agents = 12;
  c.steps = 15;
  c.updates_per_episode = 4;
  c.buffer_capacity = 40;
  c.seed = 5;
  return c;
}

// A fresh path in this process's scratch directory (removed at exit).
fs::path scratch(const std::string& name) {
  static const testing::ScratchDirectory root("checkpoint");
  fs::path p = root / name;
  fs::remove_all(p);
  return p;
}

// A checkpoint after 2 of 4 episodes in `dir`.
void make_checkpoint(const fs::path& dir, const DaggerConfig& c = small_config()) {
  fs::remove_all(dir);
  DaggerTrainer trainer(c);
  trainer.train_episodes(2, dir.string());
  REQUIRE(fs::exists(dir / "checkpoint.json"));
}

std::string checkpoint_text(const fs::path& dir) {
  return core::read_file((dir / "checkpoint.json").string());
}
void write_checkpoint_text(const fs::path& dir, const std::string& text) {
  core::write_file_atomically((dir / "checkpoint.json").string(), text);
}

// Edits checkpoint.json's fields and recomputes its checksum, so that the range checks (not
// the checksum) must catch the edit.
void edit_fields(const fs::path& dir, const std::function<void(json&)>& edit) {
  json state = json::parse(checkpoint_text(dir));
  edit(state);
  state.erase("crc32");
  state["crc32"] = core::crc32_hex(core::crc32(state.dump()));
  write_checkpoint_text(dir, state.dump());
}

// The replay log in `dir`, or an empty path.
fs::path buffer_file_if_any(const fs::path& dir) {
  if (!fs::is_directory(dir)) return {};
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().rfind("buffer-", 0) == 0) return e.path();
  return {};
}

fs::path buffer_file(const fs::path& dir) {
  const json state = json::parse(checkpoint_text(dir));
  return dir / state["buffer"]["file"].get<std::string>();
}

// Changes the first digit after `marker` in checkpoint.json's text (d -> d + 1 mod 10).
void change_digit_after(const fs::path& dir, const std::string& marker) {
  std::string text = checkpoint_text(dir);
  std::size_t at = text.find(marker);
  REQUIRE(at != std::string::npos);
  at = text.find_first_of("0123456789", at + marker.size());
  REQUIRE(at != std::string::npos);
  text[at] = static_cast<char>('0' + (text[at] - '0' + 1) % 10);
  write_checkpoint_text(dir, text);
}

// Resuming from `dir` must fail with a core::Error whose message names `named` and contains
// `what`, without a raw JSON library message, and train nothing.
void require_resume_error(const fs::path& dir, const fs::path& named, const std::string& what) {
  DaggerTrainer trainer(small_config());
  try {
    trainer.train(dir.string(), /*resume=*/true);
    FAIL("resume succeeded, expected an error containing \"" << what << "\"");
  } catch (const core::Error& e) {
    const std::string message = e.what();
    INFO(message);
    CHECK(message.find(named.string()) != std::string::npos);
    CHECK(message.find(what) != std::string::npos);
    CHECK(message.find("json.exception") == std::string::npos);
  }
  CHECK(trainer.episodes_done() == 0);
}

// The same for an error that names `file` in `dir`.
void require_resume_fails(const fs::path& dir, const std::string& file, const std::string& what) {
  require_resume_error(dir, dir / file, what);
}

}  // namespace

TEST_CASE("a valid checkpoint passes validation and resumes", "[checkpoint]") {
  const fs::path dir = scratch("valid");
  make_checkpoint(dir);
  const auto valid = validate_checkpoint_json(checkpoint_text(dir), small_config());
  CHECK(valid.checkpoint.episodes_done == 2);
  CHECK(valid.checkpoint.records_logged == 2 * small_config().steps);
  CHECK(valid.checkpoint.adam_steps == 2 * small_config().updates_per_episode);
  CHECK(nn::model_spec<float>(valid.model).width == small_config().width);
  // A checkpoint of another configuration is refused by the validator too.
  auto other = small_config();
  other.seed = 6;
  CHECK_THROWS_WITH(validate_checkpoint_json(checkpoint_text(dir), other),
                    Catch::Contains("different training configuration"));
  DaggerTrainer resumed(small_config());
  resumed.train(dir.string(), true);
  CHECK(resumed.episodes_done() == 4);
  fs::remove_all(dir);
}

TEST_CASE("a changed digit of a weight or an Adam moment is found by the checksum",
          "[checkpoint][integrity]") {
  const fs::path dir = scratch("digit");
  make_checkpoint(dir);
  change_digit_after(dir, "\\\"data\\\": [");  // inside the model's (escaped) JSON
  require_resume_fails(dir, "checkpoint.json", "checksum mismatch");
  make_checkpoint(dir);
  change_digit_after(dir, "\"adam_state\":[[");
  require_resume_fails(dir, "checkpoint.json", "checksum mismatch");
  make_checkpoint(dir);
  change_digit_after(dir, "\"adam_state\":[[");
  change_digit_after(dir, "\"adam_state\":[[");
  change_digit_after(dir, "\"crc32\":\"");  // the checksum itself
  require_resume_fails(dir, "checkpoint.json", "checksum mismatch");
  fs::remove_all(dir);
}

TEST_CASE("a flipped byte or a short replay log is found", "[checkpoint][integrity]") {
  CVGNN_PROPERTY_GENERATOR(gen, 61);
  const fs::path dir = scratch("flip");
  for (int trial = 0; trial < 3; ++trial) {
    make_checkpoint(dir);
    const fs::path log = buffer_file(dir);
    std::string bytes = core::read_file(log.string());
    REQUIRE(bytes.size() == 2 * 15 * checkpoint_record_bytes(12));
    bytes[gen.below(bytes.size())] ^= static_cast<char>(1 << gen.below(8));
    core::write_file_atomically(log.string(), bytes);
    require_resume_fails(dir, log.filename().string(), "checksum mismatch");
  }
  make_checkpoint(dir);
  const fs::path log = buffer_file(dir);
  fs::resize_file(log, fs::file_size(log) - 1);
  require_resume_fails(dir, log.filename().string(), "shorter");
  fs::remove(log);
  require_resume_fails(dir, log.filename().string(), "missing");
  fs::remove_all(dir);
}

TEST_CASE("out-of-range and inconsistent fields are refused by name", "[checkpoint][ranges]") {
  const fs::path dir = scratch("ranges");
  struct Case {
    std::function<void(json&)> edit;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](json& s) { s["episodes_done"] = -3; }, "\"episodes_done\" = -3 is outside [0, 4]"},
      {[](json& s) { s["episodes_done"] = 1000000; }, "\"episodes_done\" = 1000000 is outside"},
      {[](json& s) { s["episodes_done"] = 18446744073709551615ULL; }, "\"episodes_done\""},
      {[](json& s) { s["episodes_done"] = 1.5; }, "\"episodes_done\" must be an integer"},
      {[](json& s) { s["episodes_done"] = 3; }, "records_logged = 30 does not match 3 episodes"},
      {[](json& s) { s["records_logged"] = 0; }, "records_logged = 0 does not match"},
      {[](json& s) { s.erase("records_logged"); }, "missing field \"records_logged\""},
      {[](json& s) { s["adam_steps"] = 7; }, "adam_steps = 7 does not match"},
      {[](json& s) { s["adam_steps"] = -1; }, "\"adam_steps\" = -1 is outside"},
      {[](json& s) { s["adam_state"].erase(0); }, "\"adam_state\" must be an array of"},
      {[](json& s) { s["adam_state"][0].push_back(0.5); }, "\"adam_state[0]\" must be an array"},
      {[](json& s) { s["adam_state"][0][0] = "x"; }, "\"adam_state[0]\" holds a string"},
      {[](json& s) { s["adam_state"][0][0] = 1e39; }, "not finite in single precision"},
      {[](json& s) { s["adam_state"].back()[0] = -1.0; }, "negative second moment"},
      {[](json& s) { s["buffer"]["first_record"] = 1; }, "\"buffer.first_record\" = 1 is outside"},
      {[](json& s) { s["buffer"]["first_record"] = -1; }, "\"buffer.first_record\" = -1"},
      {[](json& s) { s["buffer"]["file"] = "../../etc/passwd"; }, "must be a name buffer-"},
      {[](json& s) { s["buffer"]["file"] = "buffer-01.bin"; }, "must be a name buffer-"},
      {[](json& s) { s["buffer"]["crc32"] = "xyz"; }, "8 hex digits"},
      {[](json& s) { s["buffer"] = 3; }, "\"buffer\" must be an object"},
      {[](json& s) { s["model"] = 3; }, "\"model\" must be a string, not an integer"},
      {[](json& s) { s["model"] = "{}"; }, "the learner's model: model file"},
      {[](json& s) { s["version"] = 1; }, "version 1 is not supported"},
      {[](json& s) { s.erase("format"); }, "not a cvgnn checkpoint"},
      {[](json& s) { s["fingerprint"] = "{}"; }, "different training configuration"},
  };
  for (const Case& c : cases) {
    make_checkpoint(dir);
    edit_fields(dir, c.edit);
    require_resume_fails(dir, "checkpoint.json", c.message);
  }
  // A weight that is finite but of another architecture's model: refused by its spec.
  make_checkpoint(dir);
  auto baseline = small_config("baseline");
  const fs::path other = scratch("ranges_baseline");
  make_checkpoint(other, baseline);
  const std::string baseline_model = json::parse(checkpoint_text(other))["model"];
  edit_fields(dir, [&](json& s) { s["model"] = baseline_model; });
  require_resume_fails(dir, "checkpoint.json", "the learner's model is baseline");
  fs::remove_all(other);
  fs::remove_all(dir);
}

TEST_CASE("a checkpoint.json that is no checkpoint is named, not a raw JSON error",
          "[checkpoint][parse]") {
  const fs::path dir = scratch("parse");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"1", "expected a JSON object, got an integer"},
      {"[]", "expected a JSON object, got an array"},
      {"null", "got null"},
      {"\"x\"", "got a string"},
      {"", "not valid JSON"},
      {"{\"format\": \"cvgnn-checkpoint\", ", "not valid JSON"},
      {"{\"format\": \"cvgnn-checkpoint\", \"version\": \"2\"}", "\"version\" must be an integer"},
      {"{\"format\": \"cvgnn-checkpoint\", \"version\": 2}", "missing field \"fingerprint\""},
  };
  for (const auto& [text, message] : cases) {
    make_checkpoint(dir);
    write_checkpoint_text(dir, text);
    require_resume_fails(dir, "checkpoint.json", message);
  }
  // checkpoint.json as a FIFO or a directory: refused at once.
  make_checkpoint(dir);
  fs::remove(dir / "checkpoint.json");
  fs::create_directory(dir / "checkpoint.json");
  require_resume_fails(dir, "checkpoint.json", "a directory");
  fs::remove_all(dir);
}

TEST_CASE("two trainers on one checkpoint directory: the second fails clearly",
          "[checkpoint][lock]") {
  const fs::path dir = scratch("lock");
  DaggerTrainer first(small_config()), second(small_config());
  bool second_refused = false;
  first.train(dir.string(), false, [&](const EpisodeReport& report) {
    if (report.episode != 1) return;
    try {
      second.train(dir.string(), true);
    } catch (const core::Error& e) {
      const std::string message = e.what();
      INFO(message);
      second_refused =
          message.find("directory " + dir.string() + " is in use by another cvgnn process (pid " +
                       std::to_string(::getpid()) + ")") != std::string::npos;
    }
    CHECK_THROWS_WITH(second.train_episodes(1, dir.string()), Catch::Contains("in use"));
  });
  CHECK(second_refused);
  CHECK(second.episodes_done() == 0);
  CHECK(first.episodes_done() == 4);
  CHECK_FALSE(fs::exists(dir / ".lock"));  // released at the end of the run
  // The first run's checkpoint is whole: it resumes (nothing left to do) to the same weights.
  DaggerTrainer third(small_config());
  third.train(dir.string(), true);
  CHECK(third.flat_parameters() == first.flat_parameters());
  fs::remove_all(dir);
}

TEST_CASE("the replay log stays bounded by the buffer's capacity and resumes exactly",
          "[checkpoint][bounded]") {
  const fs::path dir = scratch("bounded");
  auto c = small_config();
  c.episodes = 24;
  c.steps = 10;
  c.buffer_capacity = 25;  // 2.5 episodes
  c.checkpoint_every = 1;
  c.updates_per_episode = 2;
  const std::uintmax_t record = checkpoint_record_bytes(c.env.num_agents);
  // Compaction keeps at most 2 capacity records, plus one checkpoint interval of new ones.
  const std::uintmax_t bound = (2 * c.buffer_capacity + c.steps * c.checkpoint_every) * record;
  std::uintmax_t largest = 0;
  DaggerTrainer straight(c);
  straight.train(dir.string(), false, [&](const EpisodeReport&) {
    int logs = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string name = e.path().filename().string();
      if (name.rfind("buffer-", 0) != 0) continue;
      ++logs;
      largest = std::max(largest, fs::file_size(e.path()));
    }
    CHECK(logs == 1);  // old generations are removed
  });
  CHECK(largest <= bound);
  CHECK(largest >= std::uintmax_t(c.buffer_capacity) * record);
  CHECK(fs::file_size(buffer_file(dir)) <= bound);

  // Interrupted at every episode count, resumed from compacted logs: the same weights.
  for (int64_t stop : {3, 7, 12}) {
    const fs::path run = scratch("bounded_run");
    {
      DaggerTrainer interrupted(c);
      interrupted.train_episodes(stop, run.string());
    }
    DaggerTrainer resumed(c);
    resumed.train(run.string(), true);
    CHECK(resumed.flat_parameters() == straight.flat_parameters());
    fs::remove_all(run);
  }
  fs::remove_all(dir);
}

TEST_CASE("a run killed (SIGKILL) at random moments resumes to the same weights",
          "[checkpoint][kill]") {
  CVGNN_PROPERTY_GENERATOR(gen, 62);
  auto c = small_config("baseline");
  c.episodes = 40;
  c.steps = 10;
  c.buffer_capacity = 25;
  c.checkpoint_every = 1;
  c.updates_per_episode = 3;
  DaggerTrainer straight(c);
  straight.train();
  const fs::path dir = scratch("kill");
  int killed_mid_run = 0;
  auto checkpointed = [&]() -> int64_t {
    if (!fs::exists(dir / "checkpoint.json")) return 0;
    return json::parse(checkpoint_text(dir))["episodes_done"].get<int64_t>();
  };
  // 12 kills at random moments; on a disk so slow that none of them came after a checkpoint,
  // more with growing delays, so that the last resume continues a killed run's progress.
  for (int round = 0; round < 12 || (checkpointed() == 0 && round < 30); ++round) {
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      int code = 0;
      try {
        DaggerTrainer trainer(c);
        trainer.train(dir.string(), Resume::kIfPresent);
      } catch (...) {
        code = 3;
      }
      ::_exit(code);
    }
    const uint64_t extra = round >= 12 ? uint64_t(round - 11) * 100000 : 0;
    ::usleep(static_cast<useconds_t>(2000 + gen.below(60000) + extra));
    ::kill(child, SIGKILL);
    int status = 0;
    REQUIRE(::waitpid(child, &status, 0) == child);
    // Either killed, or it had already finished cleanly: never a failed resume.
    if (WIFSIGNALED(status))
      ++killed_mid_run;
    else
      CHECK(WEXITSTATUS(status) == 0);
  }
  INFO("runs killed mid-way: " << killed_mid_run);
  CHECK(killed_mid_run > 0);
  const int64_t done = checkpointed();
  INFO("episodes checkpointed before the last resume: " << done);
  CHECK(done > 0);
  DaggerTrainer resumed(c);
  resumed.train(dir.string(), true);
  CHECK(resumed.episodes_done() == c.episodes);
  CHECK(resumed.flat_parameters() == straight.flat_parameters());
  fs::remove_all(dir);
}

TEST_CASE("diverging training fails loudly with the episode and writes nothing non-finite",
          "[checkpoint][divergence]") {
  const fs::path dir = scratch("diverge");
  auto c = small_config();
  c.learning_rate = 1e30;
  c.checkpoint_every = 1;
  DaggerTrainer trainer(c);
  CHECK_THROWS_WITH(trainer.train(dir.string()),
                    Catch::Contains("DAgger episode") && Catch::Contains("diverged"));
  CHECK_THROWS_WITH(trainer.save_model((dir / "m.json").string()), Catch::Contains("non-finite"));
  CHECK_FALSE(fs::exists(dir / "m.json"));
  // Whatever checkpoint exists is of a finite learner and still validates.
  if (fs::exists(dir / "checkpoint.json"))
    CHECK_NOTHROW(validate_checkpoint_json(checkpoint_text(dir), c));
  fs::remove_all(dir);
}

TEST_CASE("stale logs and temporary files of a killed run are cleaned up on resume",
          "[checkpoint]") {
  const fs::path dir = scratch("stale");
  make_checkpoint(dir);
  const fs::path log = buffer_file(dir);
  core::write_file_atomically((dir / "buffer-99.bin").string(), "stale");
  core::write_file_atomically((dir / ".checkpoint.json.tmp.AbCdEf").string(), "partial");
  core::write_file_atomically((dir / "buffer.bin").string(), "legacy");
  DaggerTrainer resumed(small_config());
  resumed.train(dir.string(), true);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  REQUIRE(names.size() == 2);
  CHECK(names[0].rfind("buffer-", 0) == 0);
  CHECK(names[0] != "buffer-99.bin");
  CHECK(names[1] == "checkpoint.json");
  fs::remove_all(dir);
}

TEST_CASE("a resume without a usable checkpoint is an error, never a fresh start",
          "[checkpoint][resume]") {
  const fs::path dir = scratch("strict_resume");
  auto resume_fails = [&](const std::string& what) {
    const fs::path log = buffer_file_if_any(dir);
    const std::uintmax_t log_size = log.empty() ? 0 : fs::file_size(log);
    require_resume_error(dir, dir, what);
    // The replay log is kept for whoever can repair the checkpoint.
    if (!log.empty()) CHECK(fs::file_size(log) == log_size);
  };
  // checkpoint.json deleted: the log of two episodes is still there.
  make_checkpoint(dir);
  fs::remove(dir / "checkpoint.json");
  resume_fails("no checkpoint.json");
  // A dangling symbolic link in its place.
  fs::create_symlink(dir / "gone.json", dir / "checkpoint.json");
  resume_fails("dangling symbolic link");
  // An empty directory, and one that does not exist.
  fs::remove_all(dir);
  fs::create_directories(dir);
  resume_fails("no checkpoint.json");
  fs::remove_all(dir);
  resume_fails("no checkpoint.json");
  fs::remove_all(dir);
}

TEST_CASE("resume-if-present starts afresh only in a directory without checkpoint or log",
          "[checkpoint][resume]") {
  const fs::path dir = scratch("resume_if_present");
  auto c = small_config();
  DaggerTrainer straight(c);
  straight.train();
  {
    DaggerTrainer fresh(c);  // a directory that does not exist yet
    fresh.train(dir.string(), Resume::kIfPresent);
    CHECK(fresh.flat_parameters() == straight.flat_parameters());
  }
  make_checkpoint(dir);
  {
    DaggerTrainer resumed(c);  // continues from episode 2
    int first = 0;
    resumed.train(dir.string(), Resume::kIfPresent,
                  [&](const EpisodeReport& r) { first = first ? first : int(r.episode); });
    CHECK(first == 3);
    CHECK(resumed.flat_parameters() == straight.flat_parameters());
  }
  make_checkpoint(dir);
  fs::remove(dir / "checkpoint.json");  // a replay log without its checkpoint
  DaggerTrainer refused(c);
  CHECK_THROWS_WITH(refused.train(dir.string(), Resume::kIfPresent),
                    Catch::Contains(dir.string()) && Catch::Contains("no checkpoint.json") &&
                        Catch::Contains("replay log"));
  // A run started afresh leaves a checkpoint at once: killed before its first interval, it
  // still resumes strictly.
  fs::remove_all(dir);
  auto slow = c;
  slow.checkpoint_every = 100;
  {
    DaggerTrainer started(slow);
    CHECK_THROWS_WITH(
        started.train(dir.string(), false,
                      [&](const EpisodeReport&) { throw core::Error("interrupted"); }),
        Catch::Contains("interrupted"));
  }
  DaggerTrainer resumed(slow);
  resumed.train(dir.string(), true);
  CHECK(resumed.flat_parameters() == straight.flat_parameters());
  fs::remove_all(dir);
}

TEST_CASE("a failed replay-log write reports the system's reason", "[checkpoint][errors]") {
  const fs::path dir = scratch("log_write");
  auto c = small_config();
  c.checkpoint_every = 1;
  int pipe_fds[2];
  REQUIRE(::pipe(pipe_fds) == 0);
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    ::close(pipe_fds[0]);
    std::string message = "no error";
    try {
      DaggerTrainer trainer(c);
      trainer.train_episodes(1, dir.string());
      // The next append passes a file-size limit just above the log's size: EFBIG.
      ::signal(SIGXFSZ, SIG_IGN);
      const auto size = static_cast<rlim_t>(fs::file_size(buffer_file(dir)));
      const struct rlimit limit { size + 16, size + 16 };
      ::setrlimit(RLIMIT_FSIZE, &limit);
      trainer.train_episodes(1, dir.string());
    } catch (const std::exception& e) {
      message = e.what();
    }
    [[maybe_unused]] const ssize_t n = ::write(pipe_fds[1], message.data(), message.size());
    ::_exit(0);
  }
  ::close(pipe_fds[1]);
  std::string message;
  char chunk[512];
  for (ssize_t n; (n = ::read(pipe_fds[0], chunk, sizeof(chunk))) > 0;) message.append(chunk, n);
  ::close(pipe_fds[0]);
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  INFO(message);
  CHECK(message.find("replay log") != std::string::npos);
  CHECK(message.find(std::strerror(EFBIG)) != std::string::npos);
  fs::remove_all(dir);
}
