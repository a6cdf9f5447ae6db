# libFuzzer targets (-DCVGNN_FUZZ=ON, clang only). The whole build is instrumented for coverage
# and ASan + UBSan by the top-level CMakeLists.txt; these programs add libFuzzer's main.
# `make fuzz` builds them and runs each for FUZZ_SECONDS on a copy of fuzz/corpus/<target>.
find_package(nlohmann_json 3 REQUIRED)
foreach(target model_file checkpoint command_line training_record sweep_model model_json graph)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE cvgnn::app nlohmann_json::nlohmann_json)
  # support/scratch_directory.h, shared with the tests.
  target_include_directories(fuzz_${target} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_options(fuzz_${target} PRIVATE -Wall -Wextra -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
