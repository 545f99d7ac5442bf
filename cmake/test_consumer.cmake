# ctest test slamjac_consumer_project (cmake -P): the three ways docs/vendoring.md gives
# to use the kernels from CMake, each on a machine where GoogleTest and Ceres cannot be
# found (every configure below passes CMAKE_DISABLE_FIND_PACKAGE_GTest/Ceres=ON, so any
# find_package(GTest|Ceres REQUIRED) on the way is a configure error). Run with
#   -DSLAMJAC_SOURCE_DIR=<source> -DSLAMJAC_KERNEL_INCLUDE_DIR=<headers under test>
#   -DWORK_DIR=<scratch>
# 1. configure a fresh build of the source with no option (the docs' `cmake -S slamjac
#    -B build-slamjac`), `cmake --install` it into a prefix under WORK_DIR; configure,
#    build and run examples/consumer with find_package(slamjac CONFIG REQUIRED) on that
#    prefix, and check the package really came from the prefix (not the source tree);
# 2. configure, build and run the same consumer with add_subdirectory(<source>);
# 3. copy one header into an empty folder and build a main that includes it, with only
#    Eigen (a project of its own: find_package(Eigen3), nothing of slamjac's CMake).
cmake_minimum_required(VERSION 3.18)
foreach(var SLAMJAC_SOURCE_DIR SLAMJAC_KERNEL_INCLUDE_DIR WORK_DIR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "test_consumer.cmake: pass -D${var}=…")
  endif()
endforeach()

function(run step)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${step} failed (${rc}):\n${out}\n${err}")
  endif()
  message(STATUS "${step}: ok")
  set(last_output "${out}" PARENT_SCOPE)
endfunction()

# Neither is needed to use the kernels; with these, a configure that asks for one fails.
set(no_test_deps -DCMAKE_DISABLE_FIND_PACKAGE_GTest=ON -DCMAKE_DISABLE_FIND_PACKAGE_Ceres=ON)
set(consumer "${SLAMJAC_SOURCE_DIR}/examples/consumer")
set(prefix "${WORK_DIR}/prefix")
file(REMOVE_RECURSE "${WORK_DIR}")

# 1. Installed package, from a build configured without options.
run("configure slamjac (no options, no GTest/Ceres)" "${CMAKE_COMMAND}" -S "${SLAMJAC_SOURCE_DIR}"
    -B "${WORK_DIR}/slamjac-build" ${no_test_deps}
    "-DSLAMJAC_KERNEL_INCLUDE_DIR=${SLAMJAC_KERNEL_INCLUDE_DIR}")
file(STRINGS "${WORK_DIR}/slamjac-build/CMakeCache.txt" tests_option REGEX "^SLAMJAC_BUILD_TESTS:")
if(NOT tests_option STREQUAL "SLAMJAC_BUILD_TESTS:BOOL=OFF")
  message(FATAL_ERROR "a configure without options turned the tests on: ${tests_option}")
endif()
run("install into ${prefix}" "${CMAKE_COMMAND}" --install "${WORK_DIR}/slamjac-build" --prefix "${prefix}")
if(NOT EXISTS "${prefix}/include/slamjac/slamjac.h" OR
   NOT EXISTS "${prefix}/share/cmake/slamjac/slamjacConfig.cmake")
  message(FATAL_ERROR "the install lacks include/slamjac/slamjac.h or share/cmake/slamjac/slamjacConfig.cmake")
endif()
run("configure consumer (find_package)" "${CMAKE_COMMAND}" -S "${consumer}" -B "${WORK_DIR}/find"
    "-DCMAKE_PREFIX_PATH=${prefix}" -DCMAKE_BUILD_TYPE=Release ${no_test_deps})
file(STRINGS "${WORK_DIR}/find/CMakeCache.txt" found_dir REGEX "^slamjac_DIR:")
if(NOT found_dir STREQUAL "slamjac_DIR:PATH=${prefix}/share/cmake/slamjac")
  message(FATAL_ERROR "find_package found slamjac elsewhere: ${found_dir}")
endif()
run("build consumer (find_package)" "${CMAKE_COMMAND}" --build "${WORK_DIR}/find")
run("run consumer (find_package)" "${WORK_DIR}/find/consumer")
message("${last_output}")

# 2. add_subdirectory of the source tree.
run("configure consumer (add_subdirectory)" "${CMAKE_COMMAND}" -S "${consumer}" -B "${WORK_DIR}/subdir"
    "-DSLAMJAC_SOURCE_DIR=${SLAMJAC_SOURCE_DIR}" -DCMAKE_BUILD_TYPE=Release ${no_test_deps}
    "-DSLAMJAC_KERNEL_INCLUDE_DIR=${SLAMJAC_KERNEL_INCLUDE_DIR}")
run("build consumer (add_subdirectory)" "${CMAKE_COMMAND}" --build "${WORK_DIR}/subdir")
run("run consumer (add_subdirectory)" "${WORK_DIR}/subdir/consumer")
message("${last_output}")

# 3. One copied header, Eigen only. e = p − π(X') = (2, −1) at the inputs of
# examples/consumer/main.cpp (worked out there by hand).
set(copy "${WORK_DIR}/copy")
file(COPY "${SLAMJAC_KERNEL_INCLUDE_DIR}/slamjac/reprojection/reprojection_error_se3_left.h"
     DESTINATION "${copy}/third_party")
file(WRITE "${copy}/CMakeLists.txt" [=[
cmake_minimum_required(VERSION 3.18)
project(slamjac_copied_header LANGUAGES CXX)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_executable(copied main.cpp)
target_include_directories(copied PRIVATE third_party)
target_link_libraries(copied PRIVATE Eigen3::Eigen)
target_compile_features(copied PRIVATE cxx_std_17)
target_compile_options(copied PRIVATE -Wall -Wextra -Wpedantic -Werror)
]=])
file(WRITE "${copy}/main.cpp" [=[
#include "reprojection_error_se3_left.h"

#include <cmath>
#include <cstdio>

int main() {
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d t(0.1, -0.2, 1.0), X(0.3, 0.4, 3.0);
  const Eigen::Vector2d p(372.0, 259.0);
  const Eigen::Vector4d K(500.0, 400.0, 320.0, 240.0);
  Eigen::Matrix<double, 2, 6> J_pose;
  const Eigen::Vector2d e = slamjac::ReprojectionErrorSe3Left(R, t, X, p, K, &J_pose);
  std::printf("copied header: e = (%.9f, %.9f)\n", e(0), e(1));
  return std::abs(e(0) - 2.0) < 1e-9 && std::abs(e(1) + 1.0) < 1e-9 ? 0 : 1;
}
]=])
run("configure copied header" "${CMAKE_COMMAND}" -S "${copy}" -B "${copy}/build"
    -DCMAKE_BUILD_TYPE=Release ${no_test_deps})
run("build copied header" "${CMAKE_COMMAND}" --build "${copy}/build")
run("run copied header" "${copy}/build/copied")
message("${last_output}")
