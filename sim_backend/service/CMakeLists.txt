# sim_backend/service: SimService over gRPC (a thin adapter over the Simulator) and the sim_server binary.
add_library(spacevla_sim_service STATIC src/sim_service.cpp)
target_include_directories(spacevla_sim_service PUBLIC include)
target_link_libraries(spacevla_sim_service PUBLIC spacevla_sim spacevla_wire spacevla_protos gRPC::grpc++)

add_executable(sim_server src/sim_server_main.cpp)
target_link_libraries(sim_server PRIVATE spacevla_sim_service CLI11::CLI11)
