# ctest test slamjac_example_problems_match (cmake -P): the Ceres examples and the Python
# examples build the same problems by the same formulas (examples/ceres/problems.h,
# examples/python/problems.py); prove it by their initial costs, which must agree to 1e-12.
#   -DPYTHON=<python3> -DPROBLEMS_PY=<examples/python/problems.py> -DCERES_EXAMPLES=<exe;exe>
cmake_minimum_required(VERSION 3.18)
execute_process(COMMAND "${PYTHON}" "${PROBLEMS_PY}" RESULT_VARIABLE rc OUTPUT_VARIABLE python_out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${PROBLEMS_PY} failed: ${err}")
endif()
foreach(exe IN LISTS CERES_EXAMPLES)
  execute_process(COMMAND "${exe}" OUTPUT_VARIABLE ceres_out RESULT_VARIABLE rc)
  string(REGEX MATCH "^([a-z ]+), initial cost ([0-9.e+-]+)" line "${ceres_out}")
  if(NOT line)
    message(FATAL_ERROR "${exe} printed no initial cost (exit ${rc}):\n${ceres_out}")
  endif()
  set(name "${CMAKE_MATCH_1}")
  set(ceres_cost "${CMAKE_MATCH_2}")
  string(REGEX MATCH "${name}, initial cost ([0-9.e+-]+)" python_line "${python_out}")
  if(NOT python_line)
    message(FATAL_ERROR "${PROBLEMS_PY} printed no initial cost for ${name}:\n${python_out}")
  endif()
  set(python_cost "${CMAKE_MATCH_1}")
  # CMake has no floating point: compare in Python.
  execute_process(COMMAND "${PYTHON}" -c
    "import sys; a, b = map(float, sys.argv[1:]); sys.exit(0 if abs(a - b) <= 1e-12 * abs(b) else 1)"
    "${ceres_cost}" "${python_cost}" RESULT_VARIABLE differ)
  if(NOT differ EQUAL 0)
    message(FATAL_ERROR "${name}: Ceres initial cost ${ceres_cost}, Python ${python_cost}: not the same problem")
  endif()
  message(STATUS "${name}: initial cost ${ceres_cost} (Ceres) = ${python_cost} (Python)")
endforeach()
