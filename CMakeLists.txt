cmake_minimum_required(VERSION 3.20)
project(cvgnn VERSION 0.1.0 LANGUAGES CXX)

# cvgnn: complex-valued, basis-invariant graph neural networks.
# One library target (cvgnn, alias cvgnn::cvgnn) built from core/, graph/, nn/ and sim/;
# dependencies point one way: core <- graph <- nn <- sim.

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(CVGNN_BUILD_TESTS "Build the Catch2 tests" ON)
option(CVGNN_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(CVGNN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(CVGNN_NATIVE "Compile for the build machine's CPU (-march=native)" OFF)

if(CVGNN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
# ThreadSanitizer (`make test-tsan`): the thread pool, the threaded tests and the Python threads.
option(CVGNN_TSAN "Build with ThreadSanitizer" OFF)
if(CVGNN_TSAN)
  if(CVGNN_SANITIZE)
    message(FATAL_ERROR "CVGNN_TSAN and CVGNN_SANITIZE exclude each other (one sanitizer runtime)")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
# libFuzzer targets in fuzz/ (clang only): everything is built with coverage instrumentation
# and ASan + UBSan; `make fuzz` runs them.
option(CVGNN_FUZZ "Build the libFuzzer targets in fuzz/ (clang)" OFF)
if(CVGNN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "CVGNN_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
# MPI (docs/distributed.md): distributed sweeps, data-parallel training and the domain-decomposed
# swarm. On by default when an MPI is found; without it the same code runs as one process.
find_package(MPI COMPONENTS CXX QUIET)
option(CVGNN_MPI "Build the MPI parts (sweeps, training and swarms over ranks)" ${MPI_CXX_FOUND})
if(CVGNN_MPI)
  find_package(MPI REQUIRED COMPONENTS CXX)
endif()

# In-tree code includes headers as <cvgnn/core/tensor.h>, exactly as installed code does:
# the build tree gets an include/cvgnn link to the source root.
set(CVGNN_BUILD_INCLUDE ${CMAKE_CURRENT_BINARY_DIR}/include)
file(MAKE_DIRECTORY ${CVGNN_BUILD_INCLUDE})
if(NOT EXISTS ${CVGNN_BUILD_INCLUDE}/cvgnn)
  file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR} ${CVGNN_BUILD_INCLUDE}/cvgnn SYMBOLIC)
endif()

add_library(cvgnn)
add_library(cvgnn::cvgnn ALIAS cvgnn)
target_compile_features(cvgnn PUBLIC cxx_std_20)
target_include_directories(cvgnn PUBLIC
  $<BUILD_INTERFACE:${CVGNN_BUILD_INCLUDE}>
  $<INSTALL_INTERFACE:include>)
# Eigen is header-only; one installed header (sim/potential_autodiff.h, forward-mode
# AutoDiffScalar) uses it, so the package config finds it for consumers too.
target_link_libraries(cvgnn PUBLIC Eigen3::Eigen Threads::Threads)
if(CVGNN_MPI)
  # Only sim/mpi_context.cpp includes mpi.h (sim/CMakeLists.txt gives it MPI's include path and
  # CVGNN_HAVE_MPI), so the other sources compile, and hit ccache, exactly as without MPI.
  target_link_libraries(cvgnn PRIVATE $<LINK_ONLY:MPI::MPI_CXX>)
endif()
target_compile_options(cvgnn PRIVATE -Wall -Wextra)
# Complex multiply and divide without the C99 Annex G inf/NaN recovery path (a libcall per
# operation otherwise); non-finite values are rejected at the inputs instead.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-fcx-fortran-rules CVGNN_HAVE_CX_FORTRAN_RULES)
if(CVGNN_HAVE_CX_FORTRAN_RULES)
  target_compile_options(cvgnn PRIVATE -fcx-fortran-rules)
endif()
# The same flag for user code with its own complex kernels (docs/extending.md): opt in by
# linking cvgnn::fast_complex. It is not forced on every consumer because it changes the
# inf/NaN semantics of complex multiply and divide in the consumer's own code.
add_library(cvgnn_fast_complex INTERFACE)
add_library(cvgnn::fast_complex ALIAS cvgnn_fast_complex)
set_target_properties(cvgnn_fast_complex PROPERTIES EXPORT_NAME fast_complex)
target_compile_options(cvgnn_fast_complex INTERFACE
  $<$<AND:$<COMPILE_LANG_AND_ID:CXX,GNU>,$<BOOL:${CVGNN_HAVE_CX_FORTRAN_RULES}>>:-fcx-fortran-rules>)
# cvgnn never reads errno: without it sqrt compiles to one instruction and loops vectorise.
target_compile_options(cvgnn PRIVATE -fno-math-errno)
if(CVGNN_NATIVE)
  # No fused multiply-add contraction: the elementwise, graph and reduction kernels give the
  # same bits as a portable build. The GEMMs (core/ops_matmul.cpp) are the exception: Eigen's
  # complex kernel needs contraction for its full rate (core/CMakeLists.txt).
  # What is and is not bit-identical across builds: docs/engine.md.
  target_compile_options(cvgnn PRIVATE -march=native -ffp-contract=off)
endif()
set_target_properties(cvgnn PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Each layer lists its own sources and public headers (CVGNN_PUBLIC_HEADERS).
set(CVGNN_PUBLIC_HEADERS "")
foreach(part core graph nn sim)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()

# ---- install and package config -------------------------------------------------------------
include(CMakePackageConfigHelpers)
foreach(header ${CVGNN_PUBLIC_HEADERS})
  get_filename_component(dir ${header} DIRECTORY)
  install(FILES ${header} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cvgnn/${dir})
endforeach()
install(TARGETS cvgnn cvgnn_fast_complex EXPORT cvgnnTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT cvgnnTargets NAMESPACE cvgnn:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cvgnn)
configure_package_config_file(cmake/cvgnnConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/cvgnnConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cvgnn)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/cvgnnConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/cvgnnConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/cvgnnConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cvgnn)

# ---- tests and benchmarks -------------------------------------------------------------------
if(CVGNN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
add_subdirectory(docs/examples)
if(CVGNN_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(CVGNN_FUZZ)
  add_subdirectory(fuzz)
endif()

# The Python package (python/CMakeLists.txt defines CVGNN_PYTHON: ON when pybind11 and the
# Python headers are found).
if(NOT DEFINED CVGNN_PYTHON OR CVGNN_PYTHON)
  add_subdirectory(python)
endif()
