# anchor_server: anchor store (SQLite), AnchorEngine (in-process), AnchorService (gRPC), the binary.
add_library(spacevla_anchor_core STATIC src/store.cpp src/event_journal.cpp src/engine.cpp src/service.cpp)
target_include_directories(spacevla_anchor_core PUBLIC include)
target_link_libraries(spacevla_anchor_core
  PUBLIC spacevla_wire spacevla_projection spacevla_protos gRPC::grpc++ SQLite::SQLite3 Threads::Threads)

add_executable(anchor_server src/server_main.cpp)
target_link_libraries(anchor_server PRIVATE spacevla_anchor_core CLI11::CLI11)
target_compile_definitions(anchor_server PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
