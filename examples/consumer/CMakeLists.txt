# A project that uses slamjac the two ways docs/vendoring.md describes:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=<slamjac install prefix>   find_package(slamjac CONFIG)
#   cmake -S . -B build -DSLAMJAC_SOURCE_DIR=<slamjac checkout>         add_subdirectory
# Either way it links the one target slamjac::kernels. The test suite builds and runs it
# both ways (cmake/test_consumer.cmake, ctest test slamjac_consumer_project).
cmake_minimum_required(VERSION 3.18)
project(slamjac_consumer LANGUAGES CXX)

set(SLAMJAC_SOURCE_DIR "" CACHE PATH
    "A slamjac source tree to add_subdirectory; empty: find_package(slamjac CONFIG)")
if(SLAMJAC_SOURCE_DIR)
  add_subdirectory("${SLAMJAC_SOURCE_DIR}" slamjac)
else()
  find_package(slamjac 0.1 CONFIG REQUIRED)
endif()

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE slamjac::kernels)
target_compile_options(consumer PRIVATE -Wall -Wextra -Wpedantic -Werror)
