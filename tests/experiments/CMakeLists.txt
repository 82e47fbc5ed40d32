add_executable(experiments_tests demo_test.cpp)
target_link_libraries(experiments_tests PRIVATE spacevla_experiments GTest::gtest_main nlohmann_json::nlohmann_json
  opencv_imgcodecs opencv_videoio)
target_compile_definitions(experiments_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(experiments_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration)

# collect: real expert episodes into the paper's dataset layout (anchor server on loopback).
add_executable(collect_tests collect_test.cpp)
target_link_libraries(collect_tests PRIVATE spacevla_experiments GTest::gtest_main nlohmann_json::nlohmann_json
  opencv_imgcodecs opencv_videoio)
target_compile_definitions(collect_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(collect_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS slow)

# The command line as a user types it.
add_test(NAME spacevla_cli_help COMMAND spacevla --help)
add_test(NAME spacevla_cli_demo_help COMMAND spacevla demo --help)
set_tests_properties(spacevla_cli_demo_help PROPERTIES PASS_REGULAR_EXPRESSION "demo.avi.*--max-steps")
add_test(NAME spacevla_cli_demo_small COMMAND spacevla demo --size 96 72 --quiet
  --out ${CMAKE_CURRENT_BINARY_DIR}/cli_demo)
add_test(NAME spacevla_cli_rejects_bad_mode COMMAND spacevla demo --mode sparkles)
set_tests_properties(spacevla_cli_rejects_bad_mode PROPERTIES WILL_FAIL TRUE)
add_test(NAME spacevla_anchors_cli_dead_server
  COMMAND spacevla anchors --server 127.0.0.1:1 list --scene nope)
set_tests_properties(spacevla_anchors_cli_dead_server PROPERTIES
  PASS_REGULAR_EXPRESSION "ListAnchors failed: (UNAVAILABLE|DEADLINE_EXCEEDED)")
set_tests_properties(spacevla_cli_help spacevla_cli_demo_help spacevla_cli_rejects_bad_mode
  PROPERTIES LABELS unit)
set_tests_properties(spacevla_cli_demo_small spacevla_anchors_cli_dead_server PROPERTIES LABELS integration)

# train: tinyvla on a tiny real dataset (collect, 4 episodes at 64x64), DAgger, closed loop, bad data.
add_executable(train_tests train_test.cpp)
target_link_libraries(train_tests PRIVATE spacevla_experiments GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_definitions(train_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}"
                           SPACEVLA_UNION_SCRIPT="${PROJECT_SOURCE_DIR}/bench/union_datasets.py")
gtest_discover_tests(train_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS integration)

# The shipped tinyvla weights (assets/policies): load, offline error, closed-loop guard.
add_executable(shipped_policy_tests shipped_policy_test.cpp)
target_link_libraries(shipped_policy_tests PRIVATE spacevla_experiments GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_definitions(shipped_policy_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(shipped_policy_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS integration)

# scripts/train_policy.sh (collect x2, union, train from scratch and once more, rollout) on tiny counts, as a user runs it.
add_executable(train_policy_script_tests train_policy_script_test.cpp)
target_link_libraries(train_policy_script_tests PRIVATE GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_definitions(train_policy_script_tests PRIVATE SPACEVLA_BUILD_DIR="${CMAKE_BINARY_DIR}"
                           SPACEVLA_TRAIN_POLICY_SCRIPT="${PROJECT_SOURCE_DIR}/scripts/train_policy.sh")
add_dependencies(train_policy_script_tests spacevla)
gtest_discover_tests(train_policy_script_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS slow)
