// The cvgnn command line: every range, exit code and message of docs/reliability.md,
// through the parser (parse_command_line), the runner (run_command) and the built binary.
#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <new>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/app/command_line.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/nn/io/model_file.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;
using Catch::Contains;

// The out-of-memory test asks for 2^62 bytes. glibc's malloc refuses that and operator new
// throws std::bad_alloc; AddressSanitizer's operator new aborts instead, so this binary replaces
// the (non-aligned) global allocation functions: sizes beyond 2^50 bytes throw std::bad_alloc,
// everything else goes to malloc and free, which the sanitizer still checks.
namespace {
void* allocate(std::size_t size) {
  if (size > (std::size_t(1) << 50)) throw std::bad_alloc();
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
}  // namespace
void* operator new(std::size_t size) {
  return allocate(size);
}
void* operator new[](std::size_t size) {
  return allocate(size);
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return allocate(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return allocate(size);
  } catch (...) {
    return nullptr;
  }
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}

namespace {

ParsedCommand parse(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> args;
  for (std::string word; in >> word;) args.push_back(word == "''" ? "" : word);
  return parse_command_line(args);
}

// A usage error: exit code 2 and a message containing every part.
void check_refused(const std::string& line, const std::vector<std::string>& parts) {
  INFO("cvgnn " << line);
  const ParsedCommand p = parse(line);
  INFO(p.message);
  CHECK(p.kind == CommandKind::kError);
  CHECK(p.exit_code == kExitUsage);
  for (const auto& part : parts) CHECK_THAT(p.message, Contains(part));
  CHECK(p.message.size() < 400);  // readable: no 309-digit bounds
}

// A fresh path in this process's scratch directory (removed at exit).
fs::path scratch(const std::string& name) {
  static const testing::ScratchDirectory root("cli");
  fs::path p = root / name;
  fs::remove_all(p);
  return p;
}

using Result = cvgnn::testing::CliRun;
using cvgnn::testing::run_cli;

nlohmann::json read_json(const fs::path& path) {
  return nlohmann::json::parse(core::read_file(path.string()));
}

}  // namespace

TEST_CASE("agents: the range is what the reset can do, the reset is chosen by size",
          "[cli][agents]") {
  check_refused("eval --controller nominal --agents 2 --out x", {"--agents", "[3, 1000000]"});
  check_refused("eval --controller nominal --agents 1 --out x", {"--agents"});
  check_refused("rollout --controller nominal --agents 1000001 --out x.csv", {"--agents"});
  check_refused("eval --controller nominal --agents 2.5 --out x", {"not an integer"});

  const ParsedCommand small = parse("eval --controller nominal --agents 100 --out x");
  REQUIRE(small.kind == CommandKind::kEval);
  CHECK(small.eval.env.reset_rejection == ResetRejection::kWholeConfiguration);
  CHECK(small.eval.env.disk_radius() == std::pow(100.0, 0.25));
  const ParsedCommand large = parse("eval --controller nominal --agents 1000 --out x");
  REQUIRE(large.kind == CommandKind::kEval);
  CHECK(large.eval.env.reset_rejection == ResetRejection::kPerAgent);
  CHECK(large.eval.env.disk_radius() == 10.0);  // sqrt(1000 / 10)
  const ParsedCommand huge = parse("rollout --controller nominal --agents 1000000 --out x.csv");
  REQUIRE(huge.kind == CommandKind::kRollout);
  CHECK(huge.rollout.env.reset_rejection == ResetRejection::kPerAgent);
  // The smallest N the command accepts resets under the paper's rule.
  const ParsedCommand three = parse("eval --controller nominal --agents 3 --out x");
  REQUIRE(three.kind == CommandKind::kEval);
  Swarm swarm(three.eval.env);
  for (uint64_t seed = 0; seed < 20; ++seed) CHECK_NOTHROW(swarm.reset(seed));
}

TEST_CASE("numbers: bad values exit 2 with readable messages", "[cli][values]") {
  check_refused("eval --controller nominal --vmax 1e300 --out x",
                {"--vmax", "out of range", "1000000"});
  check_refused("eval --controller nominal --vmax 1e400 --out x", {"--vmax", "out of range"});
  check_refused("eval --controller nominal --radius abc --out x", {"--radius", "not a number"});
  check_refused("eval --controller nominal --radius 0.01 --out x", {"0.01 < radius"});
  check_refused("eval --controller nominal --dt 2 --out x", {"--dt", "dt <= 1"});
  check_refused("eval --controller nominal --umax inf --out x", {"--umax", "out of range"});
  check_refused("eval --controller nominal --sigma-frame -1 --out x", {"--sigma-frame"});
  check_refused("eval --controller nominal --steps 0 --out x", {"--steps", "[1, 10000000]"});
  check_refused("eval --controller nominal --steps 1x --out x", {"--steps", "not a number"});
  check_refused("eval --controller nominal --episodes 99999999999999999999 --out x",
                {"--episodes", "out of range"});
  check_refused("train --arch invariant --layers 2 --width 8 --lr 5 --out m.json", {"--lr"});
  check_refused("train --arch invariant --layers 65 --width 8 --out m.json", {"--layers", "64"});
  check_refused(
      "train --arch gcn --layers 2 --width 8 --out m.json",
      {"--arch", "\"gcn\" is not a registered architecture", "baseline, invariant", "--plugin"});
  check_refused("train --arch invariant --layers 2 --width 8 --out m.json --plugin", {"--plugin"});
  check_refused(
      "train --plugin=/nonexistent/libmine.so --arch mine --layers 2 --width 8 --out m.json",
      {"--plugin", "cannot load \"/nonexistent/libmine.so\""});
  check_refused("eval --plugin= --controller nominal --out x", {"--plugin", "empty"});
  check_refused("train --arch invariant --layers 2 --width 8 --option heads --out m.json",
                {"--option", "key=value"});
  check_refused(
      "train --arch invariant --layers 2 --width 8 --option a=1 --option a=2 --out m.json",
      {"--option", "a is given twice"});
  check_refused("train --arch invariant --layers 2 --width 8 --optimizer sgd --out m.json",
                {"--optimizer"});
  check_refused("train --arch invariant --layers 2 --width 8 --batch 0 --out m.json", {"--batch"});
  // NaN in every spelling is a bad value (exit 2), not a runtime failure.
  for (const char* nan : {"nan", "NaN", "-nan", "nan(0x1)"}) {
    check_refused(std::string("eval --controller nominal --vmax=") + nan + " --out x",
                  {"--vmax", "NaN"});
    check_refused(std::string("sweep --out x --lr=") + nan, {"--lr", "NaN"});
  }
}

TEST_CASE("seeds are unsigned 64-bit integers, stored exactly", "[cli][seed]") {
  check_refused("eval --controller nominal --seed -1 --out x", {"--seed", "negative"});
  check_refused("train --arch invariant --layers 2 --width 8 --seed abc --out m.json",
                {"--seed", "not a number"});
  check_refused("rollout --controller nominal --seed 18446744073709551616 --out x.csv",
                {"--seed", "too large", "18446744073709551615"});
  check_refused("sweep --out x --seed 1.5", {"--seed", "not an integer"});
  check_refused("sweep --out x --baseline-lr 0", {"--baseline-lr"});
  check_refused("sweep --out x --baseline-lr 2", {"--baseline-lr"});
  check_refused("eval --controller nominal --seed 18446744073709551615 --episodes 2 --out x",
                {"--seed", "largest seed"});
  const ParsedCommand max = parse(
      "train --arch invariant --layers 2 --width 8 --seed "
      "18446744073709551615 --out m.json");
  REQUIRE(max.kind == CommandKind::kTrain);
  CHECK(max.train.dagger.seed == std::numeric_limits<uint64_t>::max());

  // The last two seeds below 2^64 (not representable as doubles) come back exactly.
  const fs::path dir = scratch("seeds");
  const Result r = run_cli(
      "eval --controller nominal --agents 10 --episodes 2 --steps 2 --seed "
      "18446744073709551614 --out " +
      dir.string());
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const auto seeds = read_json(dir / "summary.json")["config"]["seeds"];
  REQUIRE(seeds.size() == 2);
  CHECK(seeds[0].get<uint64_t>() == 18446744073709551614ULL);
  CHECK(seeds[1].get<uint64_t>() == 18446744073709551615ULL);
  fs::remove_all(dir);
}

TEST_CASE("subcommands, flags and help", "[cli][usage]") {
  check_refused("frobnicate --out x", {"unknown subcommand", "\"frobnicate\""});
  check_refused("", {"subcommand"});
  check_refused("eval --out x", {"--model", "--controller"});
  check_refused("eval --controller nominal --model m.json --out x", {"--model", "--controller"});
  check_refused("eval --controller central --out x", {"--controller", "nominal"});
  check_refused("train --arch invariant --layers 2 --width 8", {"--out"});
  check_refused("train --arch invariant --layers 2 --width 8 --out m.json --resume",
                {"--resume", "--checkpoint"});
  check_refused("eval --controller nominal --out ''", {"--out", "empty"});
  check_refused("rollout --controller nominal --out x.csv --bogus 3", {"--bogus"});
  const ParsedCommand help = parse("--help");
  CHECK(help.kind == CommandKind::kHelp);
  CHECK(help.exit_code == 0);
  CHECK_THAT(help.message, Contains("Exit codes"));
  const ParsedCommand eval_help = parse("eval --help");
  CHECK(eval_help.kind == CommandKind::kHelp);
  CHECK_THAT(eval_help.message, Contains("--agents"));
  const ParsedCommand ok = parse(
      "train --arch baseline --layers 2 --width 8 --out m.json "
      "--checkpoint ck --resume");
  CHECK(ok.kind == CommandKind::kTrain);
  CHECK(ok.train.resume);

  // The binary reports the same way.
  Result r = run_cli("frobnicate");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("frobnicate"));
  r = run_cli("eval --controller nominal --vmax nan --out /tmp/unused");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("NaN"));
  CHECK(run_cli("--help").exit_code == 0);
}

