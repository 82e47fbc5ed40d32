# experiments: the `spacevla` command-line tool (demo now; collect, train, eval, report later).
add_library(spacevla_experiments STATIC anchor_client.cpp demo.cpp anchors_cli.cpp)
target_include_directories(spacevla_experiments PUBLIC .)
target_link_libraries(spacevla_experiments
  PUBLIC spacevla_anchor_core spacevla_projection spacevla_wire CLI11::CLI11
  PRIVATE nlohmann_json::nlohmann_json opencv_imgproc)

add_executable(spacevla main.cpp)
target_link_libraries(spacevla PRIVATE spacevla_experiments)
target_compile_definitions(spacevla PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
