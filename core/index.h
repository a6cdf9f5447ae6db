// Index: an immutable, shared list of int64 row indices (edge endpoints, batch ids, ...).
// Ops that keep an index for backward share it instead of copying it.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <vector>

namespace cvgnn::core {

class Index {
 public:
  Index() : data_(std::make_shared<const std::vector<int64_t>>()) {}
  Index(std::vector<int64_t> values)  // NOLINT: implicit on purpose
      : data_(std::make_shared<const std::vector<int64_t>>(std::move(values))) {}
  Index(std::initializer_list<int64_t> values) : Index(std::vector<int64_t>(values)) {}

  int64_t size() const { return static_cast<int64_t>(data_->size()); }
  bool empty() const { return data_->empty(); }
  int64_t operator[](int64_t i) const { return (*data_)[i]; }
  const int64_t* data() const { return data_->data(); }
  const std::vector<int64_t>& values() const { return *data_; }
  auto begin() const { return data_->begin(); }
  auto end() const { return data_->end(); }

 private:
  std::shared_ptr<const std::vector<int64_t>> data_;
};

}  // namespace cvgnn::core
