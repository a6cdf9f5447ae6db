# The Python package `cvgnn`: a pybind11 extension (_cvgnn) over the library plus pure-Python
# modules (the Gymnasium-shaped environment, PyTorch interop). The build tree assembles the
# importable package in ${CMAKE_CURRENT_BINARY_DIR}/cvgnn; `cmake --install` copies it to the
# interpreter's site-packages, or to CVGNN_PYTHON_INSTALL_DIR (relative: under the prefix).

# Debian's interpreter by default: its site-packages has numpy, pytest and torch.
set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter the package is built for")
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()

# A sanitized extension loads into the ordinary interpreter when the sanitizer's shared runtime is
# loaded first: with ASan + UBSan the tests preload clang's runtime (LD_PRELOAD) and the extension
# links against it (-shared-libsan); with TSan, which cannot run in Debian's non-PIE interpreter,
# the tests run in python3-sanitized (below), which holds the runtime. GCC's sanitized builds have
# no Python package.
set(cvgnn_sanitizer_runtime "")
if(CVGNN_SANITIZE OR CVGNN_TSAN)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    if(CVGNN_TSAN)
      set(cvgnn_runtime_name tsan)
    else()
      set(cvgnn_runtime_name asan)
    endif()
    execute_process(
      COMMAND ${CMAKE_CXX_COMPILER}
              -print-file-name=libclang_rt.${cvgnn_runtime_name}-${CMAKE_SYSTEM_PROCESSOR}.so
      OUTPUT_VARIABLE cvgnn_sanitizer_runtime OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(NOT EXISTS "${cvgnn_sanitizer_runtime}")
      set(cvgnn_sanitizer_runtime "")
    endif()
  endif()
  set(cvgnn_python_sanitized ON)
else()
  set(cvgnn_python_sanitized OFF)
endif()
if(Python3_FOUND AND pybind11_FOUND AND (NOT cvgnn_python_sanitized OR cvgnn_sanitizer_runtime))
  set(cvgnn_python_default ON)
else()
  set(cvgnn_python_default OFF)
endif()
option(CVGNN_PYTHON "Build the Python package (pybind11)" ${cvgnn_python_default})
if(NOT CVGNN_PYTHON)
  return()
endif()
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(FATAL_ERROR "CVGNN_PYTHON needs Python 3 headers and pybind11 (Debian: python3-dev pybind11-dev)")
endif()
if(cvgnn_python_sanitized AND NOT cvgnn_sanitizer_runtime)
  message(FATAL_ERROR "a sanitized CVGNN_PYTHON needs clang's shared sanitizer runtime "
                      "(Debian: libclang-rt-14-dev)")
endif()
message(STATUS "cvgnn Python package for ${Python3_EXECUTABLE} (Python ${Python3_VERSION})")

set(CVGNN_PYTHON_PACKAGE_DIR ${CMAKE_CURRENT_BINARY_DIR}/cvgnn)

pybind11_add_module(_cvgnn MODULE NO_EXTRAS
  src/module.cpp src/exclusive_use.cpp src/core.cpp src/graph.cpp src/nn.cpp src/toolkit.cpp
  src/sim.cpp src/tasks.cpp src/plugin.cpp src/ops.cpp src/message_passing.cpp)
target_link_libraries(_cvgnn PRIVATE cvgnn::cvgnn)
target_compile_options(_cvgnn PRIVATE -Wall -Wextra)
if(cvgnn_python_sanitized AND NOT CVGNN_TSAN)
  target_link_options(_cvgnn PRIVATE -shared-libsan)
endif()
set_target_properties(_cvgnn PROPERTIES
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  LIBRARY_OUTPUT_DIRECTORY ${CVGNN_PYTHON_PACKAGE_DIR})

# ThreadSanitizer cannot run inside Debian's non-PIE /usr/bin/python3: a TSan build also makes
# python3-sanitized, the same interpreter embedded in a sanitized program (tools/).
if(CVGNN_TSAN)
  find_package(Python3 COMPONENTS Interpreter Development.Embed REQUIRED)
  add_executable(cvgnn_sanitized_interpreter tools/sanitized_interpreter.cpp)
  target_link_libraries(cvgnn_sanitized_interpreter PRIVATE Python3::Python)
  set_target_properties(cvgnn_sanitized_interpreter PROPERTIES
    OUTPUT_NAME python3-sanitized RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
endif()

# The pure-Python modules are copied next to the extension whenever they change.
set(cvgnn_python_sources __init__.py env.py torch.py invariance.py)
set(cvgnn_python_outputs "")
foreach(file ${cvgnn_python_sources})
  add_custom_command(OUTPUT ${CVGNN_PYTHON_PACKAGE_DIR}/${file}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/cvgnn/${file}
            ${CVGNN_PYTHON_PACKAGE_DIR}/${file}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cvgnn/${file}
    COMMENT "cvgnn/${file}")
  list(APPEND cvgnn_python_outputs ${CVGNN_PYTHON_PACKAGE_DIR}/${file})
endforeach()
add_custom_target(cvgnn_python ALL DEPENDS ${cvgnn_python_outputs} _cvgnn)
if(CVGNN_TSAN)
  add_dependencies(cvgnn_python cvgnn_sanitized_interpreter)
endif()

# Where `cmake --install` puts the package, relative to the install prefix so that
# `cmake --install --prefix P` puts it under P: the interpreter's platlib for the default prefix
# (on Debian, prefix /usr/local: lib/python3.X/dist-packages, which is on /usr/bin/python3's
# path), else the standard lib/python3.X/site-packages.
execute_process(
  COMMAND ${Python3_EXECUTABLE} -c
    "import os, sys, sysconfig; p = sys.argv[1]; lib = sysconfig.get_path('platlib'); rel = os.path.relpath(lib, p); print(rel if not rel.startswith('..') else sysconfig.get_path('platlib', 'posix_prefix', vars={'platbase': p, 'base': p})[len(p) + 1:])"
    ${CMAKE_INSTALL_PREFIX}
  OUTPUT_VARIABLE cvgnn_python_site OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE site_status)
if(NOT site_status EQUAL 0 OR cvgnn_python_site STREQUAL "")
  set(cvgnn_python_site lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages)
endif()
set(CVGNN_PYTHON_INSTALL_DIR ${cvgnn_python_site} CACHE PATH
  "Where `cmake --install` puts the cvgnn Python package (relative: under the install prefix)")
# The extension finds libcvgnn.so next to itself (a wheel bundles it there) or in the prefix's
# library directory.
if(IS_ABSOLUTE ${CVGNN_PYTHON_INSTALL_DIR})
  set(cvgnn_python_library_rpath ${CMAKE_INSTALL_FULL_LIBDIR})
else()
  file(RELATIVE_PATH cvgnn_python_to_lib /prefix/${CVGNN_PYTHON_INSTALL_DIR}/cvgnn
       /prefix/${CMAKE_INSTALL_LIBDIR})
  set(cvgnn_python_library_rpath "$ORIGIN/${cvgnn_python_to_lib}")
endif()
set_target_properties(_cvgnn PROPERTIES INSTALL_RPATH "$ORIGIN;${cvgnn_python_library_rpath}")
# What a wheel bundles (setup.py): the shared library inside the package directory.
install(TARGETS cvgnn LIBRARY DESTINATION ${CVGNN_PYTHON_INSTALL_DIR}/cvgnn
        COMPONENT python_bundle EXCLUDE_FROM_ALL NAMELINK_SKIP)
install(TARGETS _cvgnn LIBRARY DESTINATION ${CVGNN_PYTHON_INSTALL_DIR}/cvgnn COMPONENT python)
foreach(file ${cvgnn_python_sources})
  install(FILES cvgnn/${file} DESTINATION ${CVGNN_PYTHON_INSTALL_DIR}/cvgnn COMPONENT python)
endforeach()

if(CVGNN_BUILD_TESTS)
  if(CVGNN_TSAN)
    set(cvgnn_test_interpreter $<TARGET_FILE:cvgnn_sanitized_interpreter>)
  else()
    set(cvgnn_test_interpreter ${Python3_EXECUTABLE})
  endif()
  add_test(NAME python_tests
    COMMAND ${cvgnn_test_interpreter} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set(cvgnn_python_test_env
    "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};CVGNN_SOURCE_DIR=${PROJECT_SOURCE_DIR};CVGNN_BUILD_DIR=${PROJECT_BINARY_DIR}")
  if(CVGNN_TSAN)
    list(APPEND cvgnn_python_test_env "PYTHONMALLOC=malloc" "CVGNN_SANITIZED=tsan"
         "TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:history_size=4")
  elseif(cvgnn_python_sanitized)
    # The interpreter and NumPy leak by design at exit, so leak checking is off; every
    # allocation goes through malloc (PYTHONMALLOC), where the sanitizer sees it.
    list(APPEND cvgnn_python_test_env "LD_PRELOAD=${cvgnn_sanitizer_runtime}" "PYTHONMALLOC=malloc"
         "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1"
         "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1" "CVGNN_SANITIZED=asan")
  endif()
  # test_install.py builds packages from this tree (cmake --build, --install): nothing else may
  # build it at the same time.
  set_tests_properties(python_tests PROPERTIES ENVIRONMENT "${cvgnn_python_test_env}" TIMEOUT 1200
                       RESOURCE_LOCK build_tree)
endif()
