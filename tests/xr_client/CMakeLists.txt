# XR client tests: the simulated-headset runtime through the real Khronos loader, the application end
# to end with the real anchor_server binary, under the Khronos core validation layer.
set(xr_test_defs
  SPACEVLA_ASSETS_DIR="${SPACEVLA_ASSETS_DIR}"
  ANCHOR_SERVER_BIN="$<TARGET_FILE:anchor_server>"
  SPACEVLA_XR_BIN="$<TARGET_FILE:spacevla_xr>"
  SIM_HEADSET_MANIFEST="${SIM_HEADSET_MANIFEST}")

add_executable(xr_client_tests trace_test.cpp calibration_test.cpp selection_test.cpp runtime_test.cpp app_test.cpp
  graphics_test.cpp)
target_include_directories(xr_client_tests PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/.."
  "${CMAKE_SOURCE_DIR}/xr_client/app/src")  # gl_display.hpp: the app's GL context, for the swapchain tests
target_link_libraries(xr_client_tests PRIVATE
  spacevla_xr_client spacevla_sim_headset_trace spacevla_anchor_core opencv_imgcodecs opencv_imgproc GTest::gtest_main)
target_compile_definitions(xr_client_tests PRIVATE ${xr_test_defs})
# The tests load the runtime through its manifest and spawn the binaries.
add_dependencies(xr_client_tests sim_headset anchor_server spacevla_xr)
gtest_discover_tests(xr_client_tests TEST_PREFIX "xr_client." DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 120 LABELS integration)
target_compile_options(xr_client_tests PRIVATE -Wno-missing-field-initializers)
