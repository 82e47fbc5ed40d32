# loop/: the one episode runner (observe -> mark -> act -> step) and what every caller of it shares:
# the anchor-server client (gRPC or in process), the AnchorMarker, the action sources (the scripted
# expert, any policy::Policy in process or over gRPC via policy/'s RemotePolicy) and the label-vs-motion
# check. collect, the demo, DAgger and eval build on it; it depends on sim_backend and policy, never
# the reverse.
add_library(spacevla_loop STATIC
  src/anchor_client.cpp
  src/anchor_marker.cpp
  src/action_source.cpp
  src/episode_runner.cpp
  src/label_motion.cpp)
target_include_directories(spacevla_loop PUBLIC include)
target_link_libraries(spacevla_loop
  PUBLIC spacevla_anchor_core spacevla_protos spacevla_sim spacevla_sim_expert spacevla_policy gRPC::grpc++
    opencv_core
  PRIVATE spacevla_wire spacevla_wire_status spacevla_projection)
