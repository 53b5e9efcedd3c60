# semantic: depth refinement (TSDF, floating pixels), annotations, trunk
# cylinders (Eq. (3)-(4)) and local ground planes.
treemorph_add_library(treemorph_semantic DEPS treemorph_colmap_ext)
