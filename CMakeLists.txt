cmake_minimum_required(VERSION 3.18)
project(treemorph VERSION 0.1.0 LANGUAGES CXX)

# treemorph: fruit-tree morphology from two-sided RGB-D rows, on top of stock
# COLMAP 3.8 (integrated through its binary and its file formats).

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TREEMORPH_BUILD_TESTS "Build the test suite" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(Ceres REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)

include(cmake/TreemorphHelpers.cmake)

if(TREEMORPH_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

# COLMAP binary used by the interoperability tests and the pipeline scripts.
find_program(COLMAP_EXECUTABLE colmap)

# Libraries, one per folder; dependencies point one way:
# morphology -> merge -> semantic -> colmap_ext; synth -> colmap_ext;
# recording -> colmap_ext (the only user of ROS rosbag_storage).
add_subdirectory(colmap_ext)
add_subdirectory(synth)
add_subdirectory(semantic)
add_subdirectory(merge)
add_subdirectory(morphology)
add_subdirectory(recording)
add_subdirectory(cli)
if(TREEMORPH_BUILD_TESTS)
  add_subdirectory(tests)
endif()
