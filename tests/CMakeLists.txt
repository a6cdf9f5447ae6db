find_package(Catch2 2 REQUIRED)
set(CVGNN_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
include(Catch)

add_library(cvgnn_catch_main OBJECT catch_main.cpp)
target_link_libraries(cvgnn_catch_main PUBLIC Catch2::Catch2)

# cvgnn_add_test(name source...): one Catch2 executable; every TEST_CASE becomes a ctest test.
function(cvgnn_add_test name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:cvgnn_catch_main>)
  target_link_libraries(${name} PRIVATE cvgnn::cvgnn Catch2::Catch2 Eigen3::Eigen)
  target_include_directories(${name} PRIVATE ${CVGNN_TESTS_DIR})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  catch_discover_tests(${name} TEST_PREFIX "${name}:" PROPERTIES TIMEOUT 600)
endfunction()

foreach(part core graph nn sim kernels fuzz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()

if(CVGNN_MPI)
  add_subdirectory(mpi)
endif()
add_subdirectory(layering)

# The threaded tests of every layer in one binary, for the ThreadSanitizer tree (make test-tsan):
# the thread pool, reductions, message passing, the kernels and radius graphs at 1-3 threads,
# training and evaluation at 1 and 2 threads, without building the rest of the suite under TSan.
if(CVGNN_TSAN)
  cvgnn_add_test(test_tsan_threads core/test_thread_pool.cpp core/test_reduce.cpp
    graph/test_thread_determinism.cpp graph/test_message_passing.cpp sim/test_threads.cpp)
  target_link_libraries(test_tsan_threads PRIVATE cvgnn::app)
endif()

# The installed package works from an outside CMake project (find_package(cvgnn CONFIG)).
add_test(NAME consumer_project
  COMMAND ${CMAKE_COMMAND}
    -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DBINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer_test.cmake)
set_tests_properties(consumer_project PROPERTIES TIMEOUT 900 LABELS slow)
