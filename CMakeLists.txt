cmake_minimum_required(VERSION 3.25)
project(lapose VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  # A tracker is useless unoptimised: default to Release.
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(LAPOSE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(LAPOSE_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
# -DLAPOSE_SANITIZE=thread (or address): the tracker's tests under ThreadSanitizer, e.g.
#   cmake -S . -B build-tsan -DLAPOSE_SANITIZE=thread -DCMAKE_BUILD_TYPE=RelWithDebInfo -DLAPOSE_BUILD_BENCHMARKS=OFF
#   cmake --build build-tsan --target lapose_tests && build-tsan/src/lapose/lapose_tests --gtest_filter='Tracker*:BoundedQueue*:Igtl*'
set(LAPOSE_SANITIZE "" CACHE STRING "Build with -fsanitize=<value> (thread, address)")
if(LAPOSE_SANITIZE)
  add_compile_options(-fsanitize=${LAPOSE_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${LAPOSE_SANITIZE})
endif()

# Every dependency comes from Debian 12 (see scripts/install-deps.sh).
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d dnn highgui)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(Threads REQUIRED)
# Debian's libopenigtlink-dev installs its CMake package outside the default prefix path.
find_package(OpenIGTLink REQUIRED NO_MODULE PATHS /usr/lib/openigtlink)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

if(LAPOSE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

add_subdirectory(src/lapose)
add_subdirectory(src/exe)
if(LAPOSE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
