# GoogleTest suites, one folder per library folder. Each folder's CMakeLists.txt registers its own
# executables with gtest_discover_tests.
include(GoogleTest)

# Subfolders add themselves here when they exist.
foreach(suite assets projection anchor_server sim_backend policy loop python experiments xr_client)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${suite}/CMakeLists.txt")
    add_subdirectory(${suite})
  endif()
endforeach()
