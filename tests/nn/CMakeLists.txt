cvgnn_add_test(test_nn
  test_modules.cpp test_module_gradcheck.cpp test_invariance.cpp test_optimizers.cpp
  test_model_file.cpp test_agent_runtime.cpp test_model_registry.cpp test_toolkit.cpp
  test_file_io.cpp test_inference.cpp test_fusion.cpp test_open_aggregation.cpp
  test_conditioned_layers.cpp)

# Plugins (nn/io/plugin.h): docs/extending.md's example plugin, and modules that are not plugins
# or whose entry point fails.
add_library(test_plugin_without_entry MODULE plugins/without_entry.cpp)
add_library(test_plugin_failing MODULE plugins/failing.cpp)
add_library(test_plugin_other_interface MODULE plugins/other_interface.cpp)
foreach(plugin test_plugin_without_entry test_plugin_failing test_plugin_other_interface)
  target_link_libraries(${plugin} PRIVATE cvgnn::cvgnn)
endforeach()
cvgnn_add_test(test_plugin test_plugin.cpp)
add_dependencies(test_plugin gat_swarm_plugin test_plugin_without_entry test_plugin_failing
                 test_plugin_other_interface)
target_compile_definitions(test_plugin PRIVATE
  CVGNN_EXAMPLE_PLUGIN="$<TARGET_FILE:gat_swarm_plugin>"
  CVGNN_PLUGIN_WITHOUT_ENTRY="$<TARGET_FILE:test_plugin_without_entry>"
  CVGNN_PLUGIN_FAILING="$<TARGET_FILE:test_plugin_failing>"
  CVGNN_PLUGIN_OTHER_INTERFACE="$<TARGET_FILE:test_plugin_other_interface>")
