# sim_backend: the MuJoCo 2.2 UR3 tabletop (issue 3). Built only when MuJoCo's CMake package is found
# (scripts/setup.sh installs libmujoco-dev and libqhull-dev, which its CMake target needs).
find_package(mujoco 2.2 REQUIRED)
foreach(part model render scene control task expert sim service)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt")
    add_subdirectory(${part})
  endif()
endforeach()
