# sim_headset: our OpenXR runtime (a shared library the loader dlopens) and its manifest. It depends on
# the OpenXR headers, Eigen and libpng only: never on the application, never on the loader.
add_library(spacevla_sim_headset_trace STATIC trace.cpp profiles.cpp)
target_include_directories(spacevla_sim_headset_trace PUBLIC .)
target_link_libraries(spacevla_sim_headset_trace PUBLIC Eigen3::Eigen)

# gl_binding: the application's GL context (GLX or EGL), reached through the binding's proc-address
# function; libpng writes the captured frames. X11 / GL / EGL headers only: no GL library is linked.
find_package(PNG REQUIRED)
add_library(sim_headset MODULE runtime.cpp gl_binding.cpp)
target_link_libraries(sim_headset PRIVATE spacevla_sim_headset_trace OpenXR::headers Threads::Threads PNG::PNG
  ${CMAKE_DL_LIBS})
# Only xrNegotiateLoaderRuntimeInterface is exported; everything else is reached through
# xrGetInstanceProcAddr (and must not interpose on the loader's own xr* symbols).
set_target_properties(sim_headset PROPERTIES C_VISIBILITY_PRESET hidden CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON PREFIX "lib" OUTPUT_NAME "spacevla_sim_headset")
target_link_options(sim_headset PRIVATE -Wl,--no-undefined)

# The runtime manifest, pointing at the built library: XR_RUNTIME_JSON=<build>/xr_client/sim_headset/sim_headset.json
set(SIM_HEADSET_MANIFEST "${CMAKE_CURRENT_BINARY_DIR}/sim_headset.json" CACHE INTERNAL "sim_headset runtime manifest")
file(GENERATE OUTPUT "${SIM_HEADSET_MANIFEST}" CONTENT "{
    \"file_format_version\": \"1.0.0\",
    \"runtime\": {
        \"name\": \"SpaceVLA sim_headset\",
        \"library_path\": \"$<TARGET_FILE:sim_headset>\"
    }
}
")
