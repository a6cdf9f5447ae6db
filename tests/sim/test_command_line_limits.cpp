// The cvgnn command line's limits against its help and docs/reliability.md: every range the help
// states is the one the parser enforces (both sides of every bound probed) and the one the docs'
// table states; write errors on the outputs are failures; path lengths, optimizer names and
// seeds are refused at parse time with the flag named.
#include <sys/wait.h>

#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "cvgnn/core/file_io.h"
#include "cvgnn/app/command_line.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

ParsedCommand parse_words(const std::vector<std::string>& args) {
  return parse_command_line(args);
}

ParsedCommand parse_line(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> args;
  for (std::string word; in >> word;) args.push_back(word);
  return parse_command_line(args);
}

// A usage error (exit code 2) whose message contains every part.
void check_usage_error(const ParsedCommand& p, const std::vector<std::string>& parts) {
  INFO(p.message);
  CHECK(p.kind == CommandKind::kError);
  CHECK(p.exit_code == kExitUsage);
  for (const auto& part : parts) CHECK_THAT(p.message, Contains(part));
}

using Run = cvgnn::testing::CliRun;

// The command with `redirect` applied to its stdout; stderr is collected.
Run run_redirected(const std::string& args, const std::string& redirect) {
  return cvgnn::testing::run_cli(args, redirect);
}

// A fresh path in this process's scratch directory (removed at exit).
fs::path scratch(const std::string& name) {
  static const testing::ScratchDirectory root("limits");
  fs::path p = root / name;
  fs::remove_all(p);
  return p;
}

// ---- ranges as the help states them: "in [lo, hi]" or "in (lo, hi]" --------------------------

struct Range {
  std::string open;  // "[" or "("
  std::string lo, hi;
  std::string text() const { return open + lo + ", " + hi + "]"; }
};

const std::regex kRangePattern(R"(([\[(])([0-9.e+-]+), ([0-9.e+-]+)\])");

struct HelpFlag {
  std::string type;  // INT, UINT, NUM, ...
  std::string description;
  bool has_range = false;
  Range range;
};

// The options of one subcommand's help, by name. CLI11 prints "  --name TYPE [default]  text",
// the text on the next lines when the name is long.
std::map<std::string, HelpFlag> help_flags(const std::string& help) {
  std::map<std::string, HelpFlag> flags;
  std::istringstream in(help);
  std::string current;
  const std::regex option(R"(^\s+(--[a-z-]+)(?: ([A-Z]+))?(.*)$)");
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (std::regex_match(line, m, option)) {
      current = m[1];
      flags[current].type = m[2];
      flags[current].description = m[3];
    } else if (!current.empty() && !line.empty() && line[0] == ' ') {
      flags[current].description += " " + line;
    } else {
      current.clear();
    }
  }
  for (auto& [name, f] : flags) {
    std::smatch m;
    const std::regex stated(R"(in ([\[(])([0-9.e+-]+), ([0-9.e+-]+)\])");
    if (std::regex_search(f.description, m, stated)) {
      f.has_range = true;
      f.range = {m[1], m[2], m[3]};
    }
  }
  return flags;
}

// Decimal text of a non-negative integer plus or minus one.
std::string add_one(std::string digits, int delta) {
  if (delta < 0 && digits == "0") return "-1";
  int i = int(digits.size()) - 1;
  if (delta > 0) {
    while (i >= 0 && digits[i] == '9') digits[i--] = '0';
    if (i < 0) return "1" + digits;
    ++digits[i];
  } else {
    while (digits[i] == '0') digits[i--] = '9';
    --digits[i];
    if (digits.size() > 1 && digits[0] == '0') digits.erase(0, 1);
  }
  return digits;
}

