# spacevla_sim_render: headless MuJoCo rendering (EGL surfaceless or OSMesa, chosen at run time).
# Neither libEGL nor libOSMesa is linked: both are dlopen'ed, so a process that renders with OSMesa
# never maps libEGL (MuJoCo's GL loader would take eglGetProcAddress otherwise; docs/DESIGN.md §8).
# Only the EGL headers are needed at build time (libegl-dev).
find_path(SPACEVLA_EGL_INCLUDE_DIR EGL/egl.h REQUIRED)
add_library(spacevla_sim_render STATIC
  src/gl_context.cpp
  src/renderer.cpp)
target_include_directories(spacevla_sim_render PUBLIC include PRIVATE src ${SPACEVLA_EGL_INCLUDE_DIR})
target_link_libraries(spacevla_sim_render
  PUBLIC mujoco::mujoco spacevla_projection opencv_core
  PRIVATE ${CMAKE_DL_LIBS})
