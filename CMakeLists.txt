cmake_minimum_required(VERSION 3.20)
project(cvgnn VERSION 0.1.0 LANGUAGES CXX)

# cvgnn: complex-valued, basis-invariant graph neural networks.
# Four layer targets, cvgnn::core <- cvgnn::graph <- cvgnn::nn <- cvgnn::sim, the shared library
# cvgnn::cvgnn holding all four, and the `cvgnn` application (app/) on top; docs/architecture.md.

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

# ---- the layers: one target each, dependencies pointing one way -----------------------------
# cvgnn::core <- cvgnn::graph <- cvgnn::nn <- cvgnn::sim, and cvgnn::cvgnn (libcvgnn.so), the
# library users link. Code includes headers as <cvgnn/core/tensor.h>, exactly as installed code does. In the
# build tree every layer has its own include root (include/<layer>/cvgnn/<layer>, a link to the
# layer's folder), which only that layer and the layers above it see: a header of a higher
# layer is not found, so an include against the arrows fails to compile (tests/layering).
set(CVGNN_BUILD_INCLUDE ${CMAKE_CURRENT_BINARY_DIR}/include)
function(cvgnn_include_root layer)
  set(root ${CVGNN_BUILD_INCLUDE}/${layer})
  file(MAKE_DIRECTORY ${root}/cvgnn)
  if(NOT EXISTS ${root}/cvgnn/${layer})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${layer} ${root}/cvgnn/${layer} SYMBOLIC)
  endif()
endfunction()

include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-fcx-fortran-rules CVGNN_HAVE_CX_FORTRAN_RULES)

# cvgnn_layer(<layer> <layers it builds on>...): the static library cvgnn_<layer>, alias and
# export name cvgnn::<layer>, with the library's compile options. Its sources and public headers
# come from <layer>/CMakeLists.txt.
set(CVGNN_LAYERS "")
function(cvgnn_layer layer)
  cvgnn_include_root(${layer})
  add_library(cvgnn_${layer})
  add_library(cvgnn::${layer} ALIAS cvgnn_${layer})
  set_target_properties(cvgnn_${layer} PROPERTIES EXPORT_NAME ${layer} POSITION_INDEPENDENT_CODE ON)
  target_compile_features(cvgnn_${layer} PUBLIC cxx_std_20)
  target_include_directories(cvgnn_${layer} PUBLIC
    $<BUILD_INTERFACE:${CVGNN_BUILD_INCLUDE}/${layer}> $<INSTALL_INTERFACE:include>)
  foreach(below ${ARGN})
    target_link_libraries(cvgnn_${layer} PUBLIC cvgnn_${below})
  endforeach()
  target_compile_options(cvgnn_${layer} PRIVATE -Wall -Wextra)
  # Complex multiply and divide without the C99 Annex G inf/NaN recovery path (a libcall per
  # operation otherwise); non-finite values are rejected at the inputs instead.
  if(CVGNN_HAVE_CX_FORTRAN_RULES)
    target_compile_options(cvgnn_${layer} PRIVATE -fcx-fortran-rules)
  endif()
  # cvgnn never reads errno: without it sqrt compiles to one instruction and loops vectorise.
  target_compile_options(cvgnn_${layer} PRIVATE -fno-math-errno)
  # The layers are linked into a shared library too: without this, -fPIC would forbid inlining
  # any function with external linkage inside its own file (it could be interposed at load time).
  target_compile_options(cvgnn_${layer} PRIVATE -fno-semantic-interposition)
  if(CVGNN_NATIVE)
    # No fused multiply-add contraction: the fused kernels, the real elementwise and the
    # reduction kernels give the same bits as a portable build. The GEMMs (core/ops_matmul.cpp)
    # are the exception: Eigen's complex kernel needs contraction for its full rate
    # (core/CMakeLists.txt); and GCC 12 still fuses some std::complex products. What is and is
    # not bit-identical across builds: docs/engine.md.
    target_compile_options(cvgnn_${layer} PRIVATE -march=native -ffp-contract=off)
  endif()
  set(CVGNN_LAYERS ${CVGNN_LAYERS} ${layer} PARENT_SCOPE)
endfunction()

