# Unit tests of projection/ against analytic ground truth (camera model vs cv::projectPoints, ray
# casts vs exact box/sphere intersections, DECAL masks vs per-pixel ray/plane truth, ...).
add_executable(projection_tests
  pose_test.cpp
  camera_test.cpp
  mesh_test.cpp
  ray_scene_test.cpp
  anchor_mask_test.cpp
  overlay_test.cpp
  asset_catalog_test.cpp)
target_link_libraries(projection_tests PRIVATE
  spacevla_projection GTest::gtest_main opencv_calib3d opencv_imgcodecs opencv_imgproc assimp::assimp
  nlohmann_json::nlohmann_json)
target_compile_definitions(projection_tests PRIVATE SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
gtest_discover_tests(projection_tests PROPERTIES LABELS unit)
