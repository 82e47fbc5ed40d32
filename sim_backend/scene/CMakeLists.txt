# sim_backend/scene: the tabletop scene of one episode (UR3 + table + one object, floor, lights,
# camera "front") as MJCF text, compiled through a MuJoCo VFS whose virtual file lives in
# assets/scenes/ so the robot include and the meshes resolve (see tabletop.hpp).
add_library(spacevla_sim_scene STATIC src/tabletop.cpp)
target_include_directories(spacevla_sim_scene PUBLIC include)
target_link_libraries(spacevla_sim_scene PUBLIC spacevla_sim_model spacevla_projection mujoco::mujoco Eigen3::Eigen)
target_compile_definitions(spacevla_sim_scene PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
