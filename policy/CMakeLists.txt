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
