#pragma once

// `treemorph import_bag`: a RealSense recording (.bag, ROS1 v2) into one side
// of a row dataset (docs/row-format.md).
//
// Layouts found by topic names (or given with color_topic / depth_topic):
//  - librealsense (RealSense Viewer, rs-record, rs2::recorder):
//    /device_D/sensor_S/Color_K/image/data and .../Depth_K/image/data,
//    .../info/camera_info beside each, .../tf/0 (the extrinsics from the
//    extrinsic group's reference stream, the depth stream on D4xx, into the
//    stream), /device_D/sensor_S/option/Depth Units/value (std_msgs/Float32).
//    Depth is in the depth sensor's frame and is registered here.
//  - realsense-ros (rosbag record): NS/color/image_raw with
//    NS/color/camera_info, and NS/aligned_depth_to_color/image_raw (already
//    registered) or NS/depth/image_rect_raw (registered here with the
//    extrinsics from /tf_static, chained between the two camera_infos'
//    frame ids).
//
// Each colour frame in [start_s, end_s] is paired with the depth frame
// nearest in time (header stamps; the bag time where a stamp is 0); pairs
// farther apart than max_pair_gap_s are skipped. Of the pairs, every N-th is
// kept, or (min_motion_m) one each time the camera has moved that far from
// the last kept frame, measured by ORB matching + PnP on the kept frame's
// registered depth. Kept frames are written as SIDE/color/NNNNNN.png and
// SIDE/depth/NNNNNN.png into a temporary folder, checked as validate_row
// checks a side, moved into ROW/SIDE, and ROW/rig.json is written last.
// Any failure leaves ROW as it was (no PNG, no rig.json).
//
// rosbag_storage crashes (SIGSEGV) on some corrupt files instead of
// throwing, so the bag is first read end to end in a forked child; a child
// killed by a signal becomes an InputError naming the message it was
// reading. This costs one more read of the bag.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/rig.h"

namespace treemorph::recording {

struct ImportBagOptions {
  std::string bag_path;
  std::string row_path;
  std::string side = "front";            // front | back
  std::string color_topic, depth_topic;  // empty: found by layout
  int every = 1;                         // keep every N-th pair
  double min_motion_m = 0;       // > 0: keep by motion instead (with every 1)
  double start_s = 0;            // seconds from the first colour frame
  double end_s = -1;             // < 0: to the end
  double max_pair_gap_s = 0.02;  // colour-depth stamp difference allowed
  double depth_scale = 0;        // > 0 overrides the bag's depth units
  bool overwrite = false;        // replace ROW/SIDE's frames
  // Progress lines (nullptr: none), at most one per progress_interval_s.
  std::function<void(const std::string&)> progress;
  double progress_interval_s = 5;
  void Check() const;  // std::invalid_argument "ImportBagOptions.<field> ..."
};

struct ImportBagReport {
  std::string layout;  // "librealsense" / "realsense-ros" / "topics given"
  std::string color_topic, depth_topic;
  bool registered = false;  // depth registered here (false: already aligned)
  int color_frames = 0, depth_frames = 0;  // in the bag
  int candidates = 0;                      // colour frames in [start_s, end_s]
  int skipped_gap = 0;                     // no depth within max_pair_gap_s
  int written = 0;
  int motion_failures = 0;  // min_motion: frames kept because odometry failed
  // |colour stamp - paired depth stamp| over the candidates, seconds.
  double gap_mean_s = 0, gap_median_s = 0, gap_max_s = 0;
  double seconds = 0;           // wall time, and its parts:
  double seconds_scan = 0;      // pass 1: every frame's stamp
  double seconds_decode = 0;    // reading and decoding the kept frames (and
                                // the candidates' colour for min_motion_m)
  double seconds_register = 0;  // depth registration
  double seconds_motion = 0;    // min_motion_m odometry
  double seconds_write = 0;     // PNG encoding and writing
  double seconds_check = 0;     // validate_row's checks
  Rig rig;
  std::vector<std::string> notes;  // what the bag did not say, and defaults
  std::string validation;          // what was checked at the end
  std::vector<double>
      kept_times_s;  // per written frame, from the first colour frame
};

ImportBagReport ImportBag(const ImportBagOptions& options);

}  // namespace treemorph::recording
