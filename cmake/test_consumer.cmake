# ctest test slamjac_consumer_project (cmake -P): proves both ways of using the
# slamjac::kernels target. Run with
#   -DSLAMJAC_BINARY_DIR=<this build> -DSLAMJAC_SOURCE_DIR=<source> -DWORK_DIR=<scratch>
# 1. cmake --install this build into a fresh prefix under WORK_DIR; configure, build and
#    run examples/consumer with find_package(slamjac CONFIG REQUIRED) on that prefix, and
#    check the package really came from the prefix (not the source tree);
# 2. configure, build and run the same consumer with add_subdirectory(<source>).
cmake_minimum_required(VERSION 3.18)
foreach(var SLAMJAC_BINARY_DIR SLAMJAC_SOURCE_DIR WORK_DIR)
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

set(consumer "${SLAMJAC_SOURCE_DIR}/examples/consumer")
set(prefix "${WORK_DIR}/prefix")
file(REMOVE_RECURSE "${WORK_DIR}")

# 1. Installed package.
run("install into ${prefix}" "${CMAKE_COMMAND}" --install "${SLAMJAC_BINARY_DIR}" --prefix "${prefix}")
if(NOT EXISTS "${prefix}/include/slamjac/slamjac.h" OR
   NOT EXISTS "${prefix}/share/cmake/slamjac/slamjacConfig.cmake")
  message(FATAL_ERROR "the install lacks include/slamjac/slamjac.h or share/cmake/slamjac/slamjacConfig.cmake")
endif()
run("configure consumer (find_package)" "${CMAKE_COMMAND}" -S "${consumer}" -B "${WORK_DIR}/find"
    "-DCMAKE_PREFIX_PATH=${prefix}" -DCMAKE_BUILD_TYPE=Release)
file(STRINGS "${WORK_DIR}/find/CMakeCache.txt" found_dir REGEX "^slamjac_DIR:")
if(NOT found_dir STREQUAL "slamjac_DIR:PATH=${prefix}/share/cmake/slamjac")
  message(FATAL_ERROR "find_package found slamjac elsewhere: ${found_dir}")
endif()
run("build consumer (find_package)" "${CMAKE_COMMAND}" --build "${WORK_DIR}/find")
run("run consumer (find_package)" "${WORK_DIR}/find/consumer")
message("${last_output}")

# 2. add_subdirectory of the source tree.
run("configure consumer (add_subdirectory)" "${CMAKE_COMMAND}" -S "${consumer}" -B "${WORK_DIR}/subdir"
    "-DSLAMJAC_SOURCE_DIR=${SLAMJAC_SOURCE_DIR}" -DCMAKE_BUILD_TYPE=Release)
run("build consumer (add_subdirectory)" "${CMAKE_COMMAND}" --build "${WORK_DIR}/subdir")
run("run consumer (add_subdirectory)" "${WORK_DIR}/subdir/consumer")
message("${last_output}")
