#pragma once

// Synthetic RGB-D recordings with known answers, written as .bag files in
// either camera layout (tests, scripts/bench_import_bag.sh via
// `treemorph synth_bag`). The scene is analytic: a ground plane, a wall
// behind and two vertical cylinders (trunks), each with a blocky colour
// texture (corners for feature matching). The camera walks along +x.
//
// World frame = the colour camera's frame at the first frame (x right,
// y down, z forward). Depth is rendered in the depth camera, which sits at
// colour_from_depth from the colour camera; RenderDepth from the colour
// camera gives the answer that registered depth must match.

#include <opencv2/core.hpp>
#include <string>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph::recording {

enum class BagLayout { kLibrealsense, kRealsenseRos };
const char* BagLayoutName(
    BagLayout layout);  // "librealsense" / "realsense-ros"

// A PINHOLE camera of w x h pixels, focal f in both axes, principal point
// (cx, cy) (the pixel convention of the row contract).
CameraIntrinsics Pinhole(int w, int h, double f, double cx, double cy);

struct SyntheticBagOptions {
  BagLayout layout = BagLayout::kLibrealsense;
  int num_frames = 10;
  double fps = 15;
  double start_time_s = 1700000000.0;  // stamp of the first colour frame
  // Camera path: still for the first `still_frames`, then speed_mps along +x.
  int still_frames = 0;
  double speed_mps = 0.3;

  CameraIntrinsics color = DefaultColor();
  CameraIntrinsics depth = DefaultDepth();
  Rigid3d depth_from_color = DefaultDepthFromColor();
  double depth_scale = 0.001;
  double baseline_m = 0.05;  // written as the right IR stream's extrinsics / P

  std::string color_encoding = "rgb8";  // rgb8 bgr8 rgba8 bgra8 yuyv yuv422
  std::string depth_encoding = "";  // "" = the layout's own (mono16 / 16UC1)
  bool depth_big_endian = false;
  // realsense-ros only: publish /camera/aligned_depth_to_color/image_raw
  // (rendered in the colour camera) instead of /camera/depth/image_rect_raw.
  bool aligned_depth = false;
  // Depth stamps = colour stamps + this; depth at its own rate (0 = fps).
  double depth_time_offset_s = 0.0;
  double depth_fps = 0.0;
  std::string compression = "none";  // none | lz4 | bz2

  // Bad-input switches for the tests.
  bool write_color = true, write_depth = true;
  bool write_color_info = true, write_depth_info = true;
  bool write_extrinsics = true, write_depth_units = true;
  int color_info_width_delta = 0;  // camera_info width = image width + delta
  std::string
      color_encoding_label;  // written as the encoding ("" = color_encoding)

  static CameraIntrinsics
  DefaultColor();  // 640x480 PINHOLE 615 615 319.5 239.5
  static CameraIntrinsics
  DefaultDepth();  // 640x480 PINHOLE 385 385 320.2 238.7
  static Rigid3d DefaultDepthFromColor();  // -15 mm in x, 0.5 degree yaw
  void Check() const;
};

// Pose of the colour camera at frame i (time i / fps).
Rigid3d SyntheticWorldFromColor(const SyntheticBagOptions& options, int i);

// Depth (CV_16UC1, units of depth_scale, z along the camera's axis) and
// colour (CV_8UC3 BGR) of the scene seen by `camera` at world_from_camera.
cv::Mat RenderDepth(const CameraIntrinsics& camera,
                    const Rigid3d& world_from_camera, double depth_scale);
cv::Mat RenderColor(const CameraIntrinsics& camera,
                    const Rigid3d& world_from_camera);

// Writes the bag (rosbag_storage's writer; atomically: temporary name then
// rename). Throws InputError naming `path` when it cannot be written.
void WriteSyntheticBag(const std::string& path,
                       const SyntheticBagOptions& options);

// Encodes a BGR image as sensor_msgs/Image data of `encoding`; the step is
// returned in *step. Throws std::invalid_argument for another encoding.
std::vector<uint8_t> EncodeColorPixels(const cv::Mat& bgr,
                                       const std::string& encoding,
                                       uint32_t* step);

}  // namespace treemorph::recording
