find_package(benchmark REQUIRED)

# cvgnn_add_benchmark(name source...): a Google Benchmark program, run by `make bench`.
function(cvgnn_add_benchmark name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE cvgnn::cvgnn benchmark::benchmark Eigen3::Eigen)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
endfunction()

cvgnn_add_benchmark(bench_core bench_core.cpp)
cvgnn_add_benchmark(bench_graph bench_graph.cpp)
cvgnn_add_benchmark(bench_sim bench_sim.cpp)
cvgnn_add_benchmark(bench_nn bench_nn.cpp)
find_package(nlohmann_json 3 REQUIRED)
cvgnn_add_benchmark(bench_compare bench_compare.cpp)
target_link_libraries(bench_compare PRIVATE nlohmann_json::nlohmann_json)
cvgnn_add_benchmark(bench_toolkit bench_toolkit.cpp)
# toolkit_models.h builds docs/extending.md's GAT of your own
# (docs/examples/extending/outside_gat.h), timed beside the shipped one.
target_include_directories(bench_toolkit PRIVATE ${PROJECT_SOURCE_DIR}/docs/examples)
target_include_directories(bench_compare PRIVATE ${PROJECT_SOURCE_DIR}/docs/examples)
# bench_gemm_plain.cpp is the plain Eigen reference: a plain program's flags (-O3, the library's
# target CPU, GCC's default contraction for GNU C++), not the library's; GCC 12's false
# uninitialized warnings inside Eigen's AVX-512 kernels are silenced as for core/ops_matmul.cpp.
cvgnn_add_benchmark(bench_gemm bench_gemm.cpp bench_gemm_plain.cpp)
set_source_files_properties(bench_gemm_plain.cpp PROPERTIES COMPILE_OPTIONS
  "-O3;-ffp-contract=fast;$<$<BOOL:${CVGNN_NATIVE}>:-march=native>;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized;-Wno-uninitialized>")

# docs/benchmarks.md's generated tables are what benchmarks/results/ gives (python3 only: no
# program is built or run). After a new result file, run benchmarks/render_benchmarks_page.py.
find_program(CVGNN_BENCH_PYTHON3 NAMES python3)
if(CVGNN_BENCH_PYTHON3 AND CVGNN_BUILD_TESTS)
  add_test(NAME benchmarks_page
    COMMAND ${CVGNN_BENCH_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/render_benchmarks_page.py --check)
endif()
