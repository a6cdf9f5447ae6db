// Internal (not installed): the one dispatcher of cvgnn's fused kernels, from runtime sizes
// (heads, channels per head, row widths) to the compile-time layouts a kernel is instantiated
// for. A kernel family names its layouts once, as a list; the library picks among them at run
// time and the kernel-reference test (tests/kernels/) runs every entry of the same list.
#pragma once

#include <utility>

// The dispatcher and the lambdas it runs are inlined into their caller, so a dispatch inside a
// row loop compiles to the comparisons of a switch, not to a call per row.
#define CVGNN_KERNEL_INLINE __attribute__((always_inline))

namespace cvgnn::core::kernels {

// One compile-time layout: the template arguments of one kernel instance (for example vector
// bytes, vectors per head, heads).
template <int... Values>
struct Layout {};

// A kernel family's layouts, in the order they are tried.
template <class... Layouts>
struct LayoutList {
  static constexpr int size = int(sizeof...(Layouts));
};

namespace detail {
template <class F, int... Values>
CVGNN_KERNEL_INLINE inline bool call_layout(F& f, Layout<Values...>) {
  return f.template operator()<Values...>();
}
template <class F, int... Values>
CVGNN_KERNEL_INLINE inline void visit_layout(F& f, Layout<Values...>) {
  f.template operator()<Values...>();
}
}  // namespace detail

// Calls f.template operator()<Values...>() for each layout in turn until one returns true (the
// layout fits the runtime sizes and ran); returns whether one did.
template <class... Layouts, class F>
CVGNN_KERNEL_INLINE inline bool dispatch(LayoutList<Layouts...>, F&& f) {
  return (detail::call_layout(f, Layouts{}) || ...);
}

// f.template operator()<Values...>() for every layout of the list (the test's sweep; a
// compile-time loop).
template <class... Layouts, class F>
CVGNN_KERNEL_INLINE inline void for_each_layout(LayoutList<Layouts...>, F&& f) {
  (detail::visit_layout(f, Layouts{}), ...);
}

// One runtime value against a list of compile-time choices: f.template operator()<C>() for the
// choice C equal to `value`, returning true; false if none is.
template <auto... Choices, class T, class F>
CVGNN_KERNEL_INLINE inline bool dispatch_value(T value, F&& f) {
  return ((value == T(Choices) ? (f.template operator()<Choices>(), true) : false) || ...);
}

// f.template operator()<C>() for every choice C, in order.
template <auto... Choices, class F>
CVGNN_KERNEL_INLINE inline void for_each_choice(F&& f) {
  (f.template operator()<Choices>(), ...);
}

// f.template operator()<i>() for i = 0 .. N - 1.
template <int N, class F>
CVGNN_KERNEL_INLINE inline void for_each_index(F&& f) {
  [&]<int... i>(std::integer_sequence<int, i...>) CVGNN_KERNEL_INLINE {
    (f.template operator()<i>(), ...);
  }
  (std::make_integer_sequence<int, N>{});
}

}  // namespace cvgnn::core::kernels
