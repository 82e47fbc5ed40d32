# Cartesian controller: world-frame translation/rotation steps, clamping, validation, gripper,
# determinism.
add_executable(sim_control_tests cartesian_controller_test.cpp)
target_link_libraries(sim_control_tests PRIVATE spacevla_sim_control GTest::gtest_main)
target_compile_definitions(sim_control_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_control_tests PROPERTIES LABELS unit)
