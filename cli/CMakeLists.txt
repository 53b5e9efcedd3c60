# The one `treemorph` binary. Every *_command.cc registers one sub-command;
# the files are compiled straight into the executable (not a static library)
# so that their static registrations are always linked.
file(GLOB TREEMORPH_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER TREEMORPH_CLI_SOURCES EXCLUDE REGEX "_test\\.cc$")
add_executable(treemorph ${TREEMORPH_CLI_SOURCES})
target_link_libraries(treemorph PRIVATE treemorph_colmap_ext treemorph_synth
                      treemorph_semantic treemorph_merge treemorph_morphology
                      treemorph_recording)
target_compile_options(treemorph PRIVATE ${TREEMORPH_WARNINGS})
set_target_properties(treemorph PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

if(TREEMORPH_BUILD_TESTS)
  add_executable(treemorph_cli_options_test options_test.cc options.cc command_registry.cc)
  target_include_directories(treemorph_cli_options_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(treemorph_cli_options_test PRIVATE treemorph_colmap_ext GTest::gtest GTest::gtest_main)
  gtest_discover_tests(treemorph_cli_options_test PROPERTIES LABELS cli)
endif()
