# Scripted expert: the grasp per affordance. The closed-loop tests (success rate, clamps, labels) run
# through the episode runner: tests/loop.
add_executable(sim_expert_tests expert_test.cpp)
target_link_libraries(sim_expert_tests PRIVATE spacevla_sim_expert GTest::gtest_main)
target_compile_definitions(sim_expert_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_expert_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration)

# The expert acting from any state (plan_from_measured: DART noise, hand-over, DAgger relabelling,
# drop recovery): a few seeds in the default run, the ~30-seed figures under the label slow.
add_executable(sim_expert_replan_tests expert_replan_test.cpp)
target_link_libraries(sim_expert_replan_tests PRIVATE spacevla_sim_expert spacevla_sim GTest::gtest_main)
target_compile_definitions(sim_expert_replan_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_expert_replan_tests TEST_FILTER "ExpertReplan.*" DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 300 LABELS integration)
gtest_discover_tests(sim_expert_replan_tests TEST_FILTER "ExpertReplanSlow.*" DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 900 LABELS slow)
