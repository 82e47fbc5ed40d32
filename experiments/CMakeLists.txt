# experiments: the `spacevla` command-line tool (demo, anchors, collect; train, eval, report later).
# The episode loop and the clients it shares live in loop/ (spacevla_loop).
add_library(spacevla_experiments STATIC demo.cpp anchors_cli.cpp collect.cpp dataset_stats.cpp episode_json.cpp
  progress.cpp train.cpp closed_loop.cpp)
target_include_directories(spacevla_experiments PUBLIC .)
target_link_libraries(spacevla_experiments
  PUBLIC spacevla_loop spacevla_anchor_core spacevla_projection spacevla_wire spacevla_wire_status spacevla_xr_client
    spacevla_tinyvla CLI11::CLI11 nlohmann_json::nlohmann_json
  PRIVATE opencv_imgproc opencv_imgcodecs)

add_executable(spacevla main.cpp)
target_link_libraries(spacevla PRIVATE spacevla_experiments)
target_compile_definitions(spacevla PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
