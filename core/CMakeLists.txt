# core/: tensors, the reverse-mode autodiff engine and file I/O. Knows nothing of graphs.
target_sources(cvgnn_core PRIVATE
  shape.cpp random.cpp storage.cpp tensor.cpp variable.cpp thread_pool.cpp
  ops_elementwise.cpp ops_activation.cpp ops_complex.cpp ops_reduce.cpp ops_shape.cpp ops_matmul.cpp
  row_invariant_product.cpp row_chain.cpp gradcheck.cpp file_io.cpp memory.cpp)
cvgnn_public_headers(core
  dtype.h error.h shape.h random.h storage.h tensor.h index.h variable.h ops.h gradcheck.h
  thread_pool.h row_chain.h core.h file_io.h memory.h)
# zlib's crc32 for file checksums (file_io.cpp).
find_package(ZLIB REQUIRED)
target_link_libraries(cvgnn_core PRIVATE ZLIB::ZLIB)
# Eigen's complex GEMM kernel needs FMA contraction for its full rate: without it (the
# library's flags, and GCC's default for ISO C++) the complex<float> GEMMs run well below a plain
# Eigen program's rate (bench_gemm). So ops_matmul.cpp alone is compiled with
# -ffp-contract=fast. Run-to-run bit-identity then needs aligned buffers (core/storage.cpp):
# docs/engine.md, "Bit-identical results".
# GCC 12 reports false -W(maybe-)uninitialized warnings inside Eigen's AVX-512 GEMM kernels
# (_mm512_shuffle_f64x2) when built with -march=native; it is not in cvgnn's code.
set_source_files_properties(ops_matmul.cpp TARGET_DIRECTORY cvgnn_core
                            PROPERTIES COMPILE_OPTIONS
                            "-ffp-contract=fast;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized;-Wno-uninitialized>")
# The row-invariant product promises the same roundings in every lane and every build: its
# kernels (kernels/row_invariant_product_kernels.h, instantiated here) are never contracted,
# whatever the compiler's default (clang contracts within an expression).
set_source_files_properties(row_invariant_product.cpp TARGET_DIRECTORY cvgnn_core
                            PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
