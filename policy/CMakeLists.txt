# policy/: the shared action and policy-input types, OpenVLA's action tokenizer, the Policy interface
# and its backends, PolicyService and the policy_server binary. Nothing here links MuJoCo (the ctest
# policy.links_no_mujoco checks the built binaries).

# MuJoCo-free, gRPC-free core: the 7-DoF action, the policy input, the Policy interface, dataset
# statistics and OpenVLA's normaliser/tokenizer.
add_library(spacevla_policy_core STATIC
  src/action.cpp
  src/policy.cpp
  src/dataset_statistics.cpp
  src/action_tokenizer.cpp)
target_include_directories(spacevla_policy_core PUBLIC include)
target_link_libraries(spacevla_policy_core
  PUBLIC Eigen3::Eigen opencv_core
  PRIVATE nlohmann_json::nlohmann_json)

# Backends and the gRPC face: PolicyService, the remote (grpc) and OpenVLA REST clients, the registry.
find_package(CURL REQUIRED)
find_package(OpenSSL REQUIRED)
add_library(spacevla_policy STATIC
  src/policy_wire.cpp
  src/json_numpy.cpp
  src/hold_policy.cpp
  src/remote_policy.cpp
  src/openvla_rest_policy.cpp
  src/backends.cpp
  src/policy_service.cpp)
target_include_directories(spacevla_policy PUBLIC include)
target_link_libraries(spacevla_policy
  PUBLIC spacevla_policy_core spacevla_protos gRPC::grpc++ nlohmann_json::nlohmann_json
  PRIVATE spacevla_wire spacevla_projection CURL::libcurl OpenSSL::Crypto opencv_imgproc)

add_subdirectory(tinyvla)

add_executable(policy_server src/policy_server_main.cpp)
target_link_libraries(policy_server PRIVATE spacevla_policy spacevla_tinyvla spacevla_wire CLI11::CLI11 Threads::Threads)
