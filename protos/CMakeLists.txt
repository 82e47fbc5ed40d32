# The wire contract, package spacevla.v1: C++ messages and gRPC stubs, plus Python stubs for the
# example client (generated into the build tree, never committed).
set(SPACEVLA_PROTO_FILES
  spacevla/v1/common.proto
  spacevla/v1/anchor.proto
  spacevla/v1/sim.proto
  spacevla/v1/policy.proto)

set(proto_out "${CMAKE_CURRENT_BINARY_DIR}/gen")
set(py_out "${CMAKE_BINARY_DIR}/python")
file(MAKE_DIRECTORY "${proto_out}" "${py_out}")
set(grpc_cpp_plugin $<TARGET_FILE:gRPC::grpc_cpp_plugin>)
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)

set(gen_srcs)
set(py_gen)
foreach(rel ${SPACEVLA_PROTO_FILES})
  get_filename_component(dir "${rel}" DIRECTORY)
  get_filename_component(stem "${rel}" NAME_WE)
  set(base "${proto_out}/${dir}/${stem}")
  add_custom_command(
    OUTPUT "${base}.pb.cc" "${base}.pb.h" "${base}.grpc.pb.cc" "${base}.grpc.pb.h"
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${proto_out}
      --grpc_out=${proto_out}
      --plugin=protoc-gen-grpc=${grpc_cpp_plugin}
      ${rel}
    DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${rel}" protobuf::protoc gRPC::grpc_cpp_plugin
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
    COMMENT "protoc ${rel}")
  list(APPEND gen_srcs "${base}.pb.cc" "${base}.grpc.pb.cc")
  set(pybase "${py_out}/${dir}/${stem}")
  add_custom_command(
    OUTPUT "${pybase}_pb2.py" "${pybase}_pb2_grpc.py"
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --python_out=${py_out}
      --grpc_python_out=${py_out}
      --plugin=protoc-gen-grpc_python=${GRPC_PYTHON_PLUGIN}
      ${rel}
    DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${rel}" protobuf::protoc
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
    COMMENT "protoc (python) ${rel}")
  list(APPEND py_gen "${pybase}_pb2.py" "${pybase}_pb2_grpc.py")
endforeach()

add_library(spacevla_protos STATIC ${gen_srcs})
target_include_directories(spacevla_protos PUBLIC "${proto_out}")
target_link_libraries(spacevla_protos PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Generated code is not ours to lint.
target_compile_options(spacevla_protos PRIVATE -w)

# Python packages need __init__.py files for `import spacevla.v1.anchor_pb2`.
file(WRITE "${py_out}/spacevla/__init__.py" "")
file(WRITE "${py_out}/spacevla/v1/__init__.py" "")
add_custom_target(spacevla_python_stubs ALL DEPENDS ${py_gen})

# Proto <-> projection conversions with validation (the one place proto quaternions are read).
add_library(spacevla_wire STATIC convert/src/convert.cpp)
target_include_directories(spacevla_wire PUBLIC convert/include)
target_link_libraries(spacevla_wire PUBLIC spacevla_protos spacevla_projection)

# Header-only: gRPC status code names for messages (no projection dependency).
add_library(spacevla_wire_status INTERFACE)
target_include_directories(spacevla_wire_status INTERFACE status/include)
target_link_libraries(spacevla_wire_status INTERFACE gRPC::grpc++)
