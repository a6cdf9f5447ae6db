# The kernel-reference sweep (test_kernel_reference): every fused kernel, at every layout its
# dispatcher can choose, against its scalar reference, at every vector width the width policy
# knows (16, 32 and 64 bytes), whatever the machine. Each source is compiled once per width
# with CVGNN_KERNEL_WIDE_BYTES set (a width wider than the target's registers compiles as
# several registers), and with the library's own code-generation flags, so the native build
# tests the native code and the portable build (the sanitized tree) the portable code.
set(CVGNN_KERNEL_SWEEP_SOURCES csr_rows_sweep.cpp row_kernels_sweep.cpp attention_sweep.cpp
    rotated_sweep.cpp conditioned_sweep.cpp)
# The row-invariant product is compiled without contraction in every build
# (core/CMakeLists.txt), and so are its kernels here.
set_source_files_properties(row_kernels_sweep.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

set(sweep_objects "")
foreach(width 16 32 64)
  add_library(kernel_sweep_${width} OBJECT ${CVGNN_KERNEL_SWEEP_SOURCES})
  target_compile_definitions(kernel_sweep_${width} PRIVATE CVGNN_KERNEL_WIDE_BYTES=${width})
  target_link_libraries(kernel_sweep_${width} PRIVATE cvgnn::cvgnn Catch2::Catch2)
  target_include_directories(kernel_sweep_${width} PRIVATE ${CVGNN_TESTS_DIR})
  target_compile_options(kernel_sweep_${width} PRIVATE -Wall -Wextra -fno-math-errno)
  if(CVGNN_HAVE_CX_FORTRAN_RULES)
    target_compile_options(kernel_sweep_${width} PRIVATE -fcx-fortran-rules)
  endif()
  if(CVGNN_NATIVE)
    target_compile_options(kernel_sweep_${width} PRIVATE -march=native -ffp-contract=off)
  endif()
  list(APPEND sweep_objects $<TARGET_OBJECTS:kernel_sweep_${width}>)
endforeach()
cvgnn_add_test(test_kernel_reference ${sweep_objects})