std::string real_text(double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

// A command line of `sub` that the parser accepts, small in every dimension so that any one
// flag at its bound stays within the memory estimates; `flag` is left to the caller.
std::vector<std::string> base_command(const std::string& sub, const std::string& flag) {
  std::map<std::string, std::map<std::string, std::string>> base = {
      {"train",
       {{"--arch", "invariant"},
        {"--layers", "1"},
        {"--width", "1"},
        {"--batch", "1"},
        {"--out", "m.json"}}},
      {"eval",
       {{"--controller", "nominal"},
        {"--episodes", "1"},
        {"--steps", "1"},
        {"--agents", "3"},
        {"--radius", "0.02"},
        {"--out", "x"}}},
      {"rollout",
       {{"--controller", "nominal"},
        {"--steps", "1"},
        {"--agents", "3"},
        {"--radius", "0.02"},
        {"--out", "x.csv"}}},
      {"sweep", {{"--out", "x"}, {"--seeds", "1"}}},
      {"demo", {{"--out", "x"}}},
  };
  auto& words = base.at(sub);
  if (sub == "rollout" && flag == "--html-every") words["--html"] = "x.html";
  words.erase(flag);
  std::vector<std::string> args{sub};
  for (const auto& [name, value] : words) {
    args.push_back(name);
    args.push_back(value);
  }
  return args;
}

ParsedCommand with_value(const std::string& sub, const std::string& flag,
                         const std::string& value) {
  std::vector<std::string> args = base_command(sub, flag);
  args.push_back(flag + "=" + value);
  return parse_words(args);
}

// Accepted as far as the ranges go: a command, or (on a machine with little memory) a refusal
// by the memory estimate, which is not about the flag's range.
void check_accepted(const std::string& sub, const std::string& flag, const std::string& value) {
  const ParsedCommand p = with_value(sub, flag, value);
  INFO("cvgnn " << sub << " " << flag << "=" << value << ": " << p.message);
  CHECK((p.kind != CommandKind::kError || Contains("of memory (").match(p.message)));
}

void check_rejected(const std::string& sub, const std::string& flag, const std::string& value) {
  const ParsedCommand p = with_value(sub, flag, value);
  INFO("cvgnn " << sub << " " << flag << "=" << value << ": " << p.message);
  CHECK(p.kind == CommandKind::kError);
  CHECK(p.exit_code == kExitUsage);
  CHECK_THAT(p.message, Contains(flag + ":"));
}

const std::vector<std::string> kSubs = {"train", "eval", "rollout", "sweep", "demo"};

// (subcommand, flag) -> the range its help states.
std::map<std::pair<std::string, std::string>, Range> help_ranges() {
  std::map<std::pair<std::string, std::string>, Range> ranges;
  for (const std::string& sub : kSubs) {
    const ParsedCommand help = parse_words({sub, "--help"});
    REQUIRE(help.kind == CommandKind::kHelp);
    const auto flags = help_flags(help.message);
    CHECK(flags.size() >= 4);
    for (const auto& [name, f] : flags) {
      INFO("cvgnn " << sub << " --help: " << name << " " << f.type << f.description);
      // Every numeric flag states its range.
      if (f.type == "INT" || f.type == "UINT" || f.type == "NUM") CHECK(f.has_range);
      if (f.has_range) ranges[{sub, name}] = f.range;
    }
  }
  return ranges;
}

}  // namespace

TEST_CASE("every range the help states is the parser's, probed on both sides of each bound",
          "[cli][ranges]") {
  const auto ranges = help_ranges();
  CHECK(ranges.size() >= 50);
  for (const auto& [key, range] : ranges) {
    const auto& [sub, flag] = key;
    INFO("cvgnn " << sub << " " << flag << " in " << range.text());
    const ParsedCommand help = parse_words({sub, "--help"});
    const std::string type = help_flags(help.message).at(flag).type;
    if (type == "INT" || type == "UINT") {
      REQUIRE(range.open == "[");
      check_accepted(sub, flag, range.lo);
      check_accepted(sub, flag, range.hi);
      check_rejected(sub, flag, add_one(range.lo, -1));
      check_rejected(sub, flag, add_one(range.hi, +1));
    } else {
      REQUIRE(type == "NUM");
      double lo = 0, hi = 0;
      REQUIRE(std::sscanf(range.lo.c_str(), "%lf", &lo) == 1);
      REQUIRE(std::sscanf(range.hi.c_str(), "%lf", &hi) == 1);
      if (range.open == "(") {
        check_rejected(sub, flag, range.lo);
        check_accepted(sub, flag, real_text(std::nextafter(lo, hi)));
      } else {
        check_accepted(sub, flag, range.lo);
        check_rejected(sub, flag, real_text(std::nextafter(lo, -INFINITY)));
      }
      check_accepted(sub, flag, range.hi);
      check_rejected(sub, flag, real_text(std::nextafter(hi, INFINITY)));
    }
  }
}

