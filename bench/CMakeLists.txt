# Benchmarks: each prints JSON and measures its own baseline in the same run (ratios, not absolutes).
add_executable(bench_masks bench_masks.cpp)
target_link_libraries(bench_masks PRIVATE spacevla_projection nlohmann_json::nlohmann_json)
target_compile_definitions(bench_masks PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")

add_executable(bench_render_masks_grpc bench_render_masks_grpc.cpp)
target_link_libraries(bench_render_masks_grpc PRIVATE spacevla_experiments nlohmann_json::nlohmann_json)
target_compile_definitions(bench_render_masks_grpc PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")

add_executable(bench_sim bench_sim.cpp)
target_link_libraries(bench_sim PRIVATE spacevla_sim spacevla_projection nlohmann_json::nlohmann_json)
target_compile_definitions(bench_sim PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")

add_executable(bench_collect bench_collect.cpp)
target_link_libraries(bench_collect PRIVATE spacevla_experiments nlohmann_json::nlohmann_json)
target_compile_definitions(bench_collect PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")

add_executable(bench_loop_marks bench_loop_marks.cpp)
target_link_libraries(bench_loop_marks PRIVATE spacevla_experiments nlohmann_json::nlohmann_json)
target_compile_definitions(bench_loop_marks PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")

add_executable(bench_xr bench_xr.cpp)
target_link_libraries(bench_xr PRIVATE spacevla_xr_client spacevla_sim_headset_trace spacevla_anchor_core
  nlohmann_json::nlohmann_json)
target_compile_definitions(bench_xr PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}"
  SIM_HEADSET_MANIFEST="${SIM_HEADSET_MANIFEST}")
target_include_directories(bench_xr PRIVATE "${CMAKE_SOURCE_DIR}/xr_client/app/src")  # scene_view.hpp
add_dependencies(bench_xr sim_headset)

add_executable(bench_policy bench_policy.cpp)
target_link_libraries(bench_policy PRIVATE spacevla_policy spacevla_projection nlohmann_json::nlohmann_json)

add_executable(bench_tinyvla bench_tinyvla.cpp)
target_link_libraries(bench_tinyvla PRIVATE spacevla_tinyvla nlohmann_json::nlohmann_json)

add_executable(bench_trainer bench_trainer.cpp)
target_link_libraries(bench_trainer PRIVATE spacevla_tinyvla nlohmann_json::nlohmann_json)
