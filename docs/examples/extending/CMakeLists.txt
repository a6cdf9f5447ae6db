# docs/extending.md's examples: a user's own equivariant layers and model, built against an
# installed cvgnn exactly as an outside project would (find_package + cvgnn::cvgnn).
cmake_minimum_required(VERSION 3.20)
project(cvgnn_extending_example LANGUAGES CXX)
find_package(cvgnn CONFIG REQUIRED)
add_executable(attention_example attention_example.cpp)
# cvgnn::fast_complex: the complex-arithmetic flag cvgnn's own kernels are built with.
target_link_libraries(attention_example PRIVATE cvgnn::cvgnn cvgnn::fast_complex)
# The GAT of your own (outside_gat.h), against the shipped ComplexGATConv.
add_executable(gat_example gat_example.cpp)
target_link_libraries(gat_example PRIVATE cvgnn::cvgnn)
# Edge-conditioned layers of your own (outside_conditioned.h): equivariance and gradients.
add_executable(conditioned_example conditioned_example.cpp)
target_link_libraries(conditioned_example PRIVATE cvgnn::cvgnn)
# Your architecture as a plugin (gat_swarm_plugin.cpp): a module, loaded at run time by
# programs, Python (cvgnn.load_plugin) and the command (cvgnn train --plugin).
add_library(gat_swarm_plugin MODULE gat_swarm_plugin.cpp)
target_link_libraries(gat_swarm_plugin PRIVATE cvgnn::cvgnn)
