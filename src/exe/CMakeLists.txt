add_executable(lapose lapose.cc commands.cc track_commands.cc metrics_command.cc train_command.cc)
target_link_libraries(lapose PRIVATE lapose_lib CLI11::CLI11)
# lapose train runs this tree's scripts/train-detector.sh.
target_compile_definitions(lapose PRIVATE LAPOSE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The binary sits at build/lapose, as the README says.
set_target_properties(lapose PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
