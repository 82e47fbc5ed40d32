# tinyvla: SpaceVLA's own small VLA (libtorch, CPU): the network, its features, checkpoints, the
# dataset loader and trainer, and the Policy backend. MuJoCo-free like the rest of policy/.
add_library(spacevla_tinyvla STATIC
  src/model.cpp
  src/features.cpp
  src/instruction_vocab.cpp
  src/tensors.cpp
  src/checkpoint.cpp
  src/dataset.cpp
  src/trainer.cpp
  src/training_memory.cpp
  src/tinyvla_policy.cpp
  src/backend.cpp)
target_include_directories(spacevla_tinyvla PUBLIC include)
target_link_libraries(spacevla_tinyvla
  PUBLIC spacevla_policy_core spacevla_policy spacevla_projection ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json opencv_core
  PRIVATE opencv_imgproc opencv_imgcodecs Threads::Threads)
