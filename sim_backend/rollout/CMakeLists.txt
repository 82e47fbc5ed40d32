# sim_backend/rollout: one expert episode in the Simulator, step by step, with the checks every
# runner shares (the expert's test, collect, the demo).
add_library(spacevla_sim_rollout STATIC src/expert_rollout.cpp src/label_motion.cpp)
target_include_directories(spacevla_sim_rollout PUBLIC include)
target_link_libraries(spacevla_sim_rollout PUBLIC spacevla_sim spacevla_sim_expert)
