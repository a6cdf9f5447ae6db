// Model files: exact round trips, a clear error for every kind of bad file, and a fuzz-style
// test that feeds random corruptions of a valid file (each must load or throw core::Error).
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/core/ops.h"
#include "cvgnn/nn/io/model_file.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;
using Catch::Contains;

namespace {

// In this process's scratch directory, removed at exit.
std::string temp_path(const std::string& name) {
  static const testing::ScratchDirectory dir("model_file");
  return (dir / name).string();
}

template <class R>
std::string invariant_json(Generator& gen) {
  nn::InvariantGNN<R> model(8, 2, gen);
  return nn::model_to_json<R>(model, model.spec());
}

std::string edit(const std::string& text, const std::function<void(nlohmann::json&)>& f) {
  auto doc = nlohmann::json::parse(text);
  f(doc);
  return doc.dump();
}

}  // namespace

TEST_CASE("saved models load back with identical outputs", "[model-file]") {
  Generator gen(21);
  auto g = graph::random_graph(12, gen);
  nn::InvariantGNN<double> inv(16, 3, gen);
  for (auto& act : inv.activations)
    act->bias.mutable_value() = Tensor<double>::uniform({16}, gen, -1, 1);
  nn::BaselineGNN<double> base(8, 2, gen);
  const std::string p_inv = temp_path("inv.json"), p_base = temp_path("base.json");
  nn::save_model(inv, p_inv);
  nn::save_model(base, p_base);
  for (const auto& entry :
       std::filesystem::directory_iterator(std::filesystem::path(p_inv).parent_path()))
    CHECK(entry.path().string().find("cvgnn_test_inv.json.") == std::string::npos);  // no temp left

  NoGradGuard inference;
  auto x = Tensor<cdouble>::randn({12, 3}, gen);
  auto loaded_inv = nn::load_model<double>(p_inv);
  REQUIRE(dynamic_cast<nn::InvariantGNN<double>*>(loaded_inv.get()) != nullptr);
  CHECK(loaded_inv->spec().to_string() == inv.spec().to_string());
  CHECK(loaded_inv->forward(Variable<cdouble>(x), g).value().to_vector() ==
        inv.forward(Variable<cdouble>(x), g).value().to_vector());

  auto xr = cvgnn::testing::as_real_pairs(x);
  auto loaded_base = nn::load_model<double>(p_base);
  REQUIRE(dynamic_cast<nn::BaselineGNN<double>*>(loaded_base.get()) != nullptr);
  CHECK(loaded_base->forward(Variable<double>(xr), g).value().to_vector() ==
        base.forward(Variable<double>(xr), g).value().to_vector());

  // A double file loads into a float model (and the other way round) with rounding only.
  auto as_float = nn::load_model<float>(p_inv);
  auto yf =
      as_float
          ->forward(Variable<cfloat>(Tensor<cfloat>(
                        Shape{12, 3}, std::vector<cfloat>(x.storage().begin(), x.storage().end()))),
                    g)
          .value();
  auto yd = inv.forward(Variable<cdouble>(x), g).value();
  for (int64_t i = 0; i < yd.numel(); ++i)
    CHECK(std::abs(cdouble(yf[i]) - yd[i]) < 1e-4 * (1 + std::abs(yd[i])));
  std::remove(p_inv.c_str());
  std::remove(p_base.c_str());
}

