# sim_backend/control: the Cartesian controller (one 7-DoF incremental action per 10 Hz control
# step: target composition, damped-least-squares IK on the tcp site, smooth servo ramps).
add_library(spacevla_sim_control STATIC src/cartesian_controller.cpp)
target_include_directories(spacevla_sim_control PUBLIC include)
target_link_libraries(spacevla_sim_control PUBLIC spacevla_sim_model spacevla_policy_core mujoco::mujoco Eigen3::Eigen)
