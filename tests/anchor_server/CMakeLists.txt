# Integration tests of the anchor server: a real gRPC server on loopback, a real SQLite file, and the
# real anchor_server binary as a child process.

# grpc.health.v1 stubs (Debian's gRPC ships no generated C++ for health.proto).
set(health_out "${CMAKE_CURRENT_BINARY_DIR}/gen")
file(MAKE_DIRECTORY "${health_out}")
add_custom_command(
  OUTPUT "${health_out}/health.pb.cc" "${health_out}/health.pb.h"
         "${health_out}/health.grpc.pb.cc" "${health_out}/health.grpc.pb.h"
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${health_out}
    --grpc_out=${health_out}
    --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
    health.proto
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/health.proto" protobuf::protoc gRPC::grpc_cpp_plugin
  WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
  COMMENT "protoc tests/anchor_server/health.proto")
add_library(spacevla_test_health_proto STATIC "${health_out}/health.pb.cc" "${health_out}/health.grpc.pb.cc")
target_include_directories(spacevla_test_health_proto PUBLIC "${health_out}")
target_link_libraries(spacevla_test_health_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_compile_options(spacevla_test_health_proto PRIVATE -w)

add_executable(anchor_server_tests
  scene_anchor_test.cpp
  render_test.cpp
  server_test.cpp
  watch_test.cpp
  limits_test.cpp)
target_link_libraries(anchor_server_tests PRIVATE
  spacevla_anchor_core spacevla_test_health_proto opencv_imgcodecs opencv_imgproc GTest::gtest_main gRPC::grpc++)
target_compile_definitions(anchor_server_tests PRIVATE
  SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}"
  ANCHOR_SERVER_BIN="$<TARGET_FILE:anchor_server>")
add_dependencies(anchor_server_tests anchor_server)
gtest_discover_tests(anchor_server_tests TEST_PREFIX "anchor_server." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 60)