TEST_CASE("the parser never throws on arbitrary argument vectors", "[cli][usage]") {
  CVGNN_PROPERTY_GENERATOR(gen, 77);
  const std::vector<std::string> words = {
      "train",   "eval", "rollout", "sweep", "demo",     "--out",    "--agents", "--seed",
      "--steps", "-1",   "nan",     "1e308", "",         "--help",   "--model",  "--controller",
      "nominal", "--",   "-",       "3",     "\x01\xff", "--resume", "--lr",     "--radius=2"};
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<std::string> args;
    const int n = static_cast<int>(gen.below(8));
    for (int k = 0; k < n; ++k) args.push_back(words[gen.below(words.size())]);
    const ParsedCommand p = parse_command_line(args);
    // Either a command to run (exit code 0 until it runs), help, or a usage error with a message.
    if (p.kind == CommandKind::kError) {
      CHECK(p.exit_code == kExitUsage);
      CHECK(!p.message.empty());
    } else {
      CHECK(p.exit_code == kExitSuccess);
    }
  }
}

TEST_CASE("outputs are checked before any work starts", "[cli][paths]") {
  const fs::path dir = scratch("paths");
  fs::create_directories(dir / "a_directory");
  core::write_file_atomically((dir / "a_file").string(), "x");

  // A directory where a file is expected, a file where a directory is expected, a path under a
  // regular file, a directory that cannot be created, and device nodes.
  Result r =
      run_cli("rollout --controller nominal --steps 2 --out " + (dir / "a_directory").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("is a directory"));
  r = run_cli("eval --controller nominal --steps 2 --out " + (dir / "a_file").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("not a directory"));
  r = run_cli("rollout --controller nominal --steps 2 --out " +
              (dir / "a_file" / "x.csv").string());
  CHECK(r.exit_code == 2);
  r = run_cli("eval --controller nominal --steps 2 --out /proc/cvgnn_cannot_exist/eval");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("/proc/cvgnn_cannot_exist"));
  // Special files are refused, never replaced: a FIFO of our own stands for them in the runs
  // (a broken check must not be able to damage the machine's /dev/full), /dev/full itself is
  // only checked.
  const fs::path special = dir / "special";
  REQUIRE(::mkfifo(special.c_str(), 0600) == 0);
  for (const std::string sub : {"rollout --controller nominal --steps 2",
                                "train --arch invariant --layers 1 --width 2 --episodes 1"}) {
    r = run_cli(sub + " --out " + special.string());
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains("not a regular file"));
  }
  r = run_cli("eval --controller nominal --steps 2 --out " + special.string());
  CHECK(r.exit_code == 2);
  struct stat st;
  REQUIRE(::stat(special.c_str(), &st) == 0);
  CHECK(S_ISFIFO(st.st_mode));  // still the FIFO
  CHECK_THAT(check_paths(parse("rollout --controller nominal --out /dev/full")),
             Contains("not a regular file"));
  CHECK_THAT(check_paths(parse("train --arch baseline --layers 1 --width 2 --out /dev/full")),
             Contains("not a regular file"));
  CHECK_THAT(check_paths(parse("eval --controller nominal --out /dev/full")),
             Contains("not a directory"));
  REQUIRE(::stat("/dev/full", &st) == 0);
  CHECK(S_ISCHR(st.st_mode));
  // An existing summary.json that is a directory is found before the evaluation runs.
  fs::create_directories(dir / "eval" / "summary.json");
  r = run_cli("eval --controller nominal --steps 2 --out " + (dir / "eval").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("summary.json"));

  // Before any work: a training run with an unwritable --out leaves no checkpoint behind.
  const fs::path ck = dir / "ck";
  r = run_cli("train --arch invariant --layers 1 --width 2 --episodes 1 --checkpoint " +
              ck.string() + " --out " + (dir / "a_directory").string());
  CHECK(r.exit_code == 2);
  CHECK(!fs::exists(ck / "checkpoint.json"));

  // Inputs: a device or a FIFO as the model file is refused at once (no endless read or block).
  r = run_cli("eval --model /dev/zero --out " + (dir / "e").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("not a regular file"));
  const fs::path fifo = dir / "fifo";
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  r = run_cli("rollout --model " + fifo.string() + " --out " + (dir / "t.csv").string());
  CHECK(r.exit_code == 2);
  r = run_cli("eval --model " + (dir / "missing.json").string() + " --out " + (dir / "e").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("missing.json"));
  fs::remove_all(dir);
}

