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
