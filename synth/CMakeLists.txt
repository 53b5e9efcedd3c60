# synth: synthetic orchard rows with exact ground truth (`treemorph synth`).
treemorph_add_library(treemorph_synth DEPS treemorph_colmap_ext)
