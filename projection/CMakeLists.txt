# projection: poses, camera model, meshes, Embree ray scene, anchor masks, overlay. No gRPC here.
add_library(spacevla_projection STATIC
  src/pose.cpp
  src/camera.cpp
  src/mesh.cpp
  src/mesh_guard.cpp
  src/ray_scene.cpp
  src/anchor_mask.cpp
  src/overlay.cpp
  src/image_io.cpp
  src/preview.cpp
  src/asset_catalog.cpp)
target_include_directories(spacevla_projection PUBLIC include)
target_link_libraries(spacevla_projection
  PUBLIC Eigen3::Eigen embree opencv_core
  PRIVATE assimp::assimp opencv_imgproc opencv_imgcodecs opencv_videoio nlohmann_json::nlohmann_json)
# sqrt without errno lets the per-pixel lane set-up of the DECAL masks vectorise (nothing here reads
# errno).
target_compile_options(spacevla_projection PRIVATE -fno-math-errno)
