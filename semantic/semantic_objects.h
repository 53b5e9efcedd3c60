#pragma once

// The semantic objects of one side (Sec. "Trunk Fitting and Local Ground
// Estimation"), as handed from the semantic stage to the merge stage
// (initial transformation, Eqs. (5)-(7); semantic BA, Eq. (9)) and to the
// morphology stage (Eq. (8)). Everything is in the side's own metric world
// frame (the frame of WORKSPACE/SIDE/metric), metres.
//
// File: WORKSPACE/SIDE/semantics.json, written atomically by
// WriteSideSemantics, read by ReadSideSemantics (InputError on a malformed
// file, naming it and the object).

#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

// Annotated depth points of one object seen in one frame, in that frame's
// colour camera coordinates (the ^c Xbar_p of Eq. (9)), subsampled.
struct ObjectObservation {
  std::string image_name;  // as in the COLMAP model, e.g. "000123.png"
  std::vector<Eigen::Vector3d> points_in_camera;
};

// One annotated frame's trunk fit (Eq. (4)), in the side's world frame.
struct TrunkFrameFit {
  std::string image_name;
  Cylinder cylinder;
  double height_min = 0, height_max = 0;  // inlier extent along the axis
  size_t num_inliers = 0;
  double rms_point_m = 0;
  std::string status = "ok";
};

struct TrunkObject {
  std::string tree_id;
  // The side's trunk: one cylinder from the frames of this side (axis unit,
  // pointing up, `point` on the axis at the measurement height when known).
  Cylinder cylinder;
  std::optional<double> measurement_height_m;  // above the local ground
  std::vector<TrunkFrameFit> frame_fits;
  std::vector<ObjectObservation> observations;
  std::string status = "ok";
};

struct GroundObject {
  std::string tree_id;
  Plane plane;       // normal up
  double t_s = 0.0;  // slab half-thickness of Eq. (9), phi_0
  std::vector<ObjectObservation> observations;
  std::string status = "ok";
};

// A trellis pole (post) found in the side's depth (beyond the paper; see
// semantic/trellis_pole.h). Poles carry no tree id: the two sides' poles are
// matched by position once the trunks have aligned them (align_sides).
struct PoleObject {
  std::string id;     // "P-01", ... in order along the row (this side only)
  Cylinder cylinder;  // axis up; point = axis foot of the inliers' centroid
  double height_min = 0, height_max = 0;  // inlier extent along the axis
  size_t num_inliers = 0;
  double rms_m = 0;    // RMS distance of the inliers from the surface
  double coverage = 0;  // share of the extent's height slabs with inliers
};

// The vertical plane of the trellis wires (beyond the paper; see
// semantic/trellis_plane.h): its tilt about the row axis observes the
// sides' relative roll.
struct TrellisPlaneObject {
  Plane plane;  // normal across the row (sign arbitrary)
  double tilt_sigma_rad = 0, yaw_sigma_rad = 0;
  int num_wire_points = 0;
  double rms_m = 0, along_span_m = 0, height_span_m = 0;
};

struct SideSemantics {
  std::string side;  // "front" / "back"
  std::vector<TrunkObject> trunks;
  std::vector<GroundObject> grounds;
  std::vector<PoleObject> poles;  // optional in the file ("poles")
  // Optional in the file ("trellis_plane"): absent when no plane was found.
  std::optional<TrellisPlaneObject> trellis_plane;

  const TrunkObject* FindTrunk(const std::string& tree_id) const;
  const GroundObject* FindGround(const std::string& tree_id) const;
};

SideSemantics ReadSideSemantics(const std::string& path);
// As above; a file of another side than `expected_side` ("front", "back")
// is an InputError naming the path and both sides.
SideSemantics ReadSideSemantics(const std::string& path,
                                 const std::string& expected_side);
void WriteSideSemantics(const std::string& path, const SideSemantics& s);
SideSemantics ParseSideSemantics(const std::string& json_text,
                                 const std::string& path);
std::string SideSemanticsToJson(const SideSemantics& s);

}  // namespace treemorph
