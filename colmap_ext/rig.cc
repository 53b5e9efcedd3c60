#include "colmap_ext/rig.h"

#include <cmath>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"

namespace treemorph {
namespace {

using json_util::Json;

constexpr double kRotationTolerance = 1e-6;

CameraIntrinsics ParseCamera(const Json& j, const std::string& path,
                             const std::string& name) {
  CameraIntrinsics camera;
  const std::string model = json_util::String(
      json_util::Member(j, "model", path, name), path, name + ".model");
  const CameraModelInfo* info = FindCameraModel(model);
  if (!info) {
    throw InputError(path, name + ".model: unknown camera model \"" + model +
                               "\" (expected a COLMAP model name such as "
                               "PINHOLE or OPENCV)");
  }
  camera.model = info->id;
  camera.width = json_util::Integer(json_util::Member(j, "width", path, name),
                                    path, name + ".width");
  camera.height = json_util::Integer(json_util::Member(j, "height", path, name),
                                     path, name + ".height");
  const Json& params = json_util::Member(j, "params", path, name);
  if (!params.is_array()) {
    throw InputError(path, name + ".params must be an array of numbers");
  }
  for (size_t i = 0; i < params.size(); ++i) {
    camera.params.push_back(json_util::Number(
        params[i], path, name + ".params[" + std::to_string(i) + "]"));
  }
  return camera;
}

void CheckCamera(const CameraIntrinsics& camera, const std::string& path,
                 const std::string& name) {
  const CameraModelInfo* info = FindCameraModel(static_cast<int>(camera.model));
  if (!info) throw InputError(path, name + ": unknown camera model");
  if (static_cast<int>(camera.params.size()) != info->num_params) {
    throw InputError(path, name + ".params: model " + info->name + " needs " +
                               std::to_string(info->num_params) +
                               " parameters (" + info->params_info + "), got " +
                               std::to_string(camera.params.size()));
  }
  for (size_t i = 0; i < camera.params.size(); ++i) {
    if (!std::isfinite(camera.params[i])) {
      throw InputError(
          path, name + ".params[" + std::to_string(i) + "] is not finite");
    }
  }
  if (camera.width <= 0 || camera.height <= 0) {
    throw InputError(path, name + ": width and height must be positive, got " +
                               std::to_string(camera.width) + "x" +
                               std::to_string(camera.height));
  }
  if (!(camera.FocalX() > 0) || !(camera.FocalY() > 0)) {
    throw InputError(path, name + ": focal length must be positive");
  }
  // The principal point may lie off-centre (crops), but not far outside.
  const double cx = camera.PrincipalX(), cy = camera.PrincipalY();
  if (cx < -0.5 * camera.width || cx > 1.5 * camera.width ||
      cy < -0.5 * camera.height || cy > 1.5 * camera.height) {
    throw InputError(path, name + ": principal point (" + std::to_string(cx) +
                               ", " + std::to_string(cy) +
                               ") is far outside the " +
                               std::to_string(camera.width) + "x" +
                               std::to_string(camera.height) + " image");
  }
}

Json CameraToJson(const CameraIntrinsics& camera) {
  Json j;
  j["model"] = camera.info().name;
  j["width"] = camera.width;
  j["height"] = camera.height;
  j["params"] = camera.params;
  return j;
}

}  // namespace

void Rig::Check(const std::string& path) const {
  CheckCamera(color, path, "color");
  if (has_ir) CheckCamera(ir, path, "ir");
  const double qnorm = ir_from_color.rotation.norm();
  if (!std::isfinite(qnorm) || std::abs(qnorm - 1.0) > kRotationTolerance) {
    throw InputError(path, "ir_from_color.rotation is not a rotation");
  }
  if (!ir_from_color.translation.allFinite()) {
    throw InputError(path, "ir_from_color.translation is not finite");
  }
  if (!(depth_scale > 0) || !std::isfinite(depth_scale)) {
    throw InputError(path, "depth_scale must be positive, got " +
                               std::to_string(depth_scale));
  }
  if (stereo_baseline_m &&
      (!(*stereo_baseline_m > 0) || !std::isfinite(*stereo_baseline_m))) {
    throw InputError(path, "stereo_baseline_m must be positive, got " +
                               std::to_string(*stereo_baseline_m));
  }
  if (fps && (!(*fps > 0) || !std::isfinite(*fps))) {
    throw InputError(path, "fps must be positive, got " + std::to_string(*fps));
  }
}

Rig ParseRig(const std::string& json_text, const std::string& path) {
  const Json j = json_util::Parse(json_text, path);
  if (!j.is_object()) throw InputError(path, "rig.json must be a JSON object");
  Rig rig;
  rig.color =
      ParseCamera(json_util::Member(j, "color", path, ""), path, "color");
  if (j.contains("ir") && !j["ir"].is_null()) {
    rig.ir = ParseCamera(j["ir"], path, "ir");
    rig.has_ir = true;
  } else {
    rig.ir = rig.color;
    rig.has_ir = false;
  }
  if (j.contains("ir_from_color") && !j["ir_from_color"].is_null()) {
    const Json& e = j["ir_from_color"];
    const Eigen::Matrix3d r = json_util::Matrix3(
        json_util::Member(e, "rotation", path, "ir_from_color"), path,
        "ir_from_color.rotation");
    json_util::RequireRotation(r, kRotationTolerance, path,
                               "ir_from_color.rotation");
    const Eigen::Vector3d t = json_util::Vector3(
        json_util::Member(e, "translation", path, "ir_from_color"), path,
        "ir_from_color.translation");
    rig.ir_from_color = Rigid3d(r, t);
  }
  if (j.contains("depth_scale")) {
    rig.depth_scale = json_util::Number(j["depth_scale"], path, "depth_scale");
  }
  if (j.contains("stereo_baseline_m") && !j["stereo_baseline_m"].is_null()) {
    rig.stereo_baseline_m =
        json_util::Number(j["stereo_baseline_m"], path, "stereo_baseline_m");
  }
  if (j.contains("fps") && !j["fps"].is_null()) {
    rig.fps = json_util::Number(j["fps"], path, "fps");
  }
  rig.Check(path);
  return rig;
}

Rig ReadRig(const std::string& path) {
  return ParseRig(ReadFileToString(path), path);
}

std::string RigToJson(const Rig& rig) {
  Json j;
  j["color"] = CameraToJson(rig.color);
  if (rig.has_ir) j["ir"] = CameraToJson(rig.ir);
  const bool identity = rig.ir_from_color.rotation.coeffs() ==
                            Eigen::Quaterniond::Identity().coeffs() &&
                        rig.ir_from_color.translation.isZero(0.0);
  if (rig.has_ir || !identity) {
    Json e;
    e["rotation"] = json_util::ToJson(rig.ir_from_color.RotationMatrix());
    e["translation"] = json_util::ToJson(rig.ir_from_color.translation);
    j["ir_from_color"] = e;
  }
  j["depth_scale"] = rig.depth_scale;
  if (rig.stereo_baseline_m) j["stereo_baseline_m"] = *rig.stereo_baseline_m;
  if (rig.fps) j["fps"] = *rig.fps;
  return j.dump(2) + "\n";
}

void WriteRig(const std::string& path, const Rig& rig) {
  rig.Check(path);
  WriteStringAtomically(path, RigToJson(rig));
}

}  // namespace treemorph
