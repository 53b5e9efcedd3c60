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
# ASan + UBSan build of everything (scripts/test.sh --sanitize, clang-14, in
# its own build folder). -O1 keeps the build and the run affordable; line
# tables let llvm-symbolizer name the source line of a report.
option(TREEMORPH_SANITIZE "Build with -fsanitize=address,undefined" OFF)
# libFuzzer harnesses of every reader of outside data (fuzz/, clang only,
# scripts/fuzz.sh, its own build folder). The libraries are instrumented with
# -fsanitize=fuzzer-no-link,address,undefined; the harnesses link with
# -fsanitize=fuzzer,address,undefined. Only the reader sources are built
# (fuzz/CMakeLists.txt), not the rest of the libraries, the CLI or the tests.
option(TREEMORPH_FUZZ "Build the libFuzzer harnesses in fuzz/" OFF)
if(TREEMORPH_SANITIZE OR TREEMORPH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TREEMORPH_SANITIZE / TREEMORPH_FUZZ need clang "
                        "(-DCMAKE_CXX_COMPILER=clang++-14)")
  endif()
  set(_treemorph_san -fsanitize=address,undefined -fno-omit-frame-pointer
                     -fno-sanitize-recover=undefined)
  if(TREEMORPH_FUZZ)
    add_compile_options(-fsanitize=fuzzer-no-link ${_treemorph_san})
    set(TREEMORPH_BUILD_TESTS OFF CACHE BOOL "Build the test suite" FORCE)
  else()
    add_compile_options(${_treemorph_san})
  endif()
  add_link_options(${_treemorph_san})
  set(CMAKE_CXX_FLAGS_RELEASE "-O1 -gline-tables-only -DNDEBUG" CACHE STRING
      "Release flags of the sanitizer / fuzz build" FORCE)
endif()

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
# merge -> semantic -> colmap_ext; morphology -> semantic; synth ->
# colmap_ext; recording -> colmap_ext (the only user of ROS rosbag_storage).
if(TREEMORPH_FUZZ)
  # Only the readers and the harnesses (fuzz/CMakeLists.txt).
  add_subdirectory(fuzz)
else()
add_subdirectory(colmap_ext)
add_subdirectory(synth)
add_subdirectory(semantic)
add_subdirectory(merge)
add_subdirectory(morphology)
add_subdirectory(recording)
# The sanitizer build is of the unit tests: the CLI and the integration
# tests (whole pipelines through the binary) are left out, they would take
# hours under ASan.
if(NOT TREEMORPH_SANITIZE)
  add_subdirectory(cli)
endif()
endif()
if(TREEMORPH_BUILD_TESTS)
  add_subdirectory(tests)
endif()
