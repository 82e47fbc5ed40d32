# UR3 model: loads, flange site == DH FK, position servos reach targets, gripper ctrl -> pad gap,
# load errors name the file.
add_executable(sim_model_tests ur3_model_test.cpp)
target_link_libraries(sim_model_tests PRIVATE spacevla_sim_model GTest::gtest_main)
target_compile_definitions(sim_model_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_model_tests PROPERTIES LABELS unit)
