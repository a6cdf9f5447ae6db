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
