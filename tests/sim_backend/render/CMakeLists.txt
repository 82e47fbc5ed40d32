# Headless MuJoCo rendering vs the projection camera model (tiny inline scene; runs in a few seconds).
add_executable(sim_render_tests renderer_test.cpp)
target_link_libraries(sim_render_tests PRIVATE spacevla_sim_render GTest::gtest_main opencv_core)
gtest_discover_tests(sim_render_tests DISCOVERY_TIMEOUT 30)
