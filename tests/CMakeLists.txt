# Test support shared by every library's *_test.cc, and the integration
# tests that run the `treemorph` binary and stock COLMAP.
add_library(treemorph_test_support STATIC test_support.cc)
target_include_directories(treemorph_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treemorph_test_support PUBLIC treemorph_colmap_ext GTest::gtest)
target_compile_definitions(treemorph_test_support PRIVATE
  TREEMORPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  TREEMORPH_BINARY_DIR="${PROJECT_BINARY_DIR}"
  COLMAP_EXECUTABLE="${COLMAP_EXECUTABLE}")

# Integration tests: *_itest.cc drive the built binaries (not in the
# sanitizer build, which has no CLI: see CMakeLists.txt).
set(_itests)
if(NOT TREEMORPH_SANITIZE)
  file(GLOB _itests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_itest.cc)
endif()
foreach(t ${_itests})
  get_filename_component(_tn ${t} NAME_WE)
  add_executable(${_tn} ${t})
  target_link_libraries(${_tn} PRIVATE treemorph_test_support treemorph_colmap_ext
                        GTest::gtest GTest::gtest_main)
  add_dependencies(${_tn} treemorph)
  gtest_discover_tests(${_tn} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration)
endforeach()

# scripts/run_row.sh: the workspace lock, and a killed run resumed (Python,
# with a fake treemorph: no build and no COLMAP needed; seconds).
add_test(NAME run_row_lock_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/run_row_lock_test.py)
set_tests_properties(run_row_lock_test PROPERTIES LABELS integration TIMEOUT 300)

# scripts/diagnostics/side_offsets.py on known answers (Python, TXT models:
# no build needed; a second).
add_test(NAME side_offsets_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/side_offsets_test.py)
set_tests_properties(side_offsets_test PROPERTIES LABELS unit TIMEOUT 60)

# scripts/pipeline.py: the stage list against the README's table and the
# Snakefile, the configuration checks (Python, no build needed; a second).
add_test(NAME pipeline_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/pipeline_test.py)
set_tests_properties(pipeline_test PROPERTIES LABELS unit TIMEOUT 60)

# A user's COLMAP database survives SIGKILL during import_annotations: 30
# kills at seeded random moments (anywhere, during the write, inside the
# transaction's WAL write), each leaving exactly the before or the after
# state, integrity_check ok and openable by stock database_cleaner (Python
# standard library, the built treemorph and stock COLMAP; ~30 s). The
# benchmark runs it with >= 200 kills (bench/fuzz.md).
if(COLMAP_EXECUTABLE AND NOT TREEMORPH_SANITIZE)
  add_test(NAME kill_import_test
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/kill_import_test.py
                   --treemorph $<TARGET_FILE:treemorph>
                   --colmap ${COLMAP_EXECUTABLE} --kills 30 --seed 1
                   --images 150)
  set_tests_properties(kill_import_test PROPERTIES LABELS integration TIMEOUT 600)
endif()
