// User architectures in model files (the registry), and the model-file limits that keep a small
// or hostile file from allocating a huge model, overflowing a precision or feeding a caller the
// wrong sizes.
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/nn/io/model_registry.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;
using Catch::Contains;

namespace {

// In this process's scratch directory, removed at exit.
std::string temp_path(const std::string& name) {
  static const testing::ScratchDirectory dir("registry");
  return (dir / name).string();
}

std::string edit(const std::string& text, const std::function<void(nlohmann::json&)>& f) {
  auto doc = nlohmann::json::parse(text);
  f(doc);
  return doc.dump();
}

// A user architecture: one ComplexSAGEConv scaled by a gain read from the spec's options.
template <class R>
class ScaledSAGE : public nn::GraphModel<R> {
 public:
  using C = std::complex<R>;
  explicit ScaledSAGE(const nn::ModelSpec& spec)
      : spec_(spec), conv_(spec.in, spec.out, generator()), gain_(R(spec.number("gain"))) {
    this->register_module("conv", conv_);
    if (spec.string("label").empty()) throw Error("ScaledSAGE: empty label");
  }
  using nn::GraphModel<R>::forward;
  Variable<C> forward(const Variable<C>& x, const graph::Graph& g) const override {
    return conv_.forward(x, g) * C(gain_);
  }
  nn::ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return true; }
  nn::ComplexSAGEConv<R>& conv() { return conv_; }

 private:
  static Generator& generator() {
    static Generator gen(7);
    return gen;
  }
  nn::ModelSpec spec_;
  nn::ComplexSAGEConv<R> conv_;
  R gain_;
};

// A factory that builds something other than what the spec asked for.
template <class R>
class WrongSize : public ScaledSAGE<R> {
 public:
  explicit WrongSize(const nn::ModelSpec& spec) : ScaledSAGE<R>(with_out(spec)) {}
  static nn::ModelSpec with_out(nn::ModelSpec s) {
    s.out += 1;
    return s;
  }
};

nn::ModelSpec scaled_spec() {
  nn::ModelSpec s;
  s.arch = "test_scaled_sage";
  s.in = 3;
  s.out = 2;
  s.options = {{"gain", 2.5}, {"label", std::string("demo")}};
  return s;
}

void register_once() {
  static bool done = [] {
    nn::register_architecture<ScaledSAGE>("test_scaled_sage");
    nn::register_architecture<WrongSize>("test_wrong_size");
    return true;
  }();
  (void)done;
}

}  // namespace

TEST_CASE("a registered user architecture saves and loads through load_model", "[registry]") {
  register_once();
  ScaledSAGE<double> model(scaled_spec());
  const std::string path = temp_path("scaled.json");
  nn::save_model(model, path, {{"note", std::string("user model")}, {"epochs", 3.0}});
  auto file = nn::load_model_file<double>(path);
  REQUIRE(file.model->spec().arch == "test_scaled_sage");
  CHECK(file.model->spec().number("gain") == 2.5);
  CHECK(file.model->spec().string("label") == "demo");
  CHECK(std::get<std::string>(file.metadata.at("note")) == "user model");

  Generator gen(31);
  auto g = graph::random_graph(9, gen);
  auto x = Tensor<cdouble>::randn({9, 3}, gen);
  NoGradGuard inference;
  CHECK(file.model->forward(Variable<cdouble>(x), g).value().to_vector() ==
        model.forward(Variable<cdouble>(x), g).value().to_vector());
  // The file's own architecture is what loads; built-ins stay registered.
  const auto names = nn::registered_architectures();
  CHECK(std::find(names.begin(), names.end(), "invariant") != names.end());
  CHECK(std::find(names.begin(), names.end(), "test_scaled_sage") != names.end());
  std::remove(path.c_str());
}

TEST_CASE("registry misuse and unregistered architectures are clear errors", "[registry][errors]") {
  register_once();
  CHECK_THROWS_WITH(nn::register_architecture<ScaledSAGE>("test_scaled_sage"),
                    Contains("already registered"));
  CHECK_THROWS_WITH(nn::register_architecture("", nn::Architecture{}), Contains("empty"));
  ScaledSAGE<float> model(scaled_spec());
  const std::string text = nn::model_to_json<float>(model);
  CHECK_THROWS_WITH(
      nn::model_from_json<float>(edit(text, [](auto& d) { d["spec"]["arch"] = "my_gat"; })),
      Contains("unknown architecture \"my_gat\"") && Contains("\"invariant\"") &&
          Contains("register_architecture"));
  // A factory error (a bad option) is reported as a model-file error.
  CHECK_THROWS_WITH(nn::model_from_json<float>(
                        edit(text, [](auto& d) { d["spec"]["options"]["gain"] = "high"; })),
                    Contains("model file: ") && Contains("\"gain\" is not a number"));
  CHECK_THROWS_WITH(
      nn::model_from_json<float>(edit(text, [](auto& d) { d["spec"]["options"].erase("label"); })),
      Contains("no option \"label\""));
  // A factory that builds other sizes than the spec's.
  CHECK_THROWS_WITH(nn::model_from_json<float>(
                        edit(text, [](auto& d) { d["spec"]["arch"] = "test_wrong_size"; })),
                    Contains("the factory built"));
}

