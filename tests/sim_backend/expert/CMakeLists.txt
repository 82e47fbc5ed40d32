# Scripted expert: clamps, determinism, and the closed-loop full-task success rate over randomized
# episodes (SPACEVLA_EXPERT_EPISODES overrides the episode count).
add_executable(sim_expert_tests expert_test.cpp)
target_link_libraries(sim_expert_tests PRIVATE spacevla_sim_rollout GTest::gtest_main)
target_compile_definitions(sim_expert_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_expert_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS slow)
