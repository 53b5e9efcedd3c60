#pragma once

// Front-vs-back trunk alignment at the measurement height (alignment.json,
// Sec. "Semantic Bundle Adjustment": "two halves of a trunk from both sides
// should be well-aligned").
//
// Definition (both sides' objects in one frame, metres):
//   For side S with trunk axis line L_S (point p_S, unit axis a_S oriented
//   by the ground normal when it has one) and local ground plane G_S, the
//   measurement point is M_S = B_S + h a_S, where B_S = L_S intersected with
//   G_S (the trunk base) and h the measurement height along the axis (the
//   dataset contract's definition). When side S has no ground, the other
//   side's ground is used; with no ground at all, M_S = p_S.
//   The misalignment is symmetric:
//     d = 0.5 * (dist(M_F, L_B) + dist(M_B, L_F)),
//   the mean perpendicular distance of each side's measurement point from
//   the other side's axis line. It is 0 iff the two axis lines meet the
//   measurement height at the same place (up to the along-axis offset,
//   which is the ground's business and is reported as ground_offset_m).

#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "semantic/semantic_objects.h"

namespace treemorph {

// Point of the trunk axis at `height_m` above `ground` (along the axis).
// Without a ground (or an axis parallel to it) returns cylinder.point.
Eigen::Vector3d TrunkPointAtHeight(const Cylinder& cylinder,
                                   const Plane* ground, double height_m);

// Perpendicular distance of x from the line through c.point along c.axis.
double DistanceToAxis(const Cylinder& c, const Eigen::Vector3d& x);

struct TrunkAlignment {
  std::string tree_id;
  double measurement_height_m = 0;
  double distance_m = 0;       // the symmetric d above
  double front_to_back_m = 0;  // dist(M_F, L_B)
  double back_to_front_m = 0;  // dist(M_B, L_F)
  double axis_angle_deg = 0;   // angle between the two axes
  double ground_offset_m =
      -1;  // |n_F . (O_B - O_F)| of the two grounds; -1 if not both
};

TrunkAlignment ComputeTrunkAlignment(const std::string& tree_id,
                                     const Cylinder& front_trunk,
                                     const Plane* front_ground,
                                     const Cylinder& back_trunk,
                                     const Plane* back_ground, double height_m);

// Every tree with an "ok" trunk on both sides; both sides' objects must be
// in the same frame. The height is the front trunk's measurement height,
// else the back's, else default_height_m.
std::vector<TrunkAlignment> ComputeRowAlignment(const SideSemantics& front,
                                                const SideSemantics& back,
                                                double default_height_m = 0.3);

struct AlignmentSummary {
  size_t num_trees = 0;
  double mean_m = 0, max_m = 0, rms_m = 0;
};
AlignmentSummary Summarize(const std::vector<TrunkAlignment>& a);

// Absolute trajectory error of camera centres: the RMS (and max) of
// |T est_i - truth_i| after the rigid transform T (no scale) that best
// aligns `estimated` onto `truth` in the least-squares sense (Kabsch).
// The two lists correspond by index and must have the same size (>= 3).
struct TrajectoryError {
  double rms_m = 0, max_m = 0;
  Rigid3d truth_from_estimated;
};
TrajectoryError ComputeTrajectoryError(
    const std::vector<Eigen::Vector3d>& estimated,
    const std::vector<Eigen::Vector3d>& truth);

}  // namespace treemorph
