// cvgnn's half of the side-by-side comparison with PyTorch (benchmarks/torch_compare.py, run by
// `make bench-compare`). For every case it writes the shared input the PyTorch script rebuilds
// the same computation from (graph, features, targets, weights) together with cvgnn's output,
// loss and weight gradients, so the script can check that both really compute the same thing;
// then it times forward and a training step (forward + loss + backward + Adam) and writes the
// times to the same file.
//
// Usage: bench_compare OUT_DIR [--quick]     write every case and time it
//        bench_compare --time CASE [--budget SECONDS]
//                                           rebuild one case, time it, print {"forward_us",
//                                           "step_us", "peak_rss_kib"} as JSON: torch_compare.py
//                                           runs each case in its own process this way, in
//                                           rounds alternating with PyTorch's, so that both see
//                                           the same machine and the peak RSS is that case's.
//        either form with --threads N          cvgnn on N threads (core::set_num_threads;
//                                           default: CVGNN_NUM_THREADS, else 1)
// Models: the paper's InvariantGNN ("invariant") and BaselineGNN ("baseline") at every size, and
// at the paper sizes (100-node graphs) the toolkit's ComplexGCNConv ("gcn") and 4-head
// ComplexGATConv ("gat") models of toolkit_models.h, the ones bench_toolkit times, and its
// edge-conditioned stacks of SO2TensorProductConv ("so2_tp"), SO2Conv ("so2_conv"),
// InvariantGatedConv ("gated") and PairAttentionConv ("pair_attention"), whose graphs carry the
// relative positions r_ij as edge attribute 0 (exported as graph.attr_re / attr_im); their cases
// also describe the layer stack ("stack": type, orders, heads, slope, radial basis, ...) for the
// PyTorch rebuild.
// Graphs: as bench_nn (100 nodes uniform in a disk of radius sqrt(10), edges closer than 1,
// random frames); batches collate 32 of them; the scaled case has 100 000 nodes in a disk of
// radius sqrt(10^4) = 100 (the same density, about 1M edges), numbered by graph::spatial_order
// (the "_random" variant, timed by cvgnn only, keeps the random numbering); the 1M case (cvgnn
// only) has 1 000 000 nodes at the same density (about 10M edges).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include "benchmark_graphs.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/nn.h"
#include "toolkit_models.h"

using namespace cvgnn;
using namespace cvgnn::core;
using json = nlohmann::json;