TEST_CASE("load_parameters fills an existing module of any architecture", "[registry]") {
  Generator gen(32);
  nn::InvariantGNN<double> a(8, 2, gen), b(8, 2, gen);
  const std::string path = temp_path("params.json");
  nn::save_model(a, path);
  nn::load_parameters(b, path);
  CHECK(nn::model_to_json<double>(b) == nn::model_to_json<double>(a));
  nn::InvariantGNN<double> wider(16, 2, gen);
  CHECK_THROWS_WITH(nn::load_parameters(wider, path),
                    Contains(path) && Contains("expected [6, 16]"));
  std::remove(path.c_str());
}

TEST_CASE("model files cannot make the loader allocate a huge model", "[model-file][limits]") {
  Generator gen(33);
  nn::InvariantGNN<float> small(8, 2, gen);
  const std::string good = nn::model_to_json<float>(small);
  const auto start = std::chrono::steady_clock::now();
  // The spec claims a model of ~10^9 parameters while the file lists a few: refused from the
  // spec alone, before anything is allocated.
  for (const auto& size : {std::pair{4096, 16}, {4096, 1024}, {65536, 3}}) {
    const int width = size.first, layers = size.second;
    const std::string bomb = edit(good, [&](auto& d) {
      d["spec"]["width"] = width;
      d["spec"]["layers"] = layers;
    });
    CHECK_THROWS_WITH(nn::model_from_json<float>(bomb), Contains("more than the limit"));
  }
  // A parameter entry whose shape claims 2^32 values with no data behind them.
  CHECK_THROWS_WITH(nn::model_from_json<float>(edit(good,
                                                    [](auto& d) {
                                                      d["parameters"][0]["shape"] = {65536, 65536};
                                                    })),
                    Contains("more values than the limit"));
  // An absurd extent or rank, or an extent beyond int64.
  CHECK_THROWS_WITH(
      nn::model_from_json<float>(
          edit(good,
               [](auto& d) {
                 d["parameters"][0]["shape"] = nlohmann::json::array({1, 1, 1, 1, 1, 1, 1, 1, 1});
               })),
      Contains("at most 8 extents"));
  CHECK_THROWS_WITH(
      nn::model_from_json<float>(
          edit(good, [](auto& d) { d["parameters"][0]["shape"][0] = 18446744073709551615ULL; })),
      Contains("outside"));
  // Limits the caller sets.
  nn::ModelFileLimits tight;
  tight.max_parameters = 100;
  CHECK_THROWS_WITH(nn::model_file_from_json<float>(good, {}, tight), Contains("limit of 100"));
  tight = {};
  tight.max_file_bytes = 1000;
  CHECK_THROWS_WITH(nn::model_file_from_json<float>(good, {}, tight), Contains("limit of 1000"));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  INFO("all refusals took " << seconds << " s");
  CHECK(seconds < 30);  // generous: a real allocation of these models takes minutes or fails
}

TEST_CASE("values that overflow the target precision are errors", "[model-file][limits]") {
  Generator gen(34);
  nn::InvariantGNN<double> model(8, 2, gen);
  std::string text = nn::model_to_json<double>(model);
  text = edit(text, [](auto& d) {
    d["parameters"][3]["data"][5] = 1e39;
    // Resealed, so that the precision check, not the checksum, decides.
    d["checksum"] = "crc32:" + core::crc32_hex(core::crc32(d["parameters"].dump()));
  });
  CHECK_THROWS_WITH(nn::model_from_json<float>(text), Contains("convs.1.weight") &&
                                                          Contains("value 5") &&
                                                          Contains("overflows float32"));
  CHECK_NOTHROW(nn::model_from_json<double>(text));  // fits a double
}

TEST_CASE("the caller's input and output sizes are checked before building", "[model-file]") {
  Generator gen(35);
  nn::BaselineGNN<float> base(8, 2, gen, 6, 1);  // a baseline with one output
  const std::string text = nn::model_to_json<float>(base);
  nn::ModelRequirements swarm{false, 6, 2};
  CHECK_THROWS_WITH(nn::model_from_json<float>(text, swarm),
                    Contains("returns 1 output channels, the caller reads 2"));
  swarm.out = 1;
  swarm.in = 3;
  CHECK_THROWS_WITH(nn::model_from_json<float>(text, swarm), Contains("takes 6 input channels"));
  swarm.in = 6;
  swarm.complex_features = true;
  CHECK_THROWS_WITH(nn::model_from_json<float>(text, swarm), Contains("takes real features"));
  swarm.complex_features = false;
  CHECK_NOTHROW(nn::model_from_json<float>(text, swarm));
}

TEST_CASE("model files that are not regular files are refused at once", "[model-file][limits]") {
  CHECK_THROWS_WITH(nn::load_model<float>("/dev/zero"),
                    Contains("/dev/zero") && Contains("not a regular file"));
  const std::string fifo = temp_path("fifo");
  std::remove(fifo.c_str());
  REQUIRE(mkfifo(fifo.c_str(), 0600) == 0);
  CHECK_THROWS_WITH(nn::load_model<float>(fifo), Contains("not a regular file"));
  std::remove(fifo.c_str());
  const testing::ScratchDirectory dir;
  CHECK_THROWS_WITH(nn::load_model<float>(dir.path().string()), Contains("not a regular file"));
}
