#pragma once

// rig.json of the row dataset (docs/row-format.md):
// the colour camera, the (left) infrared camera of the stereo depth sensor,
// ir_from_color, and the depth encoding. Intrinsics are in the OpenCV pixel
// convention (top-left pixel centre at 0, 0).

#include <optional>
#include <string>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

struct Rig {
  CameraIntrinsics color;
  // When rig.json has no "ir", the colour camera stands in (identity
  // extrinsic) and has_ir is false.
  CameraIntrinsics ir;
  Rigid3d ir_from_color;
  bool has_ir = false;
  double depth_scale = 0.001;               // metres per depth unit
  std::optional<double> stereo_baseline_m;  // for the stereo noise model
  std::optional<double> fps;

  // Throws InputError(path, ...) for a malformed or inconsistent rig
  // (unknown model, wrong parameter count, non-positive focal length or
  // size, non-rotation matrix, non-positive depth_scale).
  void Check(const std::string& path) const;
};

Rig ReadRig(const std::string& path);
void WriteRig(const std::string& path, const Rig& rig);  // atomic
// Parse from / serialise to JSON text (path is used in error messages).
Rig ParseRig(const std::string& json_text, const std::string& path);
std::string RigToJson(const Rig& rig);

}  // namespace treemorph