TEST_CASE("docs/reliability.md's table of ranges states the help's ranges", "[cli][ranges]") {
  const auto ranges = help_ranges();
  // The table under "### Ranges": | `--flag` (sub, sub) | range | why |.
  const std::string docs = core::read_file(std::string(CVGNN_SOURCE_DIR) + "/docs/reliability.md");
  const size_t start = docs.find("\n### Ranges\n");
  REQUIRE(start != std::string::npos);
  const size_t end = docs.find("\n### ", start + 1);
  std::istringstream table(docs.substr(start, end - start));
  std::map<std::pair<std::string, std::string>, std::string> documented;
  const std::regex flag_pattern("`(--[a-z-]+)`");
  const std::regex subs_pattern(R"(\(([a-z, ]+)\))");
  int rows = 0;
  for (std::string line; std::getline(table, line);) {
    if (line.rfind("| `--", 0) != 0) continue;
    const size_t bar = line.find('|', 1);
    const std::string first = line.substr(1, bar - 1);
    const std::string second = line.substr(bar + 1, line.find('|', bar + 1) - bar - 1);
    std::smatch m;
    if (!std::regex_search(second, m, kRangePattern)) continue;  // a choice, not a range
    ++rows;
    const std::string stated =
        std::string(m[1]) + std::string(m[2]) + ", " + std::string(m[3]) + "]";
    std::vector<std::string> subs;
    if (std::regex_search(first, m, subs_pattern)) {
      std::istringstream list(m[1].str());
      for (std::string s; std::getline(list, s, ',');)
        subs.push_back(s.substr(s.find_first_not_of(' ')));
    }
    for (auto it = std::sregex_iterator(first.begin(), first.end(), flag_pattern);
         it != std::sregex_iterator(); ++it) {
      const std::string flag = (*it)[1];
      bool applies = false;
      for (const std::string& sub : kSubs) {
        if (!subs.empty() && std::find(subs.begin(), subs.end(), sub) == subs.end()) continue;
        if (!ranges.count({sub, flag})) {
          INFO(line);
          CHECK(subs.empty());  // a subcommand named in the row has the flag
          continue;
        }
        applies = true;
        INFO(line);
        CHECK_FALSE(documented.count({sub, flag}));  // one row per flag and subcommand
        documented[{sub, flag}] = stated;
      }
      INFO(line);
      CHECK(applies);
    }
  }
  CHECK(rows >= 20);
  for (const auto& [key, range] : ranges) {
    INFO("cvgnn " << key.first << " " << key.second << " in " << range.text());
    REQUIRE(documented.count(key));
    CHECK(documented.at(key) == range.text());
  }
}

