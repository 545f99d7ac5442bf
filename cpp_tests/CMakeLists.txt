# C++ kernel tests. Every cpp_tests/test_*.cpp becomes one GoogleTest executable whose
# tests ctest runs individually; a new error family needs none (the driver and the header
# checks below cover every kernel of kernels.json), and may add its test_<family>.cpp.
include(GoogleTest)

# SLAMJAC_SANITIZE=ON builds the same tests, but for the fused-linearization checks,
# under AddressSanitizer and UndefinedBehaviorSanitizer (any report aborts the test), at
# SLAMJAC_SANITIZE_OPT: scripts/test.sh runs them in a second build folder, with clang++.
option(SLAMJAC_SANITIZE "Build the C++ tests with -fsanitize=address,undefined" OFF)
# -O0: the sanitizer build's compile was 553 s of a 23-minute CI run at -O1 on this kind of
# machine (GCC at -O1 optimises the instrumented code, which costs most for the largest
# kernels); -O0 compiles about twice as fast and instruments every access the source makes.
set(SLAMJAC_SANITIZE_OPT "-O0" CACHE STRING "Optimisation level of the sanitizer build")
set(SLAMJAC_SANITIZER_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all
    -fno-omit-frame-pointer)
# GCC's points-to analysis ("tree PTA" in -ftime-report) is superlinear in the size of a
# function, and ASan makes every local's address taken: ImuErrorWeighted<double> alone
# took 140 s to compile at -O1, 120 s of it in PTA; 20 s without it. It is an optimisation,
# not a check: the instrumentation is inserted either way (with less alias knowledge the
# optimiser removes fewer memory accesses, so fewer escape being checked).
option(SLAMJAC_SANITIZE_NO_PTA "Sanitizer build with GCC: add -fno-tree-pta (compile time)" ON)
set(SLAMJAC_SANITIZE_COMPILE_SPEED "")
if(SLAMJAC_SANITIZE_NO_PTA AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(SLAMJAC_SANITIZE_COMPILE_SPEED -fno-tree-pta)
endif()

function(slamjac_test_target_options target)
  if(SLAMJAC_SANITIZE)
    set(opt ${SLAMJAC_SANITIZE_OPT} ${SLAMJAC_SANITIZE_COMPILE_SPEED} ${SLAMJAC_SANITIZER_FLAGS})
    target_link_options(${target} PRIVATE ${SLAMJAC_SANITIZER_FLAGS})
    # kernel_harness.h: the first 200 of each check's 1000 seeded samples (the Release
    # build checks accuracy on all of them; this one looks for memory errors and UB)
    target_compile_definitions(${target} PRIVATE SLAMJAC_TEST_SAMPLES=200)
    # Nor the fused linearizations (kernel_harness.h): they are most of a family test's
    # compile time, and straight-line code of the same printers as the kernels, whose
    # every access to a fixed-size output Eigen's assertions check in the Release run
    # (NDEBUG undefined below), which runs these checks in full.
    target_compile_definitions(${target} PRIVATE SLAMJAC_NO_CPP_LINEARIZATION_TESTS)
  else()
    set(opt $<$<CONFIG:Release>:-O2>)   # override CMake's -O3: faster to compile, same checks
  endif()
  # Clang at -Wpedantic flags GoogleTest's own TYPED_TEST_SUITE(Suite, Types) (its macro
  # takes a variadic name generator the tests do not pass); not a warning about our code.
  set(compiler_specific "")
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    set(compiler_specific -Wno-gnu-zero-variadic-macro-arguments)
  endif()
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Werror ${compiler_specific}
    ${opt}
    -UNDEBUG)                  # keep Eigen's bounds assertions on in the tests
  set_target_properties(${target} PROPERTIES
    CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
endfunction()

find_package(Python3 COMPONENTS Interpreter REQUIRED)
get_filename_component(SLAMJAC_KERNELS_JSON "${SLAMJAC_KERNEL_INCLUDE_DIR}/../../kernels.json" ABSOLUTE)

# kernel_traits/<family>.h: every kernel's names, input and Jacobian types and call, from
# kernels.json (cpp_tests/kernel_traits.py), so a test descriptor does not repeat them.
# Written at configure time; a change of kernels.json or of the script re-runs CMake.
set(traits_script "${CMAKE_CURRENT_SOURCE_DIR}/kernel_traits.py")
set(traits_dir "${CMAKE_CURRENT_BINARY_DIR}/traits")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${traits_script}")
execute_process(
  COMMAND "${Python3_EXECUTABLE}" "${traits_script}" "${SLAMJAC_KERNELS_JSON}" "${traits_dir}"
  ERROR_VARIABLE traits_error RESULT_VARIABLE traits_result)
if(NOT traits_result EQUAL 0)
  message(FATAL_ERROR "cpp_tests/kernel_traits.py failed: ${traits_error}")
endif()

# Precompiled once for every test executable (but test_call_forms, compiled at its own
# warning level): the standard, Eigen and GoogleTest headers they include, about 2.3 of
# each test's compile CPU-s, parsed again by every one. Only headers the tests include
# anyway, before the generated ones (kernel_harness.h, manifold_fd.h): none of the
# generated headers is precompiled, so what each test compiles is unchanged (that a
# generated header includes what it uses is scripts/check_generated_cpp.py's check).
option(SLAMJAC_TEST_PCH "Precompile the standard, Eigen and GoogleTest headers of the C++ tests" ON)
if(SLAMJAC_TEST_PCH)
  set(pch_source "${CMAKE_CURRENT_BINARY_DIR}/test_pch.cpp")
  if(NOT EXISTS "${pch_source}")
    file(WRITE "${pch_source}" "// the precompiled headers' object (cpp_tests/CMakeLists.txt)\n")
  endif()
  add_library(slamjac_test_pch OBJECT "${pch_source}")
  target_link_libraries(slamjac_test_pch PRIVATE slamjac::kernels GTest::gtest)
  slamjac_test_target_options(slamjac_test_pch)
  target_precompile_headers(slamjac_test_pch PRIVATE
    <algorithm> <array> <cmath> <cstddef> <cstdint> <cstdio> <limits> <random> <sstream>
    <string> <tuple> <type_traits> <utility>
    <Eigen/Cholesky> <Eigen/Core> <Eigen/Geometry> <gtest/gtest.h>)
endif()

# Build order. `make -jN` starts the targets in the order they are defined here and the
# build ends with its last compile, so the test executables are defined largest first, and
# the kernel driver's small units (< 10 CPU-s each) after them, to fill the last gaps.
# A family test's compile time is nearly all in its generated headers (their template
# instantiation and optimisation), so its cost is estimated as their size plus its own:
# measured at -O2 with g++ 12, test_cameras 118 CPU-s (952 kB of headers), test_vio,
# test_relative_pose and test_imu about 75 each (0.8-1.1 MB), the rest under 40. Defined
# in file-name order, test_vio started last and the build ran on one CPU for its final
# minute (C++ build 325 s for 571 CPU-s on 2 CPUs). A wrong estimate costs only time.
file(GLOB SLAMJAC_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
set(costed_sources "")
foreach(source IN LISTS SLAMJAC_TEST_SOURCES)
  get_filename_component(name "${source}" NAME_WE)
  string(REGEX REPLACE "^test_" "" family "${name}")
  file(SIZE "${source}" cost)
  file(GLOB family_headers "${SLAMJAC_KERNEL_INCLUDE_DIR}/slamjac/${family}/*.h")
  foreach(header IN LISTS family_headers)
    file(SIZE "${header}" size)
    math(EXPR cost "${cost} + ${size}")
  endforeach()
  list(APPEND costed_sources "${cost}|${source}")
endforeach()
list(SORT costed_sources COMPARE NATURAL ORDER DESCENDING)
list(TRANSFORM costed_sources REPLACE "^[0-9]+\\|" "" OUTPUT_VARIABLE SLAMJAC_TEST_SOURCES)
foreach(source IN LISTS SLAMJAC_TEST_SOURCES)
  get_filename_component(name "${source}" NAME_WE)
  set(target "slamjac_${name}")
  add_executable(${target} "${source}")
  target_include_directories(${target} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${traits_dir}")
  target_link_libraries(${target} PRIVATE slamjac::kernels GTest::gtest_main)
  slamjac_test_target_options(${target})
  if(SLAMJAC_TEST_PCH AND NOT name STREQUAL "test_call_forms")
    target_precompile_headers(${target} REUSE_FROM slamjac_test_pch)
  endif()
  if(name STREQUAL "test_call_forms")
    # the argument forms add no warning at the generated code's own level (with g++ here;
    # py_tests/test_cpp_call_forms.py compiles the file with clang++)
    target_compile_options(${target} PRIVATE -Wconversion)
  endif()
  # listing the tests takes well under a second; the limit is only a safety net for a
  # slow, loaded machine running the sanitizer build (a slow run must pass, not error)
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 600)
endforeach()

# Bad and boundary inputs in C++: a driver program built from kernels.json (every kernel,
# float and double) evaluates the cases of py_tests/test_hardening_bad_input.py, which
# checks the documented behaviour and agreement with NumPy. In the SLAMJAC_SANITIZE build
# this runs every such case under ASan + UBSan. Its sources are written at build time, one
# translation unit per family (compiled in parallel) plus the table and main; the list of
# file names is read at configure time, and a change of kernels.json re-runs CMake.
set(driver_script "${CMAKE_CURRENT_SOURCE_DIR}/bad_input_driver.py")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             "${SLAMJAC_KERNELS_JSON}" "${driver_script}")
execute_process(
  COMMAND "${Python3_EXECUTABLE}" "${driver_script}" --list "${SLAMJAC_KERNELS_JSON}"
  OUTPUT_VARIABLE driver_files ERROR_VARIABLE driver_error RESULT_VARIABLE driver_result
  OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT driver_result EQUAL 0)
  message(FATAL_ERROR "cpp_tests/bad_input_driver.py --list failed: ${driver_error}")
endif()
set(driver_dir "${CMAKE_CURRENT_BINARY_DIR}/kernel_driver")
string(REPLACE "\n" ";" driver_files "${driver_files}")
list(TRANSFORM driver_files PREPEND "${driver_dir}/" OUTPUT_VARIABLE driver_sources)
add_custom_command(
  OUTPUT ${driver_sources} "${driver_dir}/kernel_driver.h"
  COMMAND Python3::Interpreter "${driver_script}" "${SLAMJAC_KERNELS_JSON}" "${driver_dir}"
  DEPENDS "${driver_script}" "${SLAMJAC_KERNELS_JSON}"
  COMMENT "Writing the kernel driver sources from kernels.json")
add_executable(slamjac_kernel_driver ${driver_sources})
target_include_directories(slamjac_kernel_driver PRIVATE "${driver_dir}")
target_link_libraries(slamjac_kernel_driver PRIVATE slamjac::kernels)
slamjac_test_target_options(slamjac_kernel_driver)
if(SLAMJAC_TEST_PCH)
  # not for its sources (it uses no PCH): to keep its units for the end of the build
  # (above), not started first while the tests wait for their precompiled headers
  add_dependencies(slamjac_kernel_driver slamjac_test_pch)
endif()
add_test(NAME bad_input_cpp
         COMMAND Python3::Interpreter -m pytest -q -p no:cacheprovider
                 py_tests/test_hardening_bad_input.py -k "cpp"
         WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
# COST: ctest -j starts the costliest tests first; without it (a fresh build folder has
# no timings) this one, one process for every kernel and the longest test of both builds
# (22 s, 26 s under ASan, against < 3 s for any other), started last and ran alone at the
# end: the sanitizer ctest took 67 s for 108 s of tests on 2 CPUs.
set_tests_properties(bad_input_cpp PROPERTIES COST 1000
  ENVIRONMENT "SLAMJAC_CPP_DRIVER=$<TARGET_FILE:slamjac_kernel_driver>")

# (That every generated header compiles on its own, twice, warning-free, is checked by
# scripts/check_generated_cpp.py: clang++ for each header alone and g++ and clang++ for
# the umbrella, float and double, at -Wconversion, every kernel instantiated.
# scripts/test.sh runs it after these tests.)
