# merge: initial transformation of the two sides (Eqs. (5)-(7)) and the
# semantic bundle adjustment (Eq. (9)).
treemorph_add_library(treemorph_merge DEPS treemorph_semantic)