TEST_CASE("write errors on standard output are failures with the reason", "[cli][output]") {
  // Through the runner: a stream that cannot be written.
  std::ostringstream bad, err;
  bad.setstate(std::ios::badbit);
  CHECK(run_command(parse_line("--help"), bad, err) == kExitFailure);
  CHECK_THAT(err.str(), Contains("cannot write to standard output"));
  const fs::path dir = scratch("output");
  std::ostringstream bad_run, run_err;
  bad_run.setstate(std::ios::badbit);
  CHECK(run_command(parse_line("eval --controller nominal --agents 5 --episodes 1 --steps 2 "
                               "--out " +
                               (dir / "eval").string()),
                    bad_run, run_err) == kExitFailure);
  CHECK_THAT(run_err.str(), Contains("cvgnn eval: cannot write to standard output"));

  // Through the binary: stdout on a full device, or closed.
  Run r = run_redirected("--help", ">/dev/full");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("cannot write to standard output: No space left on device"));
  r = run_redirected("rollout --help", ">&-");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("cannot write to standard output"));
  r = run_redirected(
      "rollout --controller nominal --agents 5 --steps 2 --out " + (dir / "t.csv").string(),
      ">/dev/full");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("cvgnn rollout: cannot write to standard output"));
  CHECK(fs::exists(dir / "t.csv"));  // the work itself was done
  // A closed stdout is not handed to a file the run opens: the messages never land in the
  // trajectory (or the lock file).
  const fs::path closed = dir / "closed.csv";
  r = run_redirected("rollout --controller nominal --agents 5 --steps 2 --out " + closed.string(),
                     ">&-");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("cannot write to standard output: Bad file descriptor"));
  const std::string csv = core::read_file(closed.string());
  CHECK(csv.rfind("step,", 0) == 0);
  CHECK_THAT(csv, !Contains("wrote"));
  // A usage error stays a usage error.
  r = run_redirected("eval --controller nominal --agents 2 --out x", ">/dev/full");
  CHECK(r.exit_code == 2);
  fs::remove_all(dir);
}

TEST_CASE("optimizer names are checked at parse time, before any directory is made",
          "[cli][values]") {
  const std::string train = "train --arch invariant --layers 1 --width 2 --out m.json";
  check_usage_error(parse_line(train + " --optimizer nlopt:NOPE"), {"--optimizer", "NOPE"});
  // Derivative-free algorithms cannot use the gradients.
  check_usage_error(parse_line(train + " --optimizer nlopt:LN_COBYLA"),
                    {"--optimizer", "LN_COBYLA"});
  CHECK(parse_line(train + " --optimizer nlopt:LD_LBFGS").kind == CommandKind::kTrain);
  CHECK(parse_line(train + " --optimizer nlopt:LD_MMA").kind == CommandKind::kTrain);

  const fs::path dir = scratch("optimizer");
  const Run r = run_redirected(
      "train --arch invariant --layers 1 --width 2 --episodes 1 "
      "--optimizer nlopt:NOPE --checkpoint " +
          (dir / "ck").string() + " --out " + (dir / "m.json").string(),
      ">/dev/null");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains("--optimizer"));
  CHECK_FALSE(fs::exists(dir));
}

