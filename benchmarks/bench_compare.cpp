// cvgnn's half of the side-by-side comparison with PyTorch (benchmarks/torch_compare.py, run by
// `make bench-compare`). For every case it writes the shared input the PyTorch script rebuilds
// the same computation from (graph, features, targets, weights) together with cvgnn's output,
// loss and weight gradients, so the script can check that both really compute the same thing;
// then it times forward and a training step (forward + loss + backward + Adam) and writes the
// times to the same file.
//
// Usage: bench_compare OUT_DIR [--quick]
// Graphs: as bench_nn (100 nodes uniform in a disk of radius sqrt(10), edges closer than 1,
// random frames); batches collate 32 of them; the scaled case has 100 000 nodes in a disk of
// radius sqrt(10^4) = 100 (the same density, about 0.8M edges).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "benchmark_graphs.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/nn/nn.h"

using namespace cvgnn;
using namespace cvgnn::core;
using json = nlohmann::json;

namespace {

graph::Graph case_graph(int64_t graphs, int64_t nodes) {
  // The density of the 100-node case: 100 nodes per disk of radius sqrt(10).
  if (nodes > 100) return benchmarks::disk_graph(7, nodes, std::sqrt(10.0 * double(nodes) / 100.0));
  return benchmarks::paper_graph_batch(graphs);
}

// Median wall time in microseconds of f() over repetitions filling about `budget` seconds.
template <class F>
double time_us(F f, double budget) {
  using clock = std::chrono::steady_clock;
  f();  // warm-up (caches, allocator)
  std::vector<double> samples;
  const auto start = clock::now();
  while (samples.size() < 5 ||
         (std::chrono::duration<double>(clock::now() - start).count() < budget &&
          samples.size() < 10000)) {
    const auto t0 = clock::now();
    f();
    samples.push_back(std::chrono::duration<double, std::micro>(clock::now() - t0).count());
  }
  std::nth_element(samples.begin(), samples.begin() + samples.size() / 2, samples.end());
  return samples[samples.size() / 2];
}

template <class T>
json flat(const Tensor<T>& t) {
  json out = json::array();
  for (const T& v : t.storage()) {
    if constexpr (is_complex_v<T>) {
      out.push_back(double(v.real()));
      out.push_back(double(v.imag()));
    } else {
      out.push_back(double(v));
    }
  }
  return out;
}

template <class Model, class In, class Out, class Loss>
json run_case(const std::string& name, const graph::Graph& g, Model& model, const Tensor<In>& x,
              const Tensor<Out>& target, Loss loss_fn, double budget) {
  json c;
  c["name"] = name;
  c["spec"] = {{"arch", model.spec().arch},
               {"layers", model.spec().layers},
               {"width", model.spec().width},
               {"in", model.spec().in},
               {"out", model.spec().out}};
  c["nodes"] = g.num_nodes();
  c["edges"] = g.num_edges();
  c["graph"] = {{"src", g.src().values()}, {"dst", g.dst().values()}};
  std::vector<double> rot_re, rot_im;
  for (const auto& r : g.rotations()) {
    rot_re.push_back(r.real());
    rot_im.push_back(r.imag());
  }
  c["graph"]["rot_re"] = rot_re;
  c["graph"]["rot_im"] = rot_im;
  c["graph"]["phi"] = g.angles();
  c["x"] = flat(x);
  c["target"] = flat(target);
  c["model"] = json::parse(nn::model_to_json<float>(model, model.spec()));
  // Reference values from the initial weights (before any Adam step).
  {
    model.zero_grad();
    auto y = model.forward(Variable<In>(x), g);
    auto loss = loss_fn(y, Variable<Out>(target));
    loss.backward();
    c["reference"]["output"] = flat(y.value());
    c["reference"]["loss"] = double(loss.value().item());
    for (const auto& np : model.named_parameters())
      std::visit([&](const auto& v) { c["reference"]["grads"][np.name] = flat(v.grad()); },
                 np.parameter);
    model.zero_grad();
  }
  const Variable<In> xv(x);
  const Variable<Out> tv(target);
  c["cvgnn_forward_us"] = time_us(
      [&] {
        NoGradGuard inference;
        auto y = model.forward(xv, g);
      },
      budget);
  nn::Adam<float> adam(model.parameters(), {1e-3});
  c["cvgnn_train_step_us"] = time_us(
      [&] {
        adam.zero_grad();
        auto loss = loss_fn(model.forward(xv, g), tv);
        loss.backward();
        adam.step();
      },
      budget);
  std::fprintf(stderr, "%-28s forward %10.1f us   train step %10.1f us\n", name.c_str(),
               c["cvgnn_forward_us"].get<double>(), c["cvgnn_train_step_us"].get<double>());
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_compare OUT_DIR [--quick]\n");
    return 2;
  }
  const std::string out = argv[1];
  const bool quick = argc > 2 && std::string(argv[2]) == "--quick";
  const double budget = quick ? 0.05 : 0.5;
  std::filesystem::create_directories(out);
  struct Case {
    int64_t layers, width, graphs, nodes;
  };
  std::vector<Case> cases = {{2, 8, 1, 100},  {3, 16, 1, 100},  {4, 32, 1, 100},
                             {2, 8, 32, 100}, {3, 16, 32, 100}, {4, 32, 32, 100}};
  if (!quick) cases.push_back({2, 32, 1, 100000});
  for (const Case& k : cases) {
    const graph::Graph g = case_graph(k.graphs, k.nodes);
    const std::string size = std::to_string(k.layers) + "x" + std::to_string(k.width) + "_" +
                             (k.nodes > 100 ? "100k" : (k.graphs == 1 ? "g1" : "g32"));
    Generator gen(11);
    {
      nn::InvariantGNN<float> model(k.width, k.layers, gen);
      for (auto& act :
           model.activations) {  // nonzero biases and phases exercise the whole activation
        act->bias.mutable_value() = Tensor<float>::uniform({k.width}, gen, -0.5, 0.5);
        act->phase.mutable_value() = Tensor<float>::uniform({k.width}, gen, -1, 1);
      }
      auto x = Tensor<cfloat>::randn({g.num_nodes(), 3}, gen);
      auto t = Tensor<cfloat>::randn({g.num_nodes(), 1}, gen);
      json c = run_case(
          "invariant_" + size, g, model, x, t,
          [](const auto& y, const auto& tt) { return nn::mean_squared_modulus(y, tt); }, budget);
      nn::write_file_atomically(out + "/invariant_" + size + ".json", c.dump());
    }
    {
      nn::BaselineGNN<float> model(k.width, k.layers, gen);
      auto x = Tensor<float>::randn({g.num_nodes(), 6}, gen);
      auto t = Tensor<float>::randn({g.num_nodes(), 2}, gen);
      json c = run_case(
          "baseline_" + size, g, model, x, t,
          [](const auto& y, const auto& tt) { return nn::mean_squared_norm(y, tt); }, budget);
      nn::write_file_atomically(out + "/baseline_" + size + ".json", c.dump());
    }
  }
  return 0;
}
