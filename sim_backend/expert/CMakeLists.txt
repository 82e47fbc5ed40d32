# sim_backend/expert: the privileged scripted expert (a phase state machine over the true object and
# tcp poses) that emits the 7-DoF incremental actions of the Cartesian controller.
add_library(spacevla_sim_expert STATIC src/expert.cpp)
target_include_directories(spacevla_sim_expert PUBLIC include)
target_link_libraries(spacevla_sim_expert PUBLIC spacevla_sim_scene spacevla_sim_control spacevla_sim_task
                                                 mujoco::mujoco Eigen3::Eigen)
