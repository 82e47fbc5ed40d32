# policy/: unit tests of the MuJoCo-free core, integration tests of PolicyService and its backends.
add_executable(policy_core_tests action_test.cpp action_tokenizer_test.cpp)
target_link_libraries(policy_core_tests PRIVATE spacevla_policy_core GTest::gtest_main)
gtest_discover_tests(policy_core_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60 LABELS unit)

# Integration: the REST backend against a Python stand-in for OpenVLA's deploy.py (standard library
# only; Debian's /usr/bin/python3).
find_program(POLICY_TEST_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
add_executable(policy_rest_tests openvla_rest_test.cpp)
target_link_libraries(policy_rest_tests PRIVATE spacevla_policy nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(policy_rest_tests PRIVATE
  SYSTEM_PYTHON3="${POLICY_TEST_PYTHON3}"
  FAKE_OPENVLA_SERVER="${CMAKE_CURRENT_SOURCE_DIR}/fake_openvla_server.py")
gtest_discover_tests(policy_rest_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60 LABELS integration)

# Integration: PolicyService on loopback (grpc.health.v1 stubs from tests/anchor_server).
add_executable(policy_service_tests policy_service_test.cpp)
target_link_libraries(policy_service_tests PRIVATE spacevla_policy spacevla_projection spacevla_test_health_proto GTest::gtest_main)
gtest_discover_tests(policy_service_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60 LABELS integration)

# CI check: nothing policy/ builds links MuJoCo (no libmujoco among the shared libraries, no mj_ symbol).
add_test(NAME policy.links_no_mujoco
  COMMAND ${CMAKE_COMMAND}
    "-DBINARIES=$<TARGET_FILE:policy_server>;$<TARGET_FILE:policy_core_tests>;$<TARGET_FILE:policy_rest_tests>;$<TARGET_FILE:policy_service_tests>;$<TARGET_FILE:policy_python_example_tests>;$<TARGET_FILE:policy_tinyvla_tests>"
    -P "${CMAKE_CURRENT_SOURCE_DIR}/check_no_mujoco.cmake")
set_tests_properties(policy.links_no_mujoco PROPERTIES LABELS unit TIMEOUT 60)

# Integration: the example Python policy server (examples/python/policy_server.py), live.
add_executable(policy_python_example_tests python_policy_example_test.cpp)
target_link_libraries(policy_python_example_tests PRIVATE spacevla_policy spacevla_test_health_proto GTest::gtest_main)
target_compile_definitions(policy_python_example_tests PRIVATE
  SYSTEM_PYTHON3="${POLICY_TEST_PYTHON3}"
  PYTHON_POLICY_EXAMPLE="${PROJECT_SOURCE_DIR}/examples/python/policy_server.py"
  PY_STUBS="${CMAKE_BINARY_DIR}/python"
  POLICY_SERVER_BIN="$<TARGET_FILE:policy_server>")
add_dependencies(policy_python_example_tests policy_server spacevla_python_stubs)
gtest_discover_tests(policy_python_example_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60 LABELS "integration;python")

# tinyvla (libtorch, MuJoCo-free): bins, vocabulary, checkpoints, the policy backend.
add_executable(policy_tinyvla_tests tinyvla_test.cpp tinyvla_fovea_test.cpp tinyvla_mark_window_test.cpp)
target_link_libraries(policy_tinyvla_tests PRIVATE spacevla_tinyvla GTest::gtest_main)
gtest_discover_tests(policy_tinyvla_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS unit)
# The trainer's heap setting is process-wide: its test runs in its own executable.
add_executable(policy_training_memory_tests training_memory_test.cpp)
target_link_libraries(policy_training_memory_tests PRIVATE spacevla_tinyvla GTest::gtest_main)
gtest_discover_tests(policy_training_memory_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60 LABELS unit)

# policy_server --backend tinyvla: a missing or bad checkpoint is named before it listens.
add_test(NAME policy.server_tinyvla_needs_a_checkpoint COMMAND policy_server --backend tinyvla --listen 127.0.0.1:0)
set_tests_properties(policy.server_tinyvla_needs_a_checkpoint PROPERTIES LABELS unit
  PASS_REGULAR_EXPRESSION "--checkpoint: required by the tinyvla backend")
add_test(NAME policy.server_tinyvla_names_a_bad_checkpoint
  COMMAND policy_server --backend tinyvla --checkpoint ${CMAKE_CURRENT_BINARY_DIR}/no_such_checkpoint --listen 127.0.0.1:0)
set_tests_properties(policy.server_tinyvla_names_a_bad_checkpoint PROPERTIES LABELS unit
  PASS_REGULAR_EXPRESSION "no_such_checkpoint/tinyvla.json: cannot be read")

# Integration: policy_server --backend tinyvla live on loopback against the checkpoint in-process.
add_executable(policy_tinyvla_served_tests tinyvla_served_test.cpp)
target_link_libraries(policy_tinyvla_served_tests PRIVATE spacevla_tinyvla spacevla_policy GTest::gtest_main)
target_compile_definitions(policy_tinyvla_served_tests PRIVATE POLICY_SERVER_BIN="$<TARGET_FILE:policy_server>")
add_dependencies(policy_tinyvla_served_tests policy_server)
gtest_discover_tests(policy_tinyvla_served_tests TEST_PREFIX "policy." DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS integration)
