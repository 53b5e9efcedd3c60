# recording: camera recordings (ROS1 .bag files from librealsense or
# realsense-ros) into the row format (`treemorph import_bag`). The only folder
# that uses the ROS rosbag_storage library (Debian: librosbag-storage-dev),
# so the rest of the toolkit builds and runs without it.
#
# rosbag/bag.h pulls in pluginlib, class_loader, rcpputils, rcutils and
# ament_index_cpp headers, which Debian installs one folder deeper than the
# include root; ros/*.h (roscpp_core) and console_bridge come from their own
# -dev packages, all dependencies of librosbag-storage-dev.
set(_tm_ros_hint "install it with scripts/install_deps.sh (Debian 12 package librosbag-storage-dev)")
find_path(TREEMORPH_ROSBAG_INCLUDE_DIR rosbag/bag.h)
find_path(TREEMORPH_ROSCPP_CORE_INCLUDE_DIR ros/serialization.h)
find_path(TREEMORPH_PLUGINLIB_INCLUDE_DIR pluginlib/class_loader.hpp
          PATH_SUFFIXES pluginlib)
find_path(TREEMORPH_CLASS_LOADER_INCLUDE_DIR class_loader/multi_library_class_loader.hpp
          PATH_SUFFIXES class_loader)
find_path(TREEMORPH_RCPPUTILS_INCLUDE_DIR rcpputils/shared_library.hpp
          PATH_SUFFIXES rcpputils)
find_path(TREEMORPH_RCUTILS_INCLUDE_DIR rcutils/types.h PATH_SUFFIXES rcutils)
find_path(TREEMORPH_AMENT_INDEX_INCLUDE_DIR ament_index_cpp/get_resource.hpp
          PATH_SUFFIXES ament_index_cpp)
foreach(_lib rosbag_storage roscpp_serialization rostime cpp_common
             class_loader console_bridge boost_filesystem)
  string(TOUPPER ${_lib} _LIB)
  find_library(TREEMORPH_${_LIB}_LIBRARY ${_lib})
  list(APPEND _tm_ros_libs TREEMORPH_${_LIB}_LIBRARY)
endforeach()
foreach(_var TREEMORPH_ROSBAG_INCLUDE_DIR TREEMORPH_ROSCPP_CORE_INCLUDE_DIR
             TREEMORPH_PLUGINLIB_INCLUDE_DIR TREEMORPH_CLASS_LOADER_INCLUDE_DIR
             TREEMORPH_RCPPUTILS_INCLUDE_DIR TREEMORPH_RCUTILS_INCLUDE_DIR
             TREEMORPH_AMENT_INDEX_INCLUDE_DIR ${_tm_ros_libs})
  if(NOT ${_var})
    message(FATAL_ERROR "recording/: ${_var} not found: the ROS1 rosbag "
                        "storage library is missing; ${_tm_ros_hint}")
  endif()
endforeach()

# OpenCV's features2d (ORB) for the --min_motion_m frame selection.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d)

treemorph_add_library(treemorph_recording
  DEPS treemorph_colmap_ext ${OpenCV_LIBS}
       ${TREEMORPH_ROSBAG_STORAGE_LIBRARY} ${TREEMORPH_ROSCPP_SERIALIZATION_LIBRARY}
       ${TREEMORPH_ROSTIME_LIBRARY} ${TREEMORPH_CPP_COMMON_LIBRARY}
       ${TREEMORPH_CLASS_LOADER_LIBRARY} ${TREEMORPH_CONSOLE_BRIDGE_LIBRARY}
       ${TREEMORPH_BOOST_FILESYSTEM_LIBRARY})
target_include_directories(treemorph_recording SYSTEM PUBLIC
  ${TREEMORPH_ROSBAG_INCLUDE_DIR} ${TREEMORPH_ROSCPP_CORE_INCLUDE_DIR}
  ${TREEMORPH_PLUGINLIB_INCLUDE_DIR} ${TREEMORPH_CLASS_LOADER_INCLUDE_DIR}
  ${TREEMORPH_RCPPUTILS_INCLUDE_DIR} ${TREEMORPH_RCUTILS_INCLUDE_DIR}
  ${TREEMORPH_AMENT_INDEX_INCLUDE_DIR})
