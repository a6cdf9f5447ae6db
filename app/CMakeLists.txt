# app/: the `cvgnn` application on top of the library: the command line (parse, run, and the
# same over MPI ranks), the demo and the figures (plots.py). Not part of the installed library:
# cvgnn_app is linked by the program and by the tests of the command line.
cvgnn_include_root(app)
add_library(cvgnn_app STATIC
  command_parser.cpp command_runner.cpp command_line.cpp distributed_command.cpp demo.cpp
  task_command.cpp)
add_library(cvgnn::app ALIAS cvgnn_app)
target_include_directories(cvgnn_app PUBLIC ${CVGNN_BUILD_INCLUDE}/app)
target_link_libraries(cvgnn_app PUBLIC cvgnn::cvgnn)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(cvgnn_app PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(cvgnn_app PRIVATE -Wall -Wextra -fno-math-errno)

add_executable(cvgnn_cli cvgnn_main.cpp)
set_target_properties(cvgnn_cli PROPERTIES OUTPUT_NAME cvgnn RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_link_libraries(cvgnn_cli PRIVATE cvgnn_app)
target_compile_options(cvgnn_cli PRIVATE -Wall -Wextra)
file(RELATIVE_PATH cvgnn_bin_to_lib /prefix/${CMAKE_INSTALL_BINDIR} /prefix/${CMAKE_INSTALL_LIBDIR})
set_target_properties(cvgnn_cli PROPERTIES INSTALL_RPATH "$ORIGIN/${cvgnn_bin_to_lib}")
install(TARGETS cvgnn_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The plotting script sits where the program finds it (demo.h, find_plot_script): share/cvgnn/
# next to the program in the build tree, ../share/cvgnn/ from bin/ once installed.
configure_file(plots.py ${PROJECT_BINARY_DIR}/share/cvgnn/plots.py COPYONLY)
install(FILES plots.py DESTINATION ${CMAKE_INSTALL_DATADIR}/cvgnn)
