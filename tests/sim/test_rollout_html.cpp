// The rollout viewer page (sim/eval/rollout_html.h) and `cvgnn rollout --html` / `--compare`. The
// page itself is run in a headless browser by test_viewer.py (ctest label "browser").
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/file_io.h"
#include "cvgnn/app/command_line.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

SwarmConfig small_env(int64_t agents) {
  SwarmConfig env;
  env.num_agents = agents;
  env.choose_reset_for_size();
  return env;
}

// The JSON embedded in a page (between the data script's tags).
nlohmann::json page_data(const std::string& page) {
  const std::string open = "<script type=\"application/json\" id=\"cvgnn-data\">";
  const size_t begin = page.find(open);
  REQUIRE(begin != std::string::npos);
  const size_t end = page.find("</script>", begin);
  REQUIRE(end != std::string::npos);
  return nlohmann::json::parse(page.substr(begin + open.size(), end - begin - open.size()));
}

double four_digits(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return std::strtod(buf, nullptr);
}

ParsedCommand parse(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> args;
  for (std::string word; in >> word;) args.push_back(word);
  return parse_command_line(args);
}

}  // namespace

TEST_CASE("the recorder keeps every k-th state and the last", "[viewer]") {
  const SwarmConfig env = small_env(12);
  RolloutOptions options;
  options.steps = 10;
  for (const int64_t every : {1, 3, 5, 10, 25}) {
    INFO("every " << every);
    const RolloutRecording r = record_actor("nominal", false, env, 7, options, every);
    std::vector<int64_t> expected;
    for (int64_t t = 0; t <= options.steps; t += every) expected.push_back(t);
    if (expected.back() != options.steps) expected.push_back(options.steps);
    CHECK(r.frame_steps == expected);
    CHECK(r.frames.size() == expected.size());
    CHECK(r.every == every);
    REQUIRE(r.variance.size() == size_t(options.steps + 1));
    // The same episode as a plain rollout that keeps its trajectory.
    RolloutOptions keep = options;
    keep.record_trajectory = true;
    const RolloutResult full = rollout(env, 7, NominalController(env), keep);
    for (size_t f = 0; f < r.frames.size(); ++f)
      CHECK(r.frames[f].positions == full.trajectory.states[size_t(r.frame_steps[f])].positions);
    CHECK(r.variance.front() == velocity_variance(full.trajectory.states.front().velocities));
    CHECK(r.variance.back() == full.final_variance);
    CHECK(r.cost == full.cost);
    const RolloutRecording again = recording_from_result("nominal", full, every);
    CHECK(again.frame_steps == r.frame_steps);
    CHECK(again.variance == r.variance);
  }
  CHECK_THROWS_AS(RolloutRecorder("x", 10, 0), core::Error);
}

TEST_CASE("the page embeds every frame, rounded to 4 digits, and nothing can close its script",
          "[viewer]") {
  const SwarmConfig env = small_env(9);
  RolloutOptions options;
  options.steps = 6;
  std::vector<RolloutRecording> runs = {record_actor("nominal", false, env, 3, options, 2),
                                        record_actor("decentralized", false, env, 3, options, 2)};
  runs[1].name = "evil </script><script>alert(1)</script> & name";
  const std::string page = rollout_page_html(runs, env, 3, "title <b>&</b>");
  // The only closing script tags are the page's own three.
  size_t closings = 0;
  for (size_t at = 0; (at = page.find("</script>", at)) != std::string::npos; ++at) ++closings;
  CHECK(closings == 3);
  CHECK_THAT(page, Contains("title &lt;b&gt;&amp;&lt;/b&gt;"));
  const nlohmann::json data = page_data(page);
  CHECK(data["num_agents"] == 9);
  CHECK(data["steps"] == 6);
  CHECK(data["every"] == 2);
  CHECK(data["frame_steps"] == nlohmann::json::array({0, 2, 4, 6}));
  REQUIRE(data["runs"].size() == 2);
  CHECK(data["runs"][1]["name"] == runs[1].name);
  for (size_t k = 0; k < 2; ++k) {
    const auto& run = data["runs"][k];
    REQUIRE(run["frames"].size() == 4);
    CHECK(run["variance"].size() == 7);
    for (size_t f = 0; f < 4; ++f) {
      const auto& frame = run["frames"][f];
      REQUIRE(frame.size() == 9 * 5);
      const SwarmState& s = runs[k].frames[f];
      for (size_t i = 0; i < 9; ++i) {
        CHECK(frame[5 * i].get<double>() == four_digits(s.positions[i].real()));
        CHECK(frame[5 * i + 1].get<double>() == four_digits(s.positions[i].imag()));
        CHECK(frame[5 * i + 2].get<double>() == four_digits(s.velocities[i].real()));
        CHECK(frame[5 * i + 3].get<double>() == four_digits(s.velocities[i].imag()));
        CHECK(frame[5 * i + 4].get<double>() == four_digits(s.thetas[i]));
      }
    }
  }
  // Each agent and frame costs about 36 bytes, as documented.
  const double estimate = rollout_page_bytes(2, 4, 9, 6);
  CHECK(double(page.size()) < estimate * 1.5);
  CHECK(double(page.size()) > (estimate - 40e3) * 0.5);
}

