# sim_backend/sim: one tabletop episode behind reset / step / observation (scene, controller,
# renderer, task monitor).
add_library(spacevla_sim STATIC src/simulator.cpp src/task_input.cpp)
target_include_directories(spacevla_sim PUBLIC include)
target_link_libraries(spacevla_sim PUBLIC spacevla_sim_scene spacevla_sim_control spacevla_sim_render spacevla_sim_task
  spacevla_projection)
