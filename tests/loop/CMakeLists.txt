# loop/: the episode runner on the real Simulator and the real anchor engine (in process; gRPC on
# loopback for the remote policy and the dead anchor server). Fast: seconds.
add_executable(loop_tests episode_runner_test.cpp)
target_link_libraries(loop_tests PRIVATE spacevla_loop GTest::gtest_main)
target_compile_definitions(loop_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(loop_tests TEST_PREFIX "loop." DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS integration)

# The scripted expert's closed loop through the runner: clamps, determinism, the full-task success rate
# over randomized episodes (SPACEVLA_EXPERT_EPISODES overrides the episode count), labels == motion.
add_executable(loop_expert_tests expert_episode_test.cpp)
target_link_libraries(loop_expert_tests PRIVATE spacevla_loop GTest::gtest_main)
target_compile_definitions(loop_expert_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(loop_expert_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS slow)
