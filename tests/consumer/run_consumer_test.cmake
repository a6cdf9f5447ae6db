# ctest driver: install the built cvgnn into a scratch prefix, then configure, build and run
# outside projects against it with find_package(cvgnn CONFIG):
#   tests/consumer                 every installed header compiles on its own, plus a small program
#   docs/examples/extending        docs/extending.md's user layer and model, trained and checked
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BINARY_DIR} --prefix ${WORK_DIR}/prefix
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "cmake --install failed (${rc})")
endif()

# One translation unit per installed header: each must compile with only find_package(cvgnn).
file(GLOB_RECURSE headers RELATIVE ${WORK_DIR}/prefix/include ${WORK_DIR}/prefix/include/cvgnn/*.h)
list(LENGTH headers count)
if(count LESS 30)
  message(FATAL_ERROR "only ${count} headers were installed")
endif()
# The application's plotting script is installed where the installed program looks for it.
foreach(file bin/cvgnn share/cvgnn/plots.py)
  if(NOT EXISTS ${WORK_DIR}/prefix/${file})
    message(FATAL_ERROR "cmake --install did not install ${file}")
  endif()
endforeach()
set(list_file ${WORK_DIR}/headers.cmake)
file(WRITE ${list_file} "set(CVGNN_INSTALLED_HEADERS \"${headers}\")\n")

function(build_and_run name source_dir)
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${source_dir} -B ${WORK_DIR}/${name}
                          -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=Release
                          -DHEADER_LIST=${list_file}
                  RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "configuring ${name} failed (${rc})")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK_DIR}/${name} -j2 RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "building ${name} failed (${rc})")
  endif()
  foreach(program ${ARGN})
    execute_process(COMMAND ${WORK_DIR}/${name}/${program} WORKING_DIRECTORY ${WORK_DIR}
                    RESULT_VARIABLE rc)
    if(rc)
      message(FATAL_ERROR "${name}: ${program} failed (${rc})")
    endif()
  endforeach()
endfunction()

build_and_run(consumer ${SOURCE_DIR}/tests/consumer consumer consumer_core)
build_and_run(extending ${SOURCE_DIR}/docs/examples/extending attention_example gat_example
              conditioned_example)

# The plugin built against the installed package (docs/extending.md, "A plugin"): the installed
# command trains and evaluates its architecture, and the installed Python package loads it.
set(plugin ${WORK_DIR}/extending/libgat_swarm_plugin.so)
if(NOT EXISTS ${plugin})
  message(FATAL_ERROR "the example plugin was not built: ${plugin}")
endif()
foreach(step "train;--arch;outside_gat;--layers;1;--width;4;--episodes;1;--out;${WORK_DIR}/gat.json"
             "eval;--model;${WORK_DIR}/gat.json;--episodes;1;--agents;12;--out;${WORK_DIR}/gat_eval")
  execute_process(COMMAND ${WORK_DIR}/prefix/bin/cvgnn ${step} --plugin ${plugin}
                  WORKING_DIRECTORY ${WORK_DIR} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "the installed cvgnn with the plugin: ${step} failed (${rc})")
  endif()
endforeach()
load_cache(${BINARY_DIR} READ_WITH_PREFIX cache_ CVGNN_PYTHON CVGNN_PYTHON_INSTALL_DIR
           Python3_EXECUTABLE CVGNN_SANITIZE CVGNN_TSAN)
if(cache_CVGNN_PYTHON AND NOT cache_CVGNN_SANITIZE AND NOT cache_CVGNN_TSAN)
  set(PYTHON_PACKAGE_DIR ${cache_CVGNN_PYTHON_INSTALL_DIR})
  set(PYTHON ${cache_Python3_EXECUTABLE})
endif()
if(PYTHON_PACKAGE_DIR)
  execute_process(
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${WORK_DIR}/prefix/${PYTHON_PACKAGE_DIR}
            ${PYTHON} -c "import cvgnn, sys; assert cvgnn.__file__.startswith(sys.argv[1]); assert cvgnn.load_plugin(sys.argv[2]) == ['outside_gat']; cvgnn.load_model(sys.argv[3])"
            ${WORK_DIR}/prefix ${plugin} ${WORK_DIR}/gat.json
    WORKING_DIRECTORY ${WORK_DIR} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "the installed Python package did not load the plugin (${rc})")
  endif()
endif()