TEST_CASE("path components and lengths are checked at parse time, naming the flag",
          "[cli][paths]") {
  const std::string name_max(NAME_MAX, 'a'), too_long(NAME_MAX + 1, 'a');
  // A component of any path flag longer than a file name can be.
  check_usage_error(parse_line("eval --controller nominal --out " + too_long), {"--out", "255"});
  check_usage_error(parse_line("eval --controller nominal --out d/" + too_long + "/e"),
                    {"--out", "255"});
  check_usage_error(parse_line("rollout --controller nominal --html " + too_long + ".html"),
                    {"--html"});
  check_usage_error(parse_line("train --arch invariant --layers 1 --width 2 --checkpoint " +
                               too_long + " --out m.json"),
                    {"--checkpoint"});
  check_usage_error(parse_line("eval --model " + too_long + ".json --out x"), {"--model"});
  check_usage_error(parse_line("rollout --compare nominal," + too_long + " --html x.html"),
                    {"--compare"});
  // A directory may have a name of NAME_MAX bytes; a file the command writes leaves room for
  // the names made from it (<out>.lock, <out>.training.json, temporaries).
  CHECK(parse_line("eval --controller nominal --out " + name_max).kind == CommandKind::kEval);
  check_usage_error(parse_line("rollout --controller nominal --out " + name_max), {"--out"});
  check_usage_error(parse_line("train --arch invariant --layers 1 --width 2 --out " + name_max),
                    {"--out"});
  // The whole path.
  std::string deep;
  while (deep.size() <= PATH_MAX) deep += "abcdefghij/";
  check_usage_error(parse_line("eval --controller nominal --out " + deep), {"--out", "bytes"});

  // The longest output file name the parser accepts really is written, with its lock.
  const fs::path dir = scratch("names");
  fs::create_directories(dir);
  std::string longest;
  for (size_t n = NAME_MAX; n > 0; --n) {
    const std::string candidate = (dir / std::string(n, 'b')).string();
    if (parse_line("rollout --controller nominal --out " + candidate).kind ==
        CommandKind::kRollout) {
      longest = candidate;
      break;
    }
  }
  REQUIRE(!longest.empty());
  CHECK(fs::path(longest).filename().string().size() < NAME_MAX);
  const Run r = run_redirected("rollout --controller nominal --agents 5 --steps 2 --out " + longest,
                               ">/dev/null");
  INFO(r.output);
  CHECK(r.exit_code == 0);
  CHECK(fs::exists(longest));
  fs::remove_all(dir);
}

TEST_CASE("configuration errors from flags name the flag", "[cli][values]") {
  // Validation seeds must stay below the test seeds (1000000).
  for (const std::string sub :
       {"train --arch invariant --layers 1 --width 2 --out m.json", "sweep --out x"}) {
    for (const std::string value :
         {"999996", "999999", "1000000", "1000001", "18446744073709551615"}) {
      const ParsedCommand p = parse_line(sub + " --validation-seed " + value);
      INFO(sub << " --validation-seed " << value);
      check_usage_error(p, {"--validation-seed: ", "1000000"});
      CHECK_THAT(p.message, !Contains("DaggerConfig"));
    }
    const ParsedCommand p =
        parse_line(sub + " --validation-episodes 100000 --validation-seed 900001");
    check_usage_error(p, {"--validation-seed: ", "--validation-episodes"});
    CHECK_THAT(p.message, !Contains("DaggerConfig"));
    CHECK(parse_line(sub + " --validation-episodes 100000 --validation-seed 900000").kind !=
          CommandKind::kError);
  }
  // An action scale the model's targets (u / scale) cannot be trained with.
  const std::string train = "train --arch invariant --layers 1 --width 2 --out m.json";
  check_usage_error(parse_line(train + " --action-scale 4.9e-324"), {"--action-scale"});
  check_usage_error(parse_line(train + " --action-scale 1e-7"), {"--action-scale"});
  CHECK(parse_line(train + " --action-scale 1e-6").kind == CommandKind::kTrain);
}

TEST_CASE("seeds: a sign or a missing value is named as such", "[cli][seed]") {
  const std::string eval = "eval --controller nominal --out x";
  check_usage_error(parse_words({"eval", "--controller", "nominal", "--out", "x", "--seed=-0"}),
                    {"--seed", "not an unsigned integer"});
  check_usage_error(parse_words({"eval", "--controller", "nominal", "--out", "x", "--seed=+3"}),
                    {"--seed", "not an unsigned integer"});
  check_usage_error(parse_words({"eval", "--controller", "nominal", "--out", "x", "--seed=--"}),
                    {"--seed", "not a number"});
  check_usage_error(parse_words({"eval", "--controller", "nominal", "--out", "x", "--seed=-"}),
                    {"--seed", "not a number"});
  check_usage_error(parse_line(eval + " --seed -7"), {"--seed", "negative"});
  for (const std::string value : {"-0", "--", "-"}) {
    const ParsedCommand p =
        parse_words({"eval", "--controller", "nominal", "--out", "x", "--seed=" + value});
    INFO(p.message);
    CHECK_THAT(p.message, !Contains("negative"));
  }
}
