# End-to-end test of the example Python client (examples/python/anchor_client.py) against the real
# anchor_server binary. Needs Debian's /usr/bin/python3 with python3-grpcio and python3-protobuf
# (a pyenv or venv python3 on PATH usually lacks grpc, so only /usr/bin is searched).
find_program(SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT SYSTEM_PYTHON3)
  message(WARNING "tests/python: /usr/bin/python3 not found; python_example_client is not registered")
  return()
endif()

add_test(NAME python_example_client
  COMMAND "${SYSTEM_PYTHON3}" "${CMAKE_CURRENT_SOURCE_DIR}/run_client_test.py"
    --server-bin $<TARGET_FILE:anchor_server>
    --client "${PROJECT_SOURCE_DIR}/examples/python/anchor_client.py"
    --assets "${SPACEVLA_ASSETS_DIR}")
set_tests_properties(python_example_client PROPERTIES
  ENVIRONMENT "SPACEVLA_PY_STUBS=${CMAKE_BINARY_DIR}/python"
  TIMEOUT 120
  LABELS "python;integration")

# End-to-end test of examples/python/sim_client.py against the real sim_server binary: one whole
# episode driven from Python over gRPC (see tests/python/run_sim_client_test.py for what it checks).
add_test(NAME python_sim_client
  COMMAND "${SYSTEM_PYTHON3}" "${CMAKE_CURRENT_SOURCE_DIR}/run_sim_client_test.py"
    --server-bin $<TARGET_FILE:sim_server>
    --client "${PROJECT_SOURCE_DIR}/examples/python/sim_client.py"
    --assets "${SPACEVLA_ASSETS_DIR}")
set_tests_properties(python_sim_client PROPERTIES
  ENVIRONMENT "SPACEVLA_PY_STUBS=${CMAKE_BINARY_DIR}/python"
  TIMEOUT 180
  LABELS "python;integration")
