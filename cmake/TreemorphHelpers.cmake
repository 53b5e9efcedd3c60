# treemorph_add_library(NAME DEPS ...)
# Builds every *.cc in the calling folder that is not a *_test.cc into one
# static library, and every *_test.cc into a GoogleTest executable registered
# with ctest (one test per TEST(), via gtest_discover_tests).
include(GoogleTest)

set(TREEMORPH_WARNINGS -Wall -Wextra -Wno-unused-parameter)

function(treemorph_add_library name)
  cmake_parse_arguments(ARG "" "" "DEPS;TEST_DEPS" ${ARGN})
  file(GLOB _all CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
  set(_srcs)
  set(_tests)
  foreach(f ${_all})
    if(f MATCHES "_test\\.cc$")
      list(APPEND _tests ${f})
    else()
      list(APPEND _srcs ${f})
    endif()
  endforeach()
  if(_srcs)
    add_library(${name} STATIC ${_srcs})
    target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PUBLIC ${ARG_DEPS})
    target_compile_options(${name} PRIVATE ${TREEMORPH_WARNINGS})
  else()
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} INTERFACE ${ARG_DEPS})
  endif()
  if(TREEMORPH_BUILD_TESTS AND _tests)
    foreach(t ${_tests})
      get_filename_component(_tn ${t} NAME_WE)
      set(_exe ${name}_${_tn})
      add_executable(${_exe} ${t})
      target_link_libraries(${_exe} PRIVATE ${name} ${ARG_TEST_DEPS}
                            treemorph_test_support GTest::gtest GTest::gtest_main)
      target_compile_options(${_exe} PRIVATE ${TREEMORPH_WARNINGS})
      target_compile_definitions(${_exe} PRIVATE
        TREEMORPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
        TREEMORPH_BINARY_DIR="${PROJECT_BINARY_DIR}"
        COLMAP_EXECUTABLE="${COLMAP_EXECUTABLE}")
      gtest_discover_tests(${_exe} DISCOVERY_TIMEOUT 60
        PROPERTIES LABELS ${name})
    endforeach()
  endif()
endfunction()