TEST_CASE("memory and disk estimates refuse what cannot fit", "[cli][limits]") {
  check_refused("eval --controller nominal --episodes 1000000 --steps 10000000 --out x",
                {"memory", "--episodes"});
  check_refused("train --arch invariant --layers 64 --width 4096 --batch 10000 --out m.json",
                {"memory", "--width"});
  check_refused("rollout --controller nominal --agents 1000000 --radius 1000000 --out x.csv",
                {"memory", "--agents"});
  // A long rollout streams its trajectory: memory does not grow with the steps...
  const ParsedCommand long_rollout =
      parse("rollout --controller nominal --steps 10000000 --out x.csv");
  REQUIRE(long_rollout.kind == CommandKind::kRollout);
  CHECK(long_rollout.warnings.empty());
  // ...but the disk must hold it.
  const fs::path dir = scratch("disk");
  const ParsedCommand too_big = parse(
      "rollout --controller nominal --agents 1000000 --steps "
      "10000000 --out " +
      (dir / "t.csv").string());
  REQUIRE(too_big.kind == CommandKind::kRollout);
  CHECK_THAT(check_paths(too_big), Contains("free"));
  fs::remove_all(dir);
}

TEST_CASE("runtime failures exit 1; std::bad_alloc is reported readably", "[cli][runtime]") {
  const fs::path dir = scratch("oom");
  ParsedCommand c = parse("eval --controller nominal --agents 10 --steps 2 --out " + dir.string());
  REQUIRE(c.kind == CommandKind::kEval);
  c.eval.episodes = int64_t(1) << 59;  // past the parser's checks: 2^62 bytes of seeds
  std::ostringstream out, err;
  CHECK(run_command(c, out, err) == kExitFailure);
  CHECK_THAT(err.str(), Contains("out of memory"));
  CHECK_THAT(err.str(), Contains("cvgnn eval"));

  // A model file that is not a model: exit 1 naming the file.
  core::write_file_atomically((dir / "bad.json").string(), "{\"format\": 3}");
  const Result r = run_cli("eval --model " + (dir / "bad.json").string() + " --steps 2 --out " +
                           (dir / "e").string());
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("bad.json"));
  fs::remove_all(dir);
}

