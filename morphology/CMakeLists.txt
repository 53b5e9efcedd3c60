# morphology: per-tree segmentation, two-sided trunk diameter (Eq. (8)),
# canopy volume, tree height, exports and the report. It uses colmap_ext and
# semantic (trunk edges, cylinders), not merge/.
# CGAL (Debian's libcgal-dev 5.5: header-only, with GMP/MPFR) provides the 3D
# Delaunay triangulation and alpha shapes (morphology/alpha_shape.cc only).
find_package(CGAL REQUIRED)
treemorph_add_library(treemorph_morphology
  DEPS treemorph_semantic treemorph_colmap_ext CGAL::CGAL)
