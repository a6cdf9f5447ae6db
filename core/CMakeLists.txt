# core/: tensors and the reverse-mode autodiff engine. Knows nothing of graphs.
target_sources(cvgnn PRIVATE
  shape.cpp random.cpp storage.cpp tensor.cpp variable.cpp thread_pool.cpp
  ops_elementwise.cpp ops_activation.cpp ops_complex.cpp ops_reduce.cpp ops_shape.cpp ops_matmul.cpp
  row_invariant_product.cpp row_chain.cpp gradcheck.cpp)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  core/dtype.h core/error.h core/shape.h core/random.h core/storage.h core/tensor.h core/index.h
  core/variable.h core/ops.h core/gradcheck.h core/thread_pool.h core/row_chain.h core/core.h
  PARENT_SCOPE)
# Eigen's complex GEMM kernel needs FMA contraction for its full rate: without it (the
# library's flags, and GCC's default for ISO C++) complex<float> [3200, 64] x [64, 32] runs well
# below a plain Eigen program's rate (bench_gemm). So ops_matmul.cpp alone is compiled with
# -ffp-contract=fast. Run-to-run bit-identity then needs aligned buffers (core/storage.cpp):
# docs/engine.md, "Bit-identical results".
# GCC 12 reports false -W(maybe-)uninitialized warnings inside Eigen's AVX-512 GEMM kernels
# (_mm512_shuffle_f64x2) when built with -march=native; it is not in cvgnn's code.
set_source_files_properties(ops_matmul.cpp TARGET_DIRECTORY cvgnn
                            PROPERTIES COMPILE_OPTIONS
                            "-ffp-contract=fast;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized;-Wno-uninitialized>")
# The row-invariant product promises the same roundings in every lane and every build: never
# contracted, whatever the compiler's default (clang contracts within an expression).
set_source_files_properties(row_invariant_product.cpp TARGET_DIRECTORY cvgnn
                            PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