TEST_CASE("eval at N = 1000 uses the per-agent reset and records it", "[cli][agents]") {
  const fs::path dir = scratch("large");
  Result r = run_cli("eval --controller nominal --agents 1000 --episodes 1 --steps 3 --out " +
                     (dir / "large").string());
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  auto config = read_json(dir / "large" / "summary.json")["config"];
  CHECK(config["agents"] == 1000);
  CHECK(config["reset"] == "per-agent");
  CHECK(config["reset_disk_radius"].get<double>() == 10.0);

  r = run_cli("eval --controller decentralized --agents 30 --episodes 1 --steps 3 --out " +
              (dir / "small").string());
  REQUIRE(r.exit_code == 0);
  config = read_json(dir / "small" / "summary.json")["config"];
  CHECK(config["reset"] == "whole-configuration");
  CHECK(config["reset_disk_radius"].get<double>() == std::pow(30.0, 0.25));

  // rollout streams its CSV: 4 states of 1000 agents and a header.
  r = run_cli("rollout --controller nominal --agents 1000 --steps 3 --out " +
              (dir / "t.csv").string());
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("per-agent"));
  const std::string csv = core::read_file((dir / "t.csv").string());
  CHECK(std::count(csv.begin(), csv.end(), '\n') == 1 + 4 * 1000);
  for (const auto& entry : fs::directory_iterator(dir))
    CHECK(entry.path().filename().string().find(".tmp") == std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("a second cvgnn on the same output fails at once and writes nothing", "[cli][lock]") {
  const fs::path dir = scratch("lock");
  fs::create_directories(dir);
  const std::string model = (dir / "m.json").string(), eval_dir = (dir / "eval").string();
  {
    // Another process (here: this one) holds the outputs for its whole run.
    const core::FileLock model_lock = core::FileLock::output(model);
    const core::FileLock eval_lock = core::FileLock::directory(eval_dir);
    const Result train =
        run_cli("train --arch invariant --layers 1 --width 2 --episodes 1 --out " + model);
    CHECK(train.exit_code == 1);
    CHECK_THAT(train.output, Contains("in use by another cvgnn process"));
    CHECK_FALSE(fs::exists(model));
    const Result eval =
        run_cli("eval --controller nominal --episodes 1 --agents 10 --out " + eval_dir);
    CHECK(eval.exit_code == 1);
    CHECK_THAT(eval.output, Contains("in use by another cvgnn process"));
    CHECK_FALSE(fs::exists(eval_dir + "/summary.json"));
  }
  // Released: the same commands run.
  CHECK(run_cli("eval --controller nominal --episodes 1 --agents 10 --out " + eval_dir).exit_code ==
        0);
  CHECK(fs::exists(eval_dir + "/summary.json"));
  fs::remove_all(dir);
}

TEST_CASE("oracle controllers, --bounds and --tie-reset-to-radius: good and bad values",
          "[cli][bounds]") {
  for (const std::string sub : {"eval --out x", "rollout --out x.csv"}) {
    for (const char* good : {"oracle:1", "oracle:4", "oracle:16"}) {
      const ParsedCommand p = parse(sub + " --controller " + good);
      INFO(sub << " " << good << ": " << p.message);
      REQUIRE(p.kind != CommandKind::kError);
      CHECK((p.kind == CommandKind::kEval ? p.eval.controller : p.rollout.controller) == good);
    }
    for (const char* bad : {"oracle:0", "oracle:x", "oracle:", "oracle:17", "oracle:-2"})
      check_refused(sub + " --controller " + bad,
                    {"--controller", bad, "nominal, decentralized or oracle:L (L = 1..16)"});
  }
  const ParsedCommand compare = parse("rollout --compare nominal,oracle:2,m.json --html x.html");
  REQUIRE(compare.kind == CommandKind::kRollout);
  CHECK(compare.rollout.compare == std::vector<std::string>{"nominal", "oracle:2", "m.json"});
  check_refused("rollout --compare nominal,oracle:0 --html x.html",
                {"--compare", "\"oracle:0\"", "oracle:L", "1 to 16", "./oracle:0"});
  check_refused("rollout --compare oracle:,m.json --html x.html", {"--compare", "\"oracle:\""});

  const ParsedCommand bounds = parse("eval --controller nominal --bounds 4 --out x");
  REQUIRE(bounds.kind == CommandKind::kEval);
  CHECK(bounds.eval.bounds == 4);
  CHECK(parse("eval --controller nominal --out x").eval.bounds == 0);  // off by default
  CHECK(parse("eval --model m.json --bounds 8 --out x").eval.bounds == 8);
  for (const char* bad : {"0", "9", "x", "-1", "2.5"})
    check_refused(std::string("eval --controller nominal --out x --bounds ") + bad,
                  {"--bounds", "[1, 8]"});
  check_refused("rollout --controller nominal --out x.csv --bounds 2", {"--bounds"});

  // The tied reset: degree check and D at R; off by default (both 1.0 at any R).
  for (const std::string sub :
       {"eval --controller nominal --out x", "rollout --controller nominal --out x.csv"}) {
    INFO(sub);
    const ParsedCommand tied = parse(sub + " --radius 0.8 --tie-reset-to-radius");
    REQUIRE(tied.kind != CommandKind::kError);
    const SwarmConfig& env = tied.kind == CommandKind::kEval ? tied.eval.env : tied.rollout.env;
    CHECK(env.comm_radius == 0.8);
    CHECK(env.reset_degree_radius == 0.8);
    CHECK(env.interaction_distance == 0.8);
    const ParsedCommand plain = parse(sub + " --radius 0.8");
    const SwarmConfig& other =
        plain.kind == CommandKind::kEval ? plain.eval.env : plain.rollout.env;
    CHECK(other.reset_degree_radius == 1.0);
    CHECK(other.interaction_distance == 1.0);
    check_refused(sub + " --radius 0.05 --tie-reset-to-radius",
                  {"--tie-reset-to-radius", "radius above 0.1"});
    const ParsedCommand off = parse(sub + " --radius 0.8 --tie-reset-to-radius=false");
    REQUIRE(off.kind != CommandKind::kError);
    CHECK((off.kind == CommandKind::kEval ? off.eval.env : off.rollout.env).reset_degree_radius ==
          1.0);
    check_refused(sub + " --tie-reset-to-radius=abc", {"--tie-reset-to-radius"});
  }
}

TEST_CASE("eval --bounds writes bounds.json; its nominal is eval --controller nominal",
          "[cli][bounds]") {
  const fs::path dir = scratch("bounds");
  const std::string common = "--agents 20 --episodes 4 --steps 20 --radius 0.8 --seed 40 --out ";
  Result r = run_cli("eval --controller nominal --bounds 2 " + common + (dir / "b").string());
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("oracle:2: final variance"));
  CHECK_THAT(r.output, Contains("component floor at the reset"));
  CHECK_THAT(r.output, Contains("bounds.json"));
  r = run_cli("eval --controller nominal " + common + (dir / "nominal").string());
  REQUIRE(r.exit_code == 0);
  r = run_cli("eval --controller oracle:2 " + common + (dir / "oracle2").string());
  REQUIRE(r.exit_code == 0);
  const auto bounds = read_json(dir / "b" / "bounds.json");
  const auto nominal = read_json(dir / "nominal" / "summary.json");
  const auto oracle2 = read_json(dir / "oracle2" / "summary.json");
  CHECK(oracle2["config"]["controller"] == "oracle:2");
  for (const char* key : {"final_variance_mean", "final_variance_std", "cost_mean", "cost_std"}) {
    INFO(key);
    CHECK(bounds["nominal"][key].get<double>() == nominal[key].get<double>());
    CHECK(bounds["evaluated"][key].get<double>() == nominal[key].get<double>());
    CHECK(bounds["oracles"][1][key].get<double>() == oracle2[key].get<double>());
  }
  CHECK(bounds["evaluated"]["name"] == "nominal");
  REQUIRE(bounds["oracles"].size() == 2);
  CHECK(bounds["oracles"][0]["hops"] == 1);
  CHECK(bounds["oracles"][1]["name"] == "oracle:2");
  CHECK(bounds["max_hops"] == 2);
  CHECK(bounds["episodes"] == 4);
  for (const char* key : {"mean", "std", "components_at_reset_mean", "isolated_at_reset_mean"})
    CHECK(bounds["component_floor"].contains(key));
  CHECK(bounds["component_floor"]["mean"].get<double>() ==
        nominal["component_floor_mean"].get<double>());
  CHECK(bounds["component_floor"]["components_at_reset_mean"].get<double>() ==
        nominal["components_at_reset_mean"].get<double>());
  const auto& ratios = bounds["ratios"];
  CHECK(ratios["final_variance_over_nominal"].get<double>() == 1.0);
  CHECK(ratios["cost_over_nominal"].get<double>() == 1.0);
  for (const char* key : {"final_variance_over_oracle_1", "final_variance_over_oracle_2",
                          "cost_over_oracle_1", "cost_over_oracle_2"}) {
    INFO(key);
    REQUIRE(ratios.contains(key));
    CHECK(ratios[key].get<double>() < 1.0);  // the nominal beats every oracle
  }
  CHECK(ratios["cost_over_oracle_2"].get<double>() ==
        nominal["cost_mean"].get<double>() / oracle2["cost_mean"].get<double>());
  // summary.json reports the reset graph in every eval, with or without --bounds.
  for (const char* key : {"component_floor_mean", "component_floor_std", "components_at_reset_mean",
                          "isolated_at_reset_mean", "components_final_mean"}) {
    INFO(key);
    CHECK(nominal.contains(key));
    CHECK(read_json(dir / "b" / "summary.json")[key] == nominal[key]);
  }
  CHECK(nominal["config"]["reset_degree_radius"].get<double>() == 1.0);
  CHECK(nominal["config"]["interaction_distance"].get<double>() == 1.0);

  // The tied variant is told apart by its config.
  r = run_cli("eval --controller nominal --tie-reset-to-radius " + common +
              (dir / "tied").string());
  REQUIRE(r.exit_code == 0);
  const auto tied = read_json(dir / "tied" / "summary.json");
  CHECK(tied["config"]["reset_degree_radius"].get<double>() == 0.8);
  CHECK(tied["config"]["interaction_distance"].get<double>() == 0.8);
  CHECK(tied["isolated_at_reset_mean"].get<double>() == 0.0);

  // A second eval without --bounds into the same directory removes the bounds.json that no
  // longer belongs to its summary; no temporary file is left.
  r = run_cli("eval --controller oracle:1 " + common + (dir / "b").string());
  REQUIRE(r.exit_code == 0);
  CHECK_FALSE(fs::exists(dir / "b" / "bounds.json"));
  for (const auto& entry : fs::directory_iterator(dir / "b"))
    CHECK(entry.path().filename().string().find(".tmp") == std::string::npos);
  // bounds.json is checked before any work, like summary.json.
  fs::create_directories(dir / "c" / "bounds.json");
  r = run_cli("eval --controller nominal --bounds 1 " + common + (dir / "c").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("bounds.json"));
  CHECK_FALSE(fs::exists(dir / "c" / "summary.json"));

  // rollout: the oracle as --controller and in a --compare page.
  r = run_cli("rollout --controller oracle:3 --agents 20 --steps 5 --out " +
              (dir / "t.csv").string());
  INFO(r.output);
  CHECK(r.exit_code == 0);
  r = run_cli("rollout --compare nominal,oracle:2 --agents 20 --steps 5 --html " +
              (dir / "page.html").string());
  INFO(r.output);
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("oracle:2: final variance"));
  fs::remove_all(dir);
}
