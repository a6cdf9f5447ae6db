# An outside project that uses an installed cvgnn the way a user would.
cmake_minimum_required(VERSION 3.20)
project(cvgnn_consumer LANGUAGES CXX)
find_package(cvgnn CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE cvgnn::cvgnn)
# The same program on the engine's layer alone: each layer is a target of its own.
add_executable(consumer_core main.cpp)
target_link_libraries(consumer_core PRIVATE cvgnn::core)

# Every installed header on its own (HEADER_LIST names them; run_consumer_test.cmake writes it).
if(HEADER_LIST)
  include(${HEADER_LIST})
  set(sources "")
  foreach(header ${CVGNN_INSTALLED_HEADERS})
    string(MAKE_C_IDENTIFIER ${header} id)
    set(source ${CMAKE_CURRENT_BINARY_DIR}/headers/${id}.cpp)
    file(WRITE ${source} "#include <${header}>\n#include <${header}>  // include guards\n")
    list(APPEND sources ${source})
  endforeach()
  add_library(every_header OBJECT ${sources})
  target_link_libraries(every_header PRIVATE cvgnn::cvgnn)
  # Parsed and checked (templates instantiated), not compiled to code: the question is whether a
  # header stands on its own, and code generation was a third of this test's time.
  target_compile_options(every_header PRIVATE -Wall -Wextra -Werror -fsyntax-only)
endif()