# cvgnn_public_headers(<layer> <headers relative to the layer's folder>...): installed under
# include/cvgnn/<layer>/.
function(cvgnn_public_headers layer)
  foreach(header ${ARGN})
    get_filename_component(dir ${header} DIRECTORY)
    install(FILES ${PROJECT_SOURCE_DIR}/${layer}/${header}
            DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cvgnn/${layer}/${dir})
  endforeach()
endfunction()

cvgnn_layer(core)
cvgnn_layer(graph core)
cvgnn_layer(nn graph)
cvgnn_layer(sim nn)
# Eigen is header-only; installed headers use it (core's tensors, sim/env/potential_autodiff.h's
# forward-mode AutoDiffScalar), so the package config finds it for consumers too.
target_link_libraries(cvgnn_core PUBLIC Eigen3::Eigen Threads::Threads)
foreach(layer core graph nn sim)
  add_subdirectory(${layer})
endforeach()

# cvgnn::cvgnn is the shared library libcvgnn.so: every layer in one object, so that a process
# has one of everything global, above all one architecture registry, whether the library is
# reached from a program, the Python extension or a user's plugin (nn/io/plugin.h). The layers'
# static archives stay available: cvgnn::cvgnn_static (all of them) or cvgnn::core ... cvgnn::sim.
# Never link both into one program: each would bring its own registry.
add_library(cvgnn SHARED)
add_library(cvgnn::cvgnn ALIAS cvgnn)
set_target_properties(cvgnn PROPERTIES
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
target_compile_features(cvgnn PUBLIC cxx_std_20)
target_include_directories(cvgnn PUBLIC
  $<BUILD_INTERFACE:${CVGNN_BUILD_INCLUDE}/core> $<BUILD_INTERFACE:${CVGNN_BUILD_INCLUDE}/graph>
  $<BUILD_INTERFACE:${CVGNN_BUILD_INCLUDE}/nn> $<BUILD_INTERFACE:${CVGNN_BUILD_INCLUDE}/sim>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(cvgnn PUBLIC Eigen3::Eigen Threads::Threads)
# Every object of every archive goes in (not only those something references: the registry's
# entries register themselves); linking the archives normally as well brings their own
# dependencies (NLopt, zlib, MPI). Calls inside the library bind locally (-Bsymbolic-functions).
target_link_options(cvgnn PRIVATE -Wl,--whole-archive $<TARGET_FILE:cvgnn_core>
  $<TARGET_FILE:cvgnn_graph> $<TARGET_FILE:cvgnn_nn> $<TARGET_FILE:cvgnn_sim>
  -Wl,--no-whole-archive -Wl,-Bsymbolic-functions)
target_link_libraries(cvgnn PRIVATE cvgnn_sim)
# An empty source: the library's code is in the archives.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/cvgnn_shared.cpp "// libcvgnn.so: see CMakeLists.txt\n")
target_sources(cvgnn PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/cvgnn_shared.cpp)

add_library(cvgnn_static INTERFACE)
add_library(cvgnn::cvgnn_static ALIAS cvgnn_static)
set_target_properties(cvgnn_static PROPERTIES EXPORT_NAME cvgnn_static)
target_link_libraries(cvgnn_static INTERFACE cvgnn_sim)

# The same complex-arithmetic flag for user code with its own complex kernels
# (docs/extending.md): opt in by linking cvgnn::fast_complex. It is not forced on every consumer
# because it changes the inf/NaN semantics of complex multiply and divide in the consumer's code.
add_library(cvgnn_fast_complex INTERFACE)
add_library(cvgnn::fast_complex ALIAS cvgnn_fast_complex)
set_target_properties(cvgnn_fast_complex PROPERTIES EXPORT_NAME fast_complex)
target_compile_options(cvgnn_fast_complex INTERFACE
  $<$<AND:$<COMPILE_LANG_AND_ID:CXX,GNU>,$<BOOL:${CVGNN_HAVE_CX_FORTRAN_RULES}>>:-fcx-fortran-rules>)

# The `cvgnn` application (command line, demo, figures): built on the library, not part of it.
add_subdirectory(app)

# ---- install and package config -------------------------------------------------------------
include(CMakePackageConfigHelpers)
install(TARGETS cvgnn_core cvgnn_graph cvgnn_nn cvgnn_sim cvgnn cvgnn_static cvgnn_fast_complex EXPORT cvgnnTargets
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
