# Scripted expert: the grasp per affordance. The closed-loop tests (success rate, clamps, labels) run
# through the episode runner: tests/loop.
add_executable(sim_expert_tests expert_test.cpp)
target_link_libraries(sim_expert_tests PRIVATE spacevla_sim_expert GTest::gtest_main)
target_compile_definitions(sim_expert_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_expert_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration)
