# Headless MuJoCo rendering vs the projection camera model (tiny inline scene; runs in a few seconds).
add_executable(sim_render_tests renderer_test.cpp)
target_link_libraries(sim_render_tests PRIVATE spacevla_sim_render GTest::gtest_main opencv_core)
gtest_discover_tests(sim_render_tests DISCOVERY_TIMEOUT 30 PROPERTIES LABELS integration)

# The anchor server's Embree DECAL masks against masks from MuJoCo's depth + segmentation buffers
# (expert episodes through loop/'s EpisodeRunner, unmarked).
add_executable(sim_decal_crosscheck_tests decal_crosscheck_test.cpp)
target_link_libraries(sim_decal_crosscheck_tests PRIVATE spacevla_sim_render spacevla_loop spacevla_anchor_core
  GTest::gtest_main)
target_compile_definitions(sim_decal_crosscheck_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_decal_crosscheck_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 300 LABELS integration)
