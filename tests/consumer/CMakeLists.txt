# An outside project that uses an installed cvgnn the way a user would.
cmake_minimum_required(VERSION 3.20)
project(cvgnn_consumer LANGUAGES CXX)
find_package(cvgnn CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE cvgnn::cvgnn)
