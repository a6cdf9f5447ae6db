# Tests under mpirun (docs/distributed.md): each program runs on several rank counts, the
# counts above the machine's cores oversubscribed. OpenMPI refuses to run as root and, in
# containers, may fail to map shared memory for single-copy transfers; the environment below
# allows both (MPICH ignores these variables).
set(CVGNN_MPI_TEST_ENV
  OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
  OMPI_MCA_rmaps_base_oversubscribe=1 OMPI_MCA_btl=self,vader
  OMPI_MCA_btl_vader_single_copy_mechanism=none)
# Under AddressSanitizer, LeakSanitizer reports OpenMPI's own allocations at exit (its plugins
# are unloaded before the report, so they cannot be suppressed by name): leak detection is off
# for these tests; memory errors are still caught.
if(CVGNN_SANITIZE OR CVGNN_FUZZ)
  list(APPEND CVGNN_MPI_TEST_ENV ASAN_OPTIONS=detect_leaks=0)
endif()
find_package(nlohmann_json 3 REQUIRED)

# cvgnn_add_mpi_test(name "1;2;4" source...): the program under mpirun -n K for each K.
function(cvgnn_add_mpi_test name ranks)
  add_executable(${name} ${ARGN})
  # Catch2 for its header only (sim_support.h): these programs have their own main().
  target_link_libraries(${name} PRIVATE cvgnn::cvgnn nlohmann_json::nlohmann_json Catch2::Catch2)
  target_include_directories(${name} PRIVATE ${CVGNN_TESTS_DIR})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  foreach(k ${ranks})
    add_test(NAME ${name}:ranks${k}
      COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${k} ${MPIEXEC_PREFLAGS}
              $<TARGET_FILE:${name}> ${CMAKE_CURRENT_BINARY_DIR}/${name}_work_${k}
              ${MPIEXEC_POSTFLAGS})
    set_tests_properties(${name}:ranks${k} PROPERTIES TIMEOUT 300 PROCESSORS ${k}
      ENVIRONMENT "${CVGNN_MPI_TEST_ENV}" LABELS mpi)
  endforeach()
endfunction()

cvgnn_add_mpi_test(test_mpi_context "1;2;3;4" test_mpi_context.cpp)
cvgnn_add_mpi_test(test_mpi_training "1;2;3" test_mpi_training.cpp)
cvgnn_add_mpi_test(test_mpi_sweep "2;3" test_mpi_sweep.cpp)
cvgnn_add_mpi_test(test_mpi_task_sweep "2;3" test_mpi_task_sweep.cpp)
cvgnn_add_mpi_test(test_mpi_swarm "1;2;3;4" test_mpi_swarm.cpp)
cvgnn_add_mpi_test(test_mpi_agents "1;2;3;4" test_mpi_agents.cpp)
cvgnn_add_mpi_test(test_mpi_command "2;3" test_mpi_command.cpp)
target_link_libraries(test_mpi_command PRIVATE cvgnn::app)
