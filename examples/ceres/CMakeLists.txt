# Worked Ceres solvers (Debian: libceres-dev): bundle adjustment with the generated
# reprojection kernel, a pose graph with the generated relative pose kernel. Each
# executable solves its problem with the analytic (generated) Jacobians and with numeric
# differentiation, checks both and exits non-zero on failure; ctest runs them.
find_package(Ceres 2.1 REQUIRED)   # ceres::Manifold appeared in 2.1

foreach(example bundle_adjustment pose_graph)
  set(target "slamjac_example_ceres_${example}")
  add_executable(${target} "${example}.cpp")
  target_link_libraries(${target} PRIVATE slamjac::kernels Ceres::ceres)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Werror
                         $<$<CONFIG:Release>:-O1>)   # -O1: the two Ceres TUs compile much faster
  set_target_properties(${target} PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  add_test(NAME ${target} COMMAND ${target})
endforeach()
