# sim_backend/model: the UR3 + gripper MJCF (assets/robots/) loaded with MuJoCo 2.2, its joint/site
# indices, and the UR3 DH forward kinematics it is tested against.
add_library(spacevla_sim_model STATIC src/ur3_model.cpp)
target_include_directories(spacevla_sim_model PUBLIC include)
target_link_libraries(spacevla_sim_model PUBLIC mujoco::mujoco Eigen3::Eigen)
target_compile_definitions(spacevla_sim_model PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
