# The layering is enforced by the build: each layer target sees only its own include root and
# those of the layers below it (CMakeLists.txt, cvgnn_layer). These probes are translation units
# that include one header through a layer target: one of a lower layer (must compile) and one of
# the next higher layer (must fail because the header is not found). check_layering.cmake
# builds them one after another.
set(CVGNN_LAYERING_PROBES "")
function(cvgnn_layering_probe name target header expect)
  set(source ${CMAKE_CURRENT_BINARY_DIR}/${name}.cpp)
  file(WRITE ${source} "#include \"${header}\"\n")
  add_library(${name} OBJECT EXCLUDE_FROM_ALL ${source})
  target_link_libraries(${name} PRIVATE ${target})
  set(CVGNN_LAYERING_PROBES ${CVGNN_LAYERING_PROBES} "${name}:${header}:${expect}" PARENT_SCOPE)
endfunction()

cvgnn_layering_probe(probe_core_uses_core cvgnn_core cvgnn/core/tensor.h compiles)
cvgnn_layering_probe(probe_core_uses_graph cvgnn_core cvgnn/graph/graph.h fails)
cvgnn_layering_probe(probe_graph_uses_core cvgnn_graph cvgnn/core/variable.h compiles)
cvgnn_layering_probe(probe_graph_uses_nn cvgnn_graph cvgnn/nn/framework/module.h fails)
cvgnn_layering_probe(probe_nn_uses_graph cvgnn_nn cvgnn/graph/graph.h compiles)
cvgnn_layering_probe(probe_nn_uses_sim cvgnn_nn cvgnn/sim/env/swarm.h fails)
cvgnn_layering_probe(probe_sim_uses_nn cvgnn_sim cvgnn/nn/io/model_file.h compiles)
cvgnn_layering_probe(probe_sim_uses_app cvgnn_sim cvgnn/app/command_line.h fails)
cvgnn_layering_probe(probe_app_uses_sim cvgnn_app cvgnn/sim/train/dagger.h compiles)

add_test(NAME layering
  COMMAND ${CMAKE_COMMAND} -DBINARY_DIR=${PROJECT_BINARY_DIR} "-DPROBES=${CVGNN_LAYERING_PROBES}"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layering.cmake)
# It runs the build system on this tree; nothing else may at the same time.
set_tests_properties(layering PROPERTIES RESOURCE_LOCK build_tree TIMEOUT 600)

# What include roots cannot enforce: the order of sim/'s subsystems, and no two files of the
# library including each other (check_includes.py).
find_program(CVGNN_LAYERING_PYTHON python3 HINTS /usr/bin)
if(CVGNN_LAYERING_PYTHON)
  add_test(NAME include_order
    COMMAND ${CVGNN_LAYERING_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_includes.py ${PROJECT_SOURCE_DIR})
endif()
