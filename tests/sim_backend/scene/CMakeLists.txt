# Tabletop scene: every object loads, settles upright on the table, grasp sites match objects.json,
# the open gripper clears the table at home, collision geoms match the mesh, unknown names fail.
add_executable(sim_scene_tests tabletop_test.cpp)
target_link_libraries(sim_scene_tests PRIVATE spacevla_sim_scene GTest::gtest_main)
target_compile_definitions(sim_scene_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(sim_scene_tests PROPERTIES LABELS unit)
