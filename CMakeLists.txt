cmake_minimum_required(VERSION 3.22)
project(SpaceVLA VERSION 0.1.0 LANGUAGES CXX)

# Every dependency is a Debian bookworm package; scripts/setup.sh installs them.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SPACEVLA_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SPACEVLA_BUILD_BENCH "Build the benchmarks in bench/" ON)

# Absolute path of the committed assets; binaries use it as their default asset root.
set(SPACEVLA_ASSETS_DIR "${CMAKE_CURRENT_SOURCE_DIR}/assets")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(embree 3.13 REQUIRED)
find_package(assimp REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(Protobuf REQUIRED)
find_package(gRPC REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
# libtorch (Debian libtorch-dev, CPU) for tinyvla; its imported targets must be visible project-wide.
find_package(Torch REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

add_subdirectory(protos)
add_subdirectory(projection)
add_subdirectory(anchor_server)
add_subdirectory(sim_backend)
add_subdirectory(policy)
add_subdirectory(loop)
add_subdirectory(xr_client)
add_subdirectory(experiments)

if(SPACEVLA_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(SPACEVLA_BUILD_BENCH)
  add_subdirectory(bench)
endif()
