# policy/: unit tests of the MuJoCo-free core, integration tests of PolicyService and its backends.
add_executable(policy_core_tests action_test.cpp action_tokenizer_test.cpp)
target_link_libraries(policy_core_tests PRIVATE spacevla_policy_core GTest::gtest_main)
gtest_discover_tests(policy_core_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60 LABELS unit)
