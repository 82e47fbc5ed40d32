# sim_backend/task: task events and the paper's success rules, as logic over per-step observations.
add_library(spacevla_sim_task STATIC src/task_monitor.cpp)
target_include_directories(spacevla_sim_task PUBLIC include)
target_link_libraries(spacevla_sim_task PUBLIC Eigen3::Eigen)
