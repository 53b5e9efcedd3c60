# merge: initial transformation of the two sides (Eqs. (5)-(7)) and the
# semantic bundle adjustment (Eq. (9)); ICP (PCL 1.13, libpcl-dev) for the
# merge benchmark's cloud-based baseline (icp_alignment.*). PCL's own
# find_package would load VTK (via pcl_2d), whose MPI target needs the C
# language this project does not enable, so the four libraries ICP needs are
# located directly.
find_path(TREEMORPH_PCL_INCLUDE_DIR pcl/registration/icp.h
          PATH_SUFFIXES pcl-1.13 REQUIRED)
set(_treemorph_pcl_libs)
foreach(_c common kdtree search registration)
  find_library(TREEMORPH_PCL_${_c}_LIBRARY pcl_${_c} REQUIRED)
  list(APPEND _treemorph_pcl_libs ${TREEMORPH_PCL_${_c}_LIBRARY})
endforeach()
treemorph_add_library(treemorph_merge DEPS treemorph_semantic
                      ${_treemorph_pcl_libs})
target_include_directories(treemorph_merge SYSTEM PRIVATE
                           ${TREEMORPH_PCL_INCLUDE_DIR})