TEST_CASE("every kind of bad model file gets an error naming the problem", "[model-file][errors]") {
  Generator gen(22);
  const std::string good = invariant_json<double>(gen);
  REQUIRE_NOTHROW(nn::model_from_json<double>(good));
  auto bad = [](const std::string& text) { return nn::model_from_json<double>(text); };

  CHECK_THROWS_WITH(bad(good.substr(0, good.size() / 2)), Contains("not valid JSON"));
  CHECK_THROWS_WITH(bad(""), Contains("not valid JSON"));
  CHECK_THROWS_WITH(bad("[1, 2]"), Contains("not a JSON object"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["format"] = "onnx"; })), Contains("format"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["version"] = 7; })), Contains("version 7"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d.erase("spec"); })), Contains("no \"spec\""));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["spec"]["arch"] = "gcn"; })),
                    Contains("unknown architecture \"gcn\""));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["spec"]["width"] = -3; })),
                    Contains("spec.width = -3"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["spec"]["layers"] = 1000000; })),
                    Contains("spec.layers"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["spec"]["in"] = "three"; })),
                    Contains("not an integer"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["spec"]["width"] = 16; })),
                    Contains("holds 144 parameter values") && Contains("has 288"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"].erase(1); })),
                    Contains("holds 136 parameter values"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"].push_back(d["parameters"][0]); })),
                    Contains("holds 240 parameter values"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"][0]["name"] = "w"; })),
                    Contains("parameter \"w\" found where the model has \"convs.0.weight\""));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"][0]["dtype"] = "float64"; })),
                    Contains("has 96 values, its shape [6,8] needs 48"));
  CHECK_THROWS_WITH(bad(edit(good,
                             [](auto& d) {
                               d["parameters"][0]["dtype"] = "float64";
                               d["parameters"][0]["shape"] = {12, 8};
                             })),
                    Contains("is real but the model expects a complex"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"][0]["dtype"] = "int8"; })),
                    Contains("unknown dtype"));
  CHECK_THROWS_WITH(bad(edit(good,
                             [](auto& d) {
                               d["parameters"][0]["shape"] = {6, 7};
                             })),
                    Contains("its shape [6,7] needs 84"));
  CHECK_THROWS_WITH(bad(edit(good,
                             [](auto& d) {
                               d["parameters"][0]["shape"] = {8, 6};
                             })),
                    Contains("has shape [8, 6], expected [6, 8]"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"][0]["data"].erase(0); })),
                    Contains("95 values, its shape [6,8] needs 96"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"][1]["data"][3] = nullptr; })),
                    Contains("value 3 is null, not a number"));
  std::string overflow = edit(good, [](auto& d) { d["parameters"][1]["data"][0] = 12345.5; });
  overflow.replace(overflow.find("12345.5"), 7, "1e400");  // parses as infinity or overflows
  CHECK_THROWS_WITH(bad(overflow), Contains("model file"));
  CHECK_THROWS_WITH(bad(edit(good, [](auto& d) { d["parameters"][1]["data"][2] = "x"; })),
                    Contains("not a number"));
  CHECK_THROWS_WITH(nn::load_model<double>(temp_path("does_not_exist.json")),
                    Contains("cannot open"));
}

TEST_CASE("a model with a non-finite weight is never written", "[model-file][errors]") {
  Generator gen(23);
  nn::InvariantGNN<double> model(8, 2, gen);
  model.convs[0]->weight.mutable_value()[5] = cdouble(std::nan(""), 0);
  const std::string path = temp_path("nan.json");
  std::remove(path.c_str());
  CHECK_THROWS_WITH(nn::save_model(model, path),
                    Contains("convs.0.weight") && Contains("non-finite"));
  CHECK_FALSE(std::filesystem::exists(path));
  model.convs[0]->weight.mutable_value()[5] = cdouble(0, INFINITY);
  CHECK_THROWS_WITH(nn::save_model(model, path), Contains("non-finite"));
  CHECK_FALSE(std::filesystem::exists(path));
}

TEST_CASE("random corruptions of a model file load or throw core::Error, never worse",
          "[model-file][fuzz]") {
  CVGNN_PROPERTY_GENERATOR(gen, 24);
  const std::string good = invariant_json<float>(gen);
  const std::string alphabet = "{}[]\":,.-+eE0123456789nulltruefalse \n";
  int rejected = 0, accepted = 0;
  for (int trial = 0; trial < 600; ++trial) {
    std::string text = good;
    const int kind = static_cast<int>(gen.below(4));
    const std::size_t at = gen.below(text.size());
    if (kind == 0) {
      text.resize(at);  // truncated
    } else if (kind == 1) {
      for (int k = 0; k < 1 + int(gen.below(4)); ++k)
        text[gen.below(text.size())] = alphabet[gen.below(alphabet.size())];
    } else if (kind == 2) {
      text.erase(at, 1 + gen.below(20));
    } else {
      text = text.substr(0, at) + alphabet[gen.below(alphabet.size())] + text.substr(at);
    }
    try {
      auto model = nn::model_from_json<float>(text);
      ++accepted;  // e.g. a changed digit: still a valid model, and it must evaluate
      auto g = graph::random_graph(4, gen);
      NoGradGuard inference;
      auto y = model->forward(Variable<cfloat>(Tensor<cfloat>::randn({4, 3}, gen)), g);
      CHECK(y.value().all_finite());
    } catch (const Error& e) {
      ++rejected;
      CHECK(std::string(e.what()).rfind("model file: ", 0) == 0);
    }
  }
  INFO("accepted " << accepted << ", rejected " << rejected);
  CHECK(rejected > 300);
}

TEST_CASE("model metadata round-trips and is validated", "[model-file]") {
  Generator gen(25);
  nn::BaselineGNN<float> model(8, 2, gen);
  const std::string text =
      nn::model_to_json<float>(model, model.spec(), {{"action_scale", 10.0}, {"episodes", 400}});
  auto file = nn::model_file_from_json<float>(text);
  CHECK(nn::metadata_number(file.metadata, "action_scale", 0) == 10.0);
  CHECK(nn::metadata_number(file.metadata, "episodes", 0) == 400.0);
  CHECK(nn::metadata_number(file.metadata, "absent", -1) == -1.0);
  CHECK(nn::model_spec(file.model).arch == "baseline");
  // Version 2 metadata holds strings too (a 64-bit seed stays exact as a string).
  const std::string with_text = nn::model_to_json<float>(
      model, model.spec(), {{"seed", std::string("18446744073709551615")}, {"lr", 0.003}});
  auto f2 = nn::model_file_from_json<float>(with_text);
  CHECK(std::get<std::string>(f2.metadata.at("seed")) == "18446744073709551615");
  CHECK_THROWS_WITH(nn::metadata_number(f2.metadata, "seed", 0), Contains("is a string"));
  CHECK_THROWS_WITH(
      nn::model_from_json<float>(edit(text, [](auto& d) { d["metadata"]["x"] = nullptr; })),
      Contains("metadata \"x\" is not a finite number or a string"));
  // Version 1 files (numbers only) still load, and strings there are an error.
  const std::string v1 = edit(text, [](auto& d) { d["version"] = 1; });
  CHECK(nn::metadata_number(nn::model_file_from_json<float>(v1).metadata, "episodes", 0) == 400.0);
  CHECK_THROWS_WITH(
      nn::model_from_json<float>(edit(v1, [](auto& d) { d["metadata"]["x"] = "text"; })),
      Contains("metadata \"x\" is not a finite number"));
  CHECK_THROWS_WITH(nn::model_to_json<float>(model, model.spec(), {{"bad", std::nan("")}}),
                    Contains("not finite"));
}

TEST_CASE("a changed digit of a weight fails the model file's checksum", "[model-file][checksum]") {
  Generator gen(26);
  nn::InvariantGNN<float> model(8, 2, gen);
  const std::string path = temp_path("checksum.json");
  nn::save_model(model, path, {{"action_scale", 10.0}});
  const std::string good = core::read_file(path);
  REQUIRE_NOTHROW(nn::load_model_file<float>(path));
  const auto doc = nlohmann::json::parse(good);
  CHECK(doc["version"] == nn::kModelFormatVersion);
  const std::string recorded = doc["checksum"].get<std::string>();
  CHECK(recorded.rfind("crc32:", 0) == 0);

  // One digit of one weight, changed in the file's text.
  std::string text = good;
  std::size_t at = text.find("\"data\"");
  REQUIRE(at != std::string::npos);
  at = text.find_first_of("123456789", at);
  REQUIRE(at != std::string::npos);
  text[at] = static_cast<char>('1' + (text[at] - '1' + 1) % 9);
  core::write_file_atomically(path, text);
  // Catch's combined matchers refer to their parts, so each check builds its own.
  const std::string found = "checksum mismatch (the file records " + recorded;
  CHECK_THROWS_WITH(nn::load_model_file<float>(path), Contains(path) && Contains(found));
  CHECK_THROWS_WITH(nn::load_model<double>(path), Contains(path) && Contains(found));
  CHECK_THROWS_WITH(nn::model_from_json<float>(text), Contains("checksum mismatch"));
  nn::InvariantGNN<float> target(8, 2, gen);
  const auto before = target.convs[0]->weight.value().storage();
  CHECK_THROWS_WITH(nn::load_parameters(target, path), Contains(path) && Contains(found));
  CHECK(target.convs[0]->weight.value().storage() == before);  // left as it was

  // The current version requires the checksum; a damaged one is named.
  auto without = nlohmann::json::parse(good);
  without.erase("checksum");
  CHECK_THROWS_WITH(nn::model_from_json<float>(without.dump()),
                    Contains("no \"checksum\"") && Contains("version 3"));
  auto malformed = nlohmann::json::parse(good);
  malformed["checksum"] = "md5:0";
  CHECK_THROWS_WITH(nn::model_from_json<float>(malformed.dump()), Contains("\"checksum\""));
  // Version 2 files, written before checksums, are still read; one with a checksum is checked.
  without["version"] = 2;
  CHECK_NOTHROW(nn::model_from_json<float>(without.dump()));
  auto v2 = nlohmann::json::parse(text);
  v2["version"] = 2;
  CHECK_THROWS_WITH(nn::model_from_json<float>(v2.dump()), Contains("checksum mismatch"));
  // Whitespace and the order of fields do not matter, only the values.
  CHECK_NOTHROW(nn::model_from_json<float>(doc.dump(4)));
  std::remove(path.c_str());
}