TEST_CASE("pages of mismatched recordings are refused", "[viewer]") {
  const SwarmConfig env = small_env(9);
  RolloutOptions options;
  options.steps = 4;
  const RolloutRecording a = record_actor("nominal", false, env, 3, options, 1);
  const RolloutRecording b = record_actor("nominal", false, env, 3, options, 2);
  CHECK_THROWS_WITH(rollout_page_html({a, b}, env, 3), Contains("other frames"));
  CHECK_THROWS_WITH(rollout_page_html({}, env, 3), Contains("no recording"));
  CHECK_THROWS_WITH(rollout_page_html({a}, small_env(10), 3), Contains("10 agents"));
  RolloutRecording short_series = a;
  short_series.variance.pop_back();
  CHECK_THROWS_WITH(rollout_page_html({a, short_series}, env, 3), Contains("variances"));
  CHECK_THROWS_WITH(record_actor("central", false, env, 3, options, 1), Contains("nominal"));
}

TEST_CASE("rollout --html and --compare: flags and their checks", "[viewer][cli]") {
  const ParsedCommand one = parse("rollout --controller nominal --html p.html --html-every 4");
  REQUIRE(one.kind == CommandKind::kRollout);
  CHECK(one.rollout.html == "p.html");
  CHECK(one.rollout.out.empty());
  CHECK(one.rollout.html_every == 4);
  const ParsedCommand cmp = parse("rollout --compare nominal,a.json,decentralized --html p.html");
  REQUIRE(cmp.kind == CommandKind::kRollout);
  CHECK(cmp.rollout.compare == std::vector<std::string>{"nominal", "a.json", "decentralized"});
  for (const auto& [line, part] : std::vector<std::pair<std::string, std::string>>{
           {"rollout --controller nominal", "--html"},
           {"rollout --compare nominal,x.json", "--html"},
           {"rollout --compare nominal,,x.json --html p.html", "empty entry"},
           {"rollout --compare nominal --model m.json --html p.html", "--compare"},
           {"rollout --compare nominal --out t.csv --html p.html", "--out"},
           {"rollout --controller nominal --out t.csv --html-every 2", "--html-every needs"},
           {"rollout --controller nominal --html p.html --html-every 0", "--html-every"},
           {"rollout --controller nominal --html p.html --steps 10000000 --agents 1000",
            "--html-every"}}) {
    INFO(line);
    const ParsedCommand p = parse(line);
    INFO(p.message);
    CHECK(p.kind == CommandKind::kError);
    CHECK(p.exit_code == kExitUsage);
    CHECK_THAT(p.message, Contains(part));
  }
  // A model in the list that does not exist is found before any work.
  const testing::ScratchDirectory scratch;
  CHECK_THAT(check_paths(parse("rollout --compare nominal,/nonexistent/m.json --html " +
                               (scratch / "unused.html").string())),
             Contains("/nonexistent/m.json"));
  CHECK_THAT(check_paths(parse("rollout --controller nominal --out /tmp/cvgnn_same.x --html "
                               "/tmp/cvgnn_same.x")),
             Contains("also the --out"));
}

TEST_CASE("cvgnn rollout --html writes the page and the CSV of the same episode", "[viewer][cli]") {
  const testing::ScratchDirectory scratch;
  const fs::path& dir = scratch.path();
  const std::string page_path = (dir / "p.html").string(), csv_path = (dir / "t.csv").string();
  const ParsedCommand c = parse(
      "rollout --controller nominal --agents 10 --steps 5 --seed 11 "
      "--html " +
      page_path + " --out " + csv_path);
  REQUIRE(c.kind == CommandKind::kRollout);
  std::ostringstream out, err;
  REQUIRE(run_command(c, out, err) == kExitSuccess);
  const nlohmann::json data = page_data(core::read_file(page_path));
  CHECK(data["seed"] == 11);
  CHECK(data["frame_steps"].size() == 6);
  // The CSV holds the same states: step 5, agent 3's x.
  std::istringstream csv(core::read_file(csv_path));
  std::string line;
  int64_t rows = 0;
  double x53 = NAN;
  std::getline(csv, line);  // header
  while (std::getline(csv, line)) {
    ++rows;
    int64_t step = 0, agent = 0;
    double time = 0, x = 0;
    REQUIRE(std::sscanf(line.c_str(), "%ld,%lf,%ld,%lf", &step, &time, &agent, &x) == 4);
    if (step == 5 && agent == 3) x53 = x;
  }
  CHECK(rows == 6 * 10);
  CHECK(data["runs"][0]["frames"][5][5 * 3].get<double>() == four_digits(x53));
}
