cvgnn_add_test(test_sim
  test_swarm.cpp test_potential.cpp test_controller.cpp test_observation.cpp test_metrics.cpp
  test_rollout.cpp test_gnn_policy.cpp)
cvgnn_add_test(test_training test_training.cpp)
target_compile_definitions(test_training PRIVATE CVGNN_CLI_PATH="$<TARGET_FILE:cvgnn_cli>")
add_dependencies(test_training cvgnn_cli)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(test_training PRIVATE nlohmann_json::nlohmann_json)
cvgnn_add_test(test_checkpoint test_checkpoint.cpp test_recipe.cpp test_dagger_protocol.cpp)
target_link_libraries(test_checkpoint PRIVATE nlohmann_json::nlohmann_json cvgnn::app)
cvgnn_add_test(test_command_line test_command_line.cpp test_command_line_limits.cpp
  test_experiments.cpp test_rollout_html.cpp test_seeds.cpp test_demo.cpp
  test_feasibility_bounds.cpp test_task_command.cpp)
# The binary (run by some tests) and the source tree (docs/reliability.md, whose table of ranges
# a test compares with the help).
target_compile_definitions(test_command_line PRIVATE CVGNN_CLI_PATH="$<TARGET_FILE:cvgnn_cli>"
  CVGNN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_command_line cvgnn_cli gat_swarm_plugin)
target_compile_definitions(test_command_line PRIVATE
  CVGNN_EXAMPLE_PLUGIN="$<TARGET_FILE:gat_swarm_plugin>")
target_link_libraries(test_command_line PRIVATE nlohmann_json::nlohmann_json cvgnn::app)

# The viewer page in headless Chromium (Debian's chromium, which `make deps` installs).
find_program(CVGNN_CHROMIUM NAMES chromium chromium-browser)
find_program(CVGNN_TEST_PYTHON python3 HINTS /usr/bin)
if(CVGNN_CHROMIUM AND CVGNN_TEST_PYTHON)
  add_test(NAME viewer_browser
    COMMAND ${CVGNN_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_viewer.py
      --cvgnn $<TARGET_FILE:cvgnn_cli> --chromium ${CVGNN_CHROMIUM}
      --work ${CMAKE_CURRENT_BINARY_DIR}/viewer_work)
  set_tests_properties(viewer_browser PROPERTIES LABELS browser TIMEOUT 300)
else()
  message(STATUS "chromium not found: the viewer test (ctest label browser) is not registered; "
                 "`make deps` installs chromium")
endif()

cvgnn_add_test(test_threads test_threads.cpp)
target_link_libraries(test_threads PRIVATE cvgnn::app)

# The default recipe against paper-2026 in two real trainings (about 20 s; not under the
# sanitizers, which skip the slow label).
add_executable(test_recipe_quality test_recipe_quality.cpp $<TARGET_OBJECTS:cvgnn_catch_main>)
target_link_libraries(test_recipe_quality PRIVATE cvgnn::cvgnn Catch2::Catch2)
target_include_directories(test_recipe_quality PRIVATE ${CVGNN_TESTS_DIR})
target_compile_options(test_recipe_quality PRIVATE -Wall -Wextra)
catch_discover_tests(test_recipe_quality TEST_PREFIX "test_recipe_quality:"
  PROPERTIES TIMEOUT 900 LABELS slow)

# Flocking's numbers, byte for byte, against files written before the task interface (by the
# GCC build: other compilers compare the evaluation summary's statistics to 1e-12), through the
# command's default task and through --task flocking.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(flocking_reference_exact ON)
else()
  set(flocking_reference_exact OFF)
endif()
foreach(variant default task)
  set(task_args "")
  if(variant STREQUAL "task")
    set(task_args -DTASK=flocking)
  endif()
  add_test(NAME flocking_reference_${variant}
    COMMAND ${CMAKE_COMMAND} -DCVGNN=$<TARGET_FILE:cvgnn_cli>
      -DDATA=${CMAKE_CURRENT_SOURCE_DIR}/data/flocking_reference
      -DWORK=${CMAKE_CURRENT_BINARY_DIR}/flocking_reference_${variant}
      -DEXACT=${flocking_reference_exact} -DPYTHON=${CVGNN_TEST_PYTHON} ${task_args}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/flocking_reference.cmake)
endforeach()

cvgnn_add_test(test_tasks test_tasks.cpp)
