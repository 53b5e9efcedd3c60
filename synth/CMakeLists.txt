# synth: synthetic orchard rows with exact ground truth (`treemorph synth`).
# CGAL (header-only, with GMP/MPFR) computes the canopy convex hulls.
find_package(CGAL REQUIRED)
treemorph_add_library(treemorph_synth DEPS treemorph_colmap_ext CGAL::CGAL)

# The generator's sub-commands alone (same sources as in `treemorph`), so the
# generator can be built and used without the pipeline libraries:
# `treemorph_synth_cli synth --preset tiny --output ROW`.
add_executable(treemorph_synth_cli
  ${PROJECT_SOURCE_DIR}/cli/main.cc
  ${PROJECT_SOURCE_DIR}/cli/options.cc
  ${PROJECT_SOURCE_DIR}/cli/command_registry.cc
  ${PROJECT_SOURCE_DIR}/cli/synth_command.cc
  ${PROJECT_SOURCE_DIR}/cli/synth_montage_command.cc)
target_link_libraries(treemorph_synth_cli PRIVATE treemorph_synth)
target_compile_options(treemorph_synth_cli PRIVATE ${TREEMORPH_WARNINGS})
set_target_properties(treemorph_synth_cli PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
