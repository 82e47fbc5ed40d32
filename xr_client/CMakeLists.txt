# xr_client: the OpenXR application (app/) and the simulated-headset runtime (sim_headset/), two
# separate parts: the runtime never depends on the application.
find_package(OpenXR REQUIRED)
# OpenXR structs are written {XR_TYPE_...}: the remaining fields are zero on purpose.
add_compile_options(-Wno-missing-field-initializers)
add_subdirectory(sim_headset)
if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/app/CMakeLists.txt")
  add_subdirectory(app)
endif()
