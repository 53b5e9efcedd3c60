# morphology: per-tree segmentation, two-sided trunk diameter (Eq. (8)),
# canopy volume, tree height, exports and the report.
treemorph_add_library(treemorph_morphology DEPS treemorph_merge)
