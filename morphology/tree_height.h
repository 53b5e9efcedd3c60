#pragma once

// Tree height (Sec. "Tree Height"): "A bounding box for each tree is then
// created to enclose its alpha shape from the local ground plane to the top.
// The tree height is thus obtained as the height of the bounding box."
// Here: the box is aligned with the local ground plane (its normal is "up"),
// so the height is the largest signed distance of the alpha shape's points
// (the vertices of its interior cells) to the local ground plane.
//
// A height is only meaningful when the top was seen. Two tools flag trees
// whose top was never observed (instead of reporting a height that is too
// low):
//  * a visibility predicate (e.g. FrustumVisibility from the cameras): the
//    top is observed iff the point `top_clearance_m` above the highest point
//    projects inside some image (with a border margin) -- had the tree been
//    taller there, a camera would have seen it;
//  * per-point flags "observed near the top border of every image that saw
//    it" (TopObservedFromBorderFlags), when the caller has them.
// And the observed share of the canopy: the fraction of the area of the
// canopy's convex-hull surface whose samples are visible (inside an image and
// facing the camera) from at least one camera. Occlusion is not modelled
// (the hull is the canopy's outer envelope).
//
// Frames: world (merged) frame, metres; cameras cam_from_world with the
// OpenCV pixel convention (top-left pixel centre at (0, 0)).

#include <Eigen/Core>
#include <functional>
#include <optional>
#include <vector>

#include "colmap_ext/geometry.h"
#include "morphology/alpha_shape.h"

namespace treemorph {

struct TreeHeightOptions {
  // 100 = the paper's maximum; e.g. 99.9 ignores a single stray point (the
  // height is then that percentile of the shape points' heights).
  double top_percentile = 100.0;
  void Check() const;  // std::invalid_argument naming the field
};

struct TreeHeight {
  double height_m = 0;
  Eigen::Vector3d top_point = Eigen::Vector3d::Zero();  // highest point used
  size_t num_points = 0;
};

// nullopt for an empty point set.
std::optional<TreeHeight> MeasureTreeHeight(
    const std::vector<Eigen::Vector3d>& shape_points, const Plane& ground,
    const TreeHeightOptions& options = {});

// A pinhole view (OpenCV pixel convention) for the visibility rules.
struct ViewCamera {
  Rigid3d cam_from_world;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
};

struct VisibilityOptions {
  double border_px = 4.0;  // a projection this close to an edge is out
  double min_depth_m = 0.1;
  double max_depth_m = 12.0;  // the depth sensor's useful range
  double top_clearance_m = 0.05;
  double sample_spacing_m = 0.05;  // hull surface sampling
  void Check() const;
};

// visible(x, n): x is seen by some camera; n = outward surface normal, or
// zero to skip the facing test.
using VisibilityPredicate =
    std::function<bool(const Eigen::Vector3d& x, const Eigen::Vector3d& n)>;

// x projects inside some camera's image (border margin), at a depth in
// [min_depth_m, max_depth_m], and (n != 0) the surface faces the camera.
VisibilityPredicate FrustumVisibility(std::vector<ViewCamera> cameras,
                                      const VisibilityOptions& options);

// The top is observed iff visible(top + top_clearance_m * up, 0).
bool TopObserved(const Eigen::Vector3d& top_point, const Eigen::Vector3d& up,
                 const VisibilityPredicate& visible,
                 const VisibilityOptions& options);

// Flags-based rule: the points within `band_m` of the highest height; the
// top counts as not observed when at least half of them are flagged
// "near the top image border in every view that saw them".
bool TopObservedFromBorderFlags(const std::vector<double>& heights,
                                const std::vector<bool>& near_top_border,
                                double band_m = 0.02);

// Area-weighted share of `hull`'s surface visible from some camera: each
// triangle is split into sub-triangles of edge <= sample_spacing_m, whose
// centroids are tested with the triangle's outward normal.
double ObservedSurfaceShare(const TriangleMesh& hull,
                            const VisibilityPredicate& visible,
                            const VisibilityOptions& options);

}  // namespace treemorph
