# synth: synthetic orchard rows with exact ground truth (`treemorph synth`).
# CGAL (header-only, with GMP/MPFR) computes the canopy convex hulls.
find_package(CGAL REQUIRED)
treemorph_add_library(treemorph_synth DEPS treemorph_colmap_ext CGAL::CGAL)

