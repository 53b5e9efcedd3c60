# colmap_ext: COLMAP 3.8 database and model I/O, RGB-D row datasets, and
# (later) the depth-aware bundle adjustment of Eq. (2).
treemorph_add_library(treemorph_colmap_ext
  DEPS Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json SQLite::SQLite3
       Ceres::ceres Threads::Threads)