namespace {

struct CaseSize {
  int64_t layers, width, graphs, nodes;
  bool spatially_ordered = true;
  std::string name() const {
    const std::string scaled = nodes >= 1000000 ? "1m" : "100k";
    return std::to_string(layers) + "x" + std::to_string(width) + "_" +
           (nodes > 100 ? scaled + (spatially_ordered ? "" : "_random")
                        : (graphs == 1 ? "g1" : "g32"));
  }
};

const std::vector<CaseSize>& all_sizes() {
  static const std::vector<CaseSize> sizes = {
      {2, 8, 1, 100},     {3, 16, 1, 100},           {4, 32, 1, 100},
      {2, 8, 32, 100},    {3, 16, 32, 100},          {4, 32, 32, 100},
      {2, 32, 1, 100000}, {2, 32, 1, 100000, false}, {2, 32, 1, 1000000}};
  return sizes;
}

// The architectures timed at size k: the toolkit's only at the paper sizes.
std::vector<std::string> case_archs(const CaseSize& k) {
  if (k.nodes > 100) return {"invariant", "baseline"};
  return {"invariant", "baseline", "gcn", "gat", "so2_tp", "so2_conv", "gated", "pair_attention"};
}

// The edge-conditioned architectures: their graphs carry the relative positions.
bool is_conditioned(const std::string& arch) {
  return arch == "so2_tp" || arch == "so2_conv" || arch == "gated" || arch == "pair_attention";
}

bool is_toolkit(const std::string& arch) {
  return arch == "gcn" || arch == "gat" || is_conditioned(arch);
}

// The random-order row compares cvgnn with itself, and the 1M case would need a ~1 GB JSON file
// for PyTorch's side: both are timed in cvgnn only (at every thread count, by torch_compare.py).
bool compared_with_torch(const CaseSize& k) {
  return k.spatially_ordered && k.nodes <= 100000;
}

graph::Graph case_graph(const CaseSize& k, bool relative_positions = false) {
  if (k.nodes > 100) return benchmarks::scaled_graph(k.spatially_ordered, k.nodes);
  return benchmarks::paper_graph_batch(k.graphs, relative_positions);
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

// Times forward (inference) and a training step (forward + loss + backward + Adam).
template <class Model, class In, class Out, class Loss>
std::pair<double, double> time_case(const graph::Graph& g, Model& model, const Tensor<In>& x,
                                    const Tensor<Out>& target, Loss loss_fn, double budget) {
  const Variable<In> xv(x);
  const Variable<Out> tv(target);
  const double forward = time_us(
      [&] {
        NoGradGuard inference;
        auto y = model.forward(xv, g);
      },
      budget);
  nn::Adam<float> adam(model.parameters(), {1e-3});
  const double step = time_us(
      [&] {
        adam.zero_grad();
        auto loss = loss_fn(model.forward(xv, g), tv);
        loss.backward();
        adam.step();
      },
      budget);
  return {forward, step};
}

// The toolkit model's layers in order, with what PyTorch needs beyond the weights.
json layer_stack(const benchmarks::ToolkitModel& model) {
  json stack = json::array();
  for (const auto* layer : model.stages()) {
    if (const auto* gat = dynamic_cast<const nn::ComplexGATConv<float>*>(layer)) {
      const nn::GATOptions& o = gat->options();
      if (!o.concat || o.self_loops || o.bias)
        throw Error(
            "bench_compare: the PyTorch GAT has concatenated heads, no self loops, no bias");
      stack.push_back({{"type", "gat"}, {"heads", o.heads}, {"negative_slope", o.negative_slope}});
    } else if (dynamic_cast<const nn::ComplexGCNConv<float>*>(layer)) {
      stack.push_back({{"type", "gcn"}});
    } else if (const auto* gate = dynamic_cast<const nn::NormGate<float>*>(layer)) {
      stack.push_back({{"type", "norm_gate"}, {"orders", gate->orders().to_string()}});
    } else if (const auto* tp = dynamic_cast<const nn::SO2TensorProductConv<float>*>(layer)) {
      const nn::TensorProductOptions& o = tp->options();
      json paths = json::array();
      for (const auto& p : tp->paths())
        paths.push_back({{"order", p.order}, {"power", p.power}, {"begin", p.begin},
                         {"end", p.end}});
      stack.push_back({{"type", "so2_tp"},
                       {"in_orders", tp->in_orders().to_string()},
                       {"out_orders", tp->out_orders().to_string()},
                       {"max_power", o.max_power},
                       {"attribute_column", o.attribute_column},
                       {"radial", o.radial.to_string()},
                       {"radial_hidden", o.radial_hidden},
                       {"aggregation", nn::aggregation_name(o.aggregation)},
                       {"paths", paths}});
    } else if (const auto* so2 = dynamic_cast<const nn::SO2Conv<float>*>(layer)) {
      const nn::SO2ConvOptions& o = so2->options();
      json paths = json::array();
      for (const auto& p : so2->paths())
        paths.push_back({{"in_order", p.in_order}, {"out_order", p.out_order}});
      stack.push_back({{"type", "so2_conv"},
                       {"in_orders", so2->in_orders().to_string()},
                       {"out_orders", so2->out_orders().to_string()},
                       {"max_order_change", o.max_order_change},
                       {"attribute_column", o.attribute_column},
                       {"radial", o.radial.to_string()},
                       {"radial_hidden", o.radial_hidden},
                       {"aggregation", nn::aggregation_name(o.aggregation)},
                       {"paths", paths}});
    } else if (const auto* gated = dynamic_cast<const nn::InvariantGatedConv<float>*>(layer)) {
      const nn::GatedConvOptions& o = gated->options();
      stack.push_back({{"type", "gated"},
                       {"in_orders", gated->in_orders().to_string()},
                       {"out_orders", gated->out_orders().to_string()},
                       {"hidden", o.hidden},
                       {"use_lengths", o.use_lengths},
                       {"attribute_column", o.attribute_column},
                       {"radial", o.radial.to_string()},
                       {"aggregation", nn::aggregation_name(o.aggregation)}});
    } else if (const auto* pair = dynamic_cast<const nn::PairAttentionConv<float>*>(layer)) {
      stack.push_back({{"type", "pair_attention"},
                       {"in_orders", pair->in_orders().to_string()},
                       {"head_orders", pair->head_orders().to_string()},
                       {"heads", pair->heads()},
                       {"aggregation", "softmax"}});
    } else {
      throw Error("bench_compare: no PyTorch twin for a stage of the toolkit model");
    }
  }
  return stack;
}

// The shared input of one case (graph, features, targets, weights) and cvgnn's reference output,
// loss and weight gradients from the initial weights.
// The model's spec, from which torch_compare.py rebuilds it and derives its floor.
template <class Model>
json spec_json(const Model& model) {
  return {{"arch", model.spec().arch},
          {"layers", model.spec().layers},
          {"width", model.spec().width},
          {"in", model.spec().in},
          {"out", model.spec().out}};
}

template <class Model, class In, class Out, class Loss>
json describe_case(const std::string& name, const graph::Graph& g, Model& model,
                   const Tensor<In>& x, const Tensor<Out>& target, Loss loss_fn) {
  json c;
  c["name"] = name;
  c["spec"] = spec_json(model);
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
  if (g.has_edge_attributes()) {  // [E, D] row-major, in the receiver's frame
    std::vector<double> attr_re, attr_im;
    for (const auto& a : g.edge_attributes().storage()) {
      attr_re.push_back(a.real());
      attr_im.push_back(a.imag());
    }
    c["graph"]["attr_re"] = attr_re;
    c["graph"]["attr_im"] = attr_im;
    c["graph"]["attr_orders"] = g.edge_attribute_orders().to_string();
  }
  if constexpr (std::is_same_v<Model, benchmarks::ToolkitModel>) c["stack"] = layer_stack(model);
  c["x"] = flat(x);
  c["target"] = flat(target);
  c["model"] = json::parse(nn::model_to_json<float>(model, model.spec()));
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
  return c;
}

const auto invariant_loss = [](const auto& y, const auto& t) {
  return nn::mean_squared_modulus(y, t);
};
const auto baseline_loss = [](const auto& y, const auto& t) { return nn::mean_squared_norm(y, t); };

// Builds case `arch`_`size` (the same seeded graph, weights and data every time) and hands its
// parts to f(name, graph, model, x, target, loss).
template <class F>
void with_case(const std::string& arch, const CaseSize& k, const graph::Graph& g, F f) {
  const std::string name = arch + "_" + k.name();
  if (is_toolkit(arch)) {
    Generator gen(arch == "gcn"        ? 12
                  : arch == "gat"      ? 13
                  : arch == "so2_tp"   ? 14
                  : arch == "so2_conv" ? 15
                  : arch == "gated"    ? 16
                                       : 17);
    std::unique_ptr<benchmarks::ToolkitModel> model;
    if (arch == "gcn") model = benchmarks::gcn_model(k.layers, k.width, gen);
    if (arch == "gat") model = benchmarks::gat_model(k.layers, k.width, gen);
    if (arch == "so2_tp") model = benchmarks::so2_tp_model(k.layers, k.width, gen);
    if (arch == "so2_conv") model = benchmarks::so2_conv_model(k.layers, k.width, gen);
    if (arch == "gated") model = benchmarks::gated_model(k.layers, k.width, gen);
    if (arch == "pair_attention") model = benchmarks::pair_attention_model(k.layers, k.width, gen);
    // NormGate starts at w = 1, b = 0: draw both, so the check covers the whole gate. (Only the
    // gates' own "<stage>.scale" / "<stage>.bias": the radial and gate networks' biases inside
    // the conditioned layers are drawn at construction.)
    for (const auto& np : model->named_parameters()) {
      const bool top = np.name.find('.') == np.name.rfind('.');
      const bool gate_scale = top && np.name.ends_with(".scale"),
                 gate_bias = top && np.name.ends_with(".bias");
      if (!gate_scale && !gate_bias) continue;
      Variable<float> p = std::get<Variable<float>>(np.parameter);  // shares the parameter
      p.mutable_value() = gate_scale ? Tensor<float>::uniform(p.shape(), gen, 0.5, 1.5)
                                     : Tensor<float>::uniform(p.shape(), gen, -0.5, 0.5);
    }
    const auto cx = Tensor<cfloat>::randn({g.num_nodes(), 3}, gen);
    const auto ct = Tensor<cfloat>::randn({g.num_nodes(), 1}, gen);
    return f(name, g, *model, cx, ct, invariant_loss);
  }
  // One generator per size, drawn in a fixed order: invariant model and data, then baseline.
  Generator gen(11);
  nn::InvariantGNN<float> invariant(k.width, k.layers, gen);
  for (auto& act : invariant.activations) {  // nonzero biases and phases: the whole activation
    act->bias.mutable_value() = Tensor<float>::uniform({k.width}, gen, -0.5, 0.5);
    act->phase.mutable_value() = Tensor<float>::uniform({k.width}, gen, -1, 1);
  }
  const auto cx = Tensor<cfloat>::randn({g.num_nodes(), 3}, gen);
  const auto ct = Tensor<cfloat>::randn({g.num_nodes(), 1}, gen);
  if (arch == "invariant") return f(name, g, invariant, cx, ct, invariant_loss);
  nn::BaselineGNN<float> baseline(k.width, k.layers, gen);
  const auto rx = Tensor<float>::randn({g.num_nodes(), 6}, gen);
  const auto rt = Tensor<float>::randn({g.num_nodes(), 2}, gen);
  f(name, g, baseline, rx, rt, baseline_loss);
}

// VmHWM: the peak RSS of this process's own address space (getrusage's ru_maxrss would also
// count pages a parent held when it forked this process).
long peak_rss_kib() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}

int time_one(const std::string& wanted, double budget) {
  for (const CaseSize& k : all_sizes())
    for (const std::string& arch : case_archs(k)) {
      if (arch + "_" + k.name() != wanted) continue;
      const graph::Graph g = case_graph(k, is_conditioned(arch));
      with_case(arch, k, g,
                [&](const std::string&, const auto& gg, auto& model, const auto& x, const auto& t,
                    auto loss) {
                  const auto [forward, step] = time_case(gg, model, x, t, loss, budget);
                  std::printf("{\"forward_us\": %.3f, \"step_us\": %.3f, \"peak_rss_kib\": %ld}\n",
                              forward, step, peak_rss_kib());
                });
      return 0;
    }
  std::fprintf(stderr, "bench_compare: no case named '%s'\n", wanted.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string usage =
      "usage: bench_compare OUT_DIR [--quick] [--threads N]\n"
      "       bench_compare --time CASE [--budget SECONDS] [--threads N]\n";
  // --threads N, wherever it is, is taken out before the other arguments are read.
  std::vector<char*> args(argv, argv + argc);
  for (size_t i = 1; i < args.size(); ++i) {
    if (std::string(args[i]) != "--threads") continue;
    if (i + 1 >= args.size()) {
      std::fprintf(stderr, "bench_compare: --threads needs a thread count\n");
      return 2;
    }
    try {
      core::set_num_threads(core::parse_thread_count(args[i + 1], "--threads"));
    } catch (const Error& e) {
      std::fprintf(stderr, "bench_compare: %s\n", e.what());
      return 2;
    }
    args.erase(args.begin() + long(i), args.begin() + long(i) + 2);
    break;
  }
  argc = int(args.size());
  argv = args.data();
  if (argc < 2) {
    std::fprintf(stderr, "%s", usage.c_str());
    return 2;
  }
  if (std::string(argv[1]) == "--time") {
    double budget = 0.5;
    if (argc == 5 && std::string(argv[3]) == "--budget") {
      char* end = nullptr;
      budget = std::strtod(argv[4], &end);
      if (*end != '\0' || !(budget > 0)) {
        std::fprintf(stderr, "bench_compare: --budget needs a positive number of seconds\n");
        return 2;
      }
    } else if (argc != 3) {
      std::fprintf(stderr, "%s", usage.c_str());
      return 2;
    }
    return time_one(argv[2], budget);
  }
  const std::string out = argv[1];
  const bool quick = argc == 3 && std::string(argv[2]) == "--quick";
  if (out == "-h" || out == "--help") {
    std::printf("%s", usage.c_str());
    return 0;
  }
  // An unknown flag is an error, not the name of a directory to write the cases into.
  if (out.starts_with("-") || argc > 3 || (argc == 3 && !quick)) {
    std::fprintf(stderr, "bench_compare: unknown argument '%s'\n%s",
                 (out.starts_with("-") ? out : std::string(argv[argc - 1])).c_str(), usage.c_str());
    return 2;
  }
  const double budget = quick ? 0.05 : 0.5;
  std::filesystem::create_directories(out);
  for (const CaseSize& k : all_sizes()) {
    if (quick && k.nodes > 100) continue;
    const graph::Graph plain = case_graph(k);
    for (const std::string& arch : case_archs(k)) {
      if (!k.spatially_ordered && arch == "baseline") continue;  // one random-order row is enough
      const graph::Graph g = is_conditioned(arch) ? case_graph(k, true) : plain;
      with_case(arch, k, g,
                [&](const std::string& name, const auto& gg, auto& model, const auto& x,
                    const auto& t, auto loss) {
                  json c;
                  if (compared_with_torch(k)) {
                    c = describe_case(name, gg, model, x, t, loss);
                  } else {  // cvgnn only: no shared input for PyTorch
                    c["name"] = name;
                    c["cvgnn_only"] = true;
                    c["spec"] = spec_json(model);
                    c["nodes"] = gg.num_nodes();
                    c["edges"] = gg.num_edges();
                  }
                  const auto [forward, step] = time_case(gg, model, x, t, loss, budget);
                  c["cvgnn_forward_us"] = forward;
                  c["cvgnn_train_step_us"] = step;
                  std::fprintf(stderr, "%-30s forward %10.1f us   train step %10.1f us\n",
                               name.c_str(), forward, step);
                  core::write_file_atomically(out + "/" + name + ".json", c.dump());
                });
    }
  }
  return 0;
}
