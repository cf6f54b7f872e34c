add_executable(lapose_bench bench_generate.cc)
target_link_libraries(lapose_bench PRIVATE lapose_lib benchmark::benchmark)
set_target_properties(lapose_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
