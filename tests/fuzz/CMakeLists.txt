# The fuzz targets' corpus and crash inputs as regression tests, and the corpus generator.
cvgnn_add_test(test_fuzz_corpus test_fuzz_corpus.cpp)
target_compile_definitions(test_fuzz_corpus PRIVATE CVGNN_FUZZ_DIR="${PROJECT_SOURCE_DIR}/fuzz")
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(test_fuzz_corpus PRIVATE nlohmann_json::nlohmann_json)
add_executable(make_fuzz_corpus make_fuzz_corpus.cpp)
target_link_libraries(make_fuzz_corpus PRIVATE cvgnn::cvgnn nlohmann_json::nlohmann_json)
target_compile_options(make_fuzz_corpus PRIVATE -Wall -Wextra)
