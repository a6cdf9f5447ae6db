# Worked examples from docs/: each compiles as part of the build (so the docs cannot rot)
# and runs as a test.
function(cvgnn_add_example name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE cvgnn::cvgnn)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/examples)
endfunction()

cvgnn_add_example(engine_demo engine_demo.cpp)
if(CVGNN_BUILD_TESTS)
  add_test(NAME example:engine_demo COMMAND engine_demo)
endif()
cvgnn_add_example(sim_reference sim_reference.cpp)
cvgnn_add_example(nn_example nn_example.cpp)
cvgnn_add_example(task_example task_example.cpp)
if(CVGNN_BUILD_TESTS)
  add_test(NAME example:task_example COMMAND task_example 3
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
endif()
if(CVGNN_BUILD_TESTS)
  add_test(NAME example:nn_example COMMAND nn_example)
endif()
if(CVGNN_BUILD_TESTS)
  # A short version of the reference check of docs/sim.md (2 episodes of 50 steps).
  add_test(NAME example:sim_reference COMMAND sim_reference 2 50)
endif()

# docs/extending.md's plugin (extending/gat_swarm_plugin.cpp), built in the tree too: the tests of
# plugins (tests/nn/test_plugin.cpp, python/tests/test_plugin.py) load it.
add_library(gat_swarm_plugin MODULE extending/gat_swarm_plugin.cpp)
target_link_libraries(gat_swarm_plugin PRIVATE cvgnn::cvgnn)
target_compile_options(gat_swarm_plugin PRIVATE -Wall -Wextra)
set_target_properties(gat_swarm_plugin PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/examples)
