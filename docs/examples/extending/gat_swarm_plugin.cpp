// docs/extending.md, "A plugin": your architecture as a shared object that a program, Python
// (cvgnn.load_plugin) and the `cvgnn` command (--plugin) load at run time. It registers
// "outside_gat": a swarm policy of OutsideGATConv layers (outside_gat.h), each followed by the
// paper's activation, and an equivariant linear read-out; 3 complex features in (order 1, the
// body-frame F1..F3 of SPEC.md section 5), one complex action out (order 1). Options: "heads"
// (default 1; must divide the width) and "seed" (the initial weights; default 1).
#include <cvgnn/nn/nn.h>

#include <memory>
#include <string>
#include <vector>

#include "outside_gat.h"

namespace {

using namespace cvgnn;
using graph::RotationOrders;

template <class R>
class OutsideGATPolicy : public nn::GraphModel<R> {
 public:
  using C = std::complex<R>;
  explicit OutsideGATPolicy(const nn::ModelSpec& spec) : spec_(spec) {
    const int64_t heads = spec.integer("heads", 1);
    if (spec.in < 1 || spec.out < 1 || spec.layers < 1 || spec.width < 1 || heads < 1 ||
        spec.width % heads != 0)
      throw core::Error(
          "outside_gat: need in, out, layers, width >= 1 and heads dividing the "
          "width; got " +
          spec.to_string() + " with " + std::to_string(heads) + " heads");
    core::Generator gen(static_cast<uint64_t>(spec.integer("seed", 1)));
    const RotationOrders hidden = RotationOrders::uniform(spec.width, 1);
    RotationOrders in = RotationOrders::uniform(spec.in, 1);
    for (int64_t l = 0; l < spec.layers; ++l) {
      convs_.push_back(std::make_unique<OutsideGATConv<R>>(
          in, RotationOrders::uniform(spec.width / heads, 1), heads, gen));
      activations_.push_back(std::make_unique<nn::PhaseAmplitudeTanh<R>>(spec.width));
      this->register_module("conv" + std::to_string(l), *convs_.back());
      this->register_module("activation" + std::to_string(l), *activations_.back());
      in = hidden;
    }
    readout_ = std::make_unique<nn::EquivariantLinear<R>>(
        hidden, RotationOrders::uniform(spec.out, 1), gen);
    this->register_module("readout", *readout_);
  }
  nn::ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return true; }
  std::vector<const nn::GraphLayer<R, C>*> complex_stages() const override {
    std::vector<const nn::GraphLayer<R, C>*> stages;
    for (size_t l = 0; l < convs_.size(); ++l) {
      stages.push_back(convs_[l].get());
      stages.push_back(activations_[l].get());
    }
    stages.push_back(readout_.get());
    return stages;
  }

 private:
  nn::ModelSpec spec_;
  std::vector<std::unique_ptr<OutsideGATConv<R>>> convs_;
  std::vector<std::unique_ptr<nn::PhaseAmplitudeTanh<R>>> activations_;
  std::unique_ptr<nn::EquivariantLinear<R>> readout_;
};

}  // namespace

CVGNN_PLUGIN {
  cvgnn::nn::register_architecture<OutsideGATPolicy>("outside_gat");
}
