# Worked Ceres solvers (Debian: libceres-dev): bundle adjustment with the generated
# reprojection kernel, a pose graph with the generated relative pose kernel (each solved
# with the analytic (generated) Jacobians and with numeric differentiation), and a VIO
# window with the generated IMU and VIO projection kernels. Each checks its result and
# exits non-zero on failure; ctest runs them.
find_package(Ceres 2.1 REQUIRED)   # ceres::Manifold appeared in 2.1

foreach(example bundle_adjustment pose_graph vio_window)
  set(target "slamjac_example_ceres_${example}")
  add_executable(${target} "${example}.cpp")
  target_link_libraries(${target} PRIVATE slamjac::kernels Ceres::ceres)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Werror
                         $<$<CONFIG:Release>:-O1>)   # -O1: the two Ceres TUs compile much faster
  set_target_properties(${target} PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  add_test(NAME ${target} COMMAND ${target})
endforeach()

# The Python examples solve the very same problems: check that by the initial costs.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME slamjac_example_problems_match
         COMMAND "${CMAKE_COMMAND}" "-DPYTHON=${Python3_EXECUTABLE}"
                 "-DPROBLEMS_PY=${PROJECT_SOURCE_DIR}/examples/python/problems.py"
                 "-DCERES_EXAMPLES=$<TARGET_FILE:slamjac_example_ceres_bundle_adjustment>;$<TARGET_FILE:slamjac_example_ceres_pose_graph>"
                 -P "${PROJECT_SOURCE_DIR}/cmake/test_same_problems.cmake")
