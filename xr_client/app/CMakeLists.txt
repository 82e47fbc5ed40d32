# The XR client application: spacevla_xr_client (the logic, callable in-process by tests and benches)
# and the spacevla_xr binary. Talks to the runtime only through the OpenXR loader.
find_package(OpenGL REQUIRED COMPONENTS OpenGL GLX)
find_package(X11 REQUIRED)
add_library(spacevla_xr_client STATIC src/calibration.cpp src/anchor_link.cpp src/selection.cpp src/app.cpp
  src/scripted.cpp src/gl_display.cpp src/scene_view.cpp)
target_include_directories(spacevla_xr_client PUBLIC include)
# The trace format (not the runtime) for the scripted XR user; the manifest it points the loader at.
target_link_libraries(spacevla_xr_client
  PUBLIC spacevla_protos spacevla_wire_status gRPC::grpc++ Eigen3::Eigen OpenXR::openxr_loader Threads::Threads
  PRIVATE nlohmann_json::nlohmann_json spacevla_sim_headset_trace
  # The OpenGL session: our GL context (EGL or GLX on X11) and the headset view rendered by MuJoCo.
  spacevla_sim_render spacevla_sim_scene spacevla_sim_model spacevla_wire OpenGL::OpenGL OpenGL::GLX X11::X11 opencv_core ${CMAKE_DL_LIBS})
# libEGL is dlopen'ed (gl_display.cpp): linked, it would take the renderer's OSMesa fallback away.
target_compile_definitions(spacevla_xr_client PRIVATE SIM_HEADSET_MANIFEST="${SIM_HEADSET_MANIFEST}"
  SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}")
target_include_directories(spacevla_xr_client PRIVATE src)
add_dependencies(spacevla_xr_client sim_headset)

add_executable(spacevla_xr src/main.cpp)
target_link_libraries(spacevla_xr PRIVATE spacevla_xr_client CLI11::CLI11)
