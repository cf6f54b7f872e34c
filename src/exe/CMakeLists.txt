add_executable(lapose lapose.cc commands.cc track_commands.cc metrics_command.cc)
target_link_libraries(lapose PRIVATE lapose_lib CLI11::CLI11)
# The binary sits at build/lapose, as the README says.
set_target_properties(lapose PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
