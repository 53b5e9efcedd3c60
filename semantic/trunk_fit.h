#pragma once

// Per-frame trunk cylinder (Sec. "Trunk Cylinder", Eq. (4)).
//
// 1. Trunk points: the depth pixels inside the annotated polygon of frame c
//    (optionally only those whose 3D point also projects inside the
//    polygons of the neighbouring frames c-1 and c+1), back-projected into
//    the colour camera frame c. Normals from a local plane fit in the
//    organised depth image.
// 2. RANSAC (semantic/cylinder_ransac.h) with radius limits and an inlier
//    threshold of `inlier_sigmas` times the depth noise; with 2D constraints
//    a hypothesis must also project near both boundary lines (the paper's
//    "2D constraints integrated into the RANSAC scheme").
// 3. Ceres refinement of Eq. (4):
//      sum_p rho((e_d(X_p) / sigma_d)^2) / A
//        + sum_{a,b} sum_{q = q+, q-} d_px(q, l_cyl)^2 / (2 sigma_px^2),
//    with A = N / n_eff, where sigma_d is the depth noise at the trunk's
//    distance, N the number of depth points, n_eff their effective number
//    of independent measurements (depth_effective_samples), d_px the
//    distance in pixels of the observed segment's two Gauss-Legendre nodes
//    q+- to the projected cylinder boundary (= the mean squared distance of
//    the whole segment, CylinderBoundarySegmentCost in
//    trunk_cost_functions.h) and sigma_px = edge_sigma_px the standard
//    deviation of the segment's position at its middle. Both terms are
//    chi-squares (metres / metres, pixels / pixels): the depth counts as
//    n_eff measurements of sigma_d, each line as one position measurement
//    of sigma_px plus the direction its length supports (sqrt(12) sigma_px
//    / L), so a short segment no longer fixes the axis' tilt in depth.
//
// Camera frame: x right, y down, z forward; pixels in the OpenCV
// convention; metres.

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"
#include "semantic/cylinder_ransac.h"
#include "semantic/trunk_edges.h"

namespace treemorph {

enum class TrunkFitStatus {
  kOk,
  kTooFewPoints,      // too few valid depth pixels in the polygon
  kNoEdges,           // 2D constraints asked for, boundary lines not found
  kRansacFailed,      // no admissible cylinder / too few inliers
  kRadiusOutOfRange,  // the refined radius ended at a limit
  kRefineFailed,      // Ceres returned no usable solution
};
const char* TrunkFitStatusName(TrunkFitStatus status);  // "ok", "no_edges"...

// A neighbouring frame whose polygon also masks the trunk points.
struct TrunkNeighborMask {
  CameraIntrinsics camera;
  Rigid3d neighbor_from_frame;  // maps frame-c camera points into it
  std::vector<Eigen::Vector2d> polygon;
};

struct TrunkFrameInput {
  CameraIntrinsics camera;  // colour camera (OpenCV convention)
  cv::Mat depth_m;          // CV_32F metres, registered to colour, 0 = none
  cv::Mat color;            // CV_8UC3 BGR; only needed for 2D constraints
  std::vector<Eigen::Vector2d> polygon;      // trunk polygon, pixels
  std::vector<TrunkNeighborMask> neighbors;  // c-1, c+1 (optional)
};

struct TrunkFitOptions {
  // Eq. (4) with the boundary-line terms; false = depth only.
  bool use_2d_constraints = true;
  // Depth noise model: sigma_d(z) = max(min_depth_sigma_m,
  // depth_sigma_at_1m_m * z^2) (stereo noise grows with z^2). The defaults
  // describe a consumer stereo RGB-D camera (about 2 mm RMS at 1 m) with a
  // 1 mm floor for bark roughness and depth quantisation.
  double depth_sigma_at_1m_m = 0.002;
  double min_depth_sigma_m = 0.001;
  // RANSAC inlier threshold and refinement gate in sigmas.
  double inlier_sigmas = 3.0;
  // Depth pixels outside this range are ignored (metres).
  double min_depth_m = 0.1;
  double max_depth_m = 10.0;
  // Half size of the window of the normal plane fit (pixels) and the depth
  // jump (in sigmas) beyond which a neighbour belongs to another surface.
  int normal_half_window_px = 4;
  double normal_max_jump_sigmas = 10.0;
  // Effective number of independent depth measurements in the whole trunk
  // cloud. Depth errors of an RGB-D camera on a trunk are dominated by
  // errors shared by neighbouring pixels (overlapping stereo matching
  // windows and post-filters, depth-colour misregistration, foreground
  // fattening at the silhouette, multipath on bark), not by per-pixel
  // noise, so N pixels are weighted as n_eff measurements: each point
  // residual gets weight sqrt(n_eff / N) / sigma_d. With 2D constraints the
  // lines then fix the silhouette (axis direction, tangency) and the depth
  // essentially the range, as a silhouette-plus-range cylinder model should;
  // without them the weight cancels out.
  double depth_effective_samples = 4.0;
  // Standard deviation (pixels) of a boundary segment's position at its
  // middle (the 2D term's sigma_px).
  double edge_sigma_px = 1.0;
  // With 2D constraints, depth pixels closer to a boundary line than this
  // fraction of the trunk's image width are left out of the refinement:
  // near the silhouette the stereo matching window straddles trunk and
  // background (foreground fattening, flying pixels) and the surface is
  // seen at grazing incidence (beyond ~37 degrees at 0.2); the lines carry
  // the silhouette instead.
  double edge_margin_fraction = 0.2;
  // With 2D constraints, estimate the depth-to-colour registration offset
  // along the image rows (pixels) as a nuisance parameter (off by default:
  // with only the central depth pixels it trades off against the radius).
  bool estimate_registration_shift = false;
  // With 2D constraints, a boundary line is used only when it agrees with
  // the silhouette of the depth-only cylinder (the RANSAC cylinder refined
  // on the depth points alone): its direction within line_max_angle_deg of
  // that cylinder's projected boundary and the segment (its two Gauss
  // points, see CylinderBoundarySegmentCost) within line_max_offset_px of
  // it. A line that fails -- Canny picked a shadow, the ground line or a
  // background stem instead of the trunk side -- is left out and the depth
  // points carry that side. The angle test is insensitive to a
  // depth-colour misregistration (a shift); the offset bound is loose for
  // the same reason. 0 = no test.
  double line_max_angle_deg = 0.0;
  double line_max_offset_px = 0.0;
  // A RANSAC hypothesis must project within this angle (expressed in
  // pixels at the focal length) of both boundary lines; 0 = no gate.
  double ransac_line_gate_px = 0.0;
  int min_points = 50;
  int max_num_iterations = 100;
  CylinderRansacOptions ransac;  // radius limits, iterations, seed
  TrunkEdgeOptions edges;
  void Check() const;  // throws std::invalid_argument naming the field
};

struct TrunkFitResult {
  TrunkFitStatus status = TrunkFitStatus::kTooFewPoints;
  std::string message;  // detail for the status
  bool used_2d_constraints = false;
  Cylinder cylinder;  // camera frame c; point = inlier centroid's foot
  double diameter_m() const { return 2.0 * cylinder.radius; }
  // Height extent: inlier bounding box along the axis, relative to point.
  double axial_min_m = 0.0, axial_max_m = 0.0;
  double height_m() const { return axial_max_m - axial_min_m; }
  int num_points = 0;   // trunk points after masking
  int num_inliers = 0;  // within the inlier threshold after refinement
  int ransac_iterations = 0;
  // The two-oriented-point RANSAC found no cylinder, or one with too few
  // inliers, and the nine-point solver was used.
  bool ransac_nine_point_fallback = false;
  double rms_distance_m = 0.0;  // over the inliers
  double depth_sigma_m = 0.0;   // sigma_d used
  TrunkBoundaryLines lines;     // observed l_a (left), l_b (right)
  // Which observed lines passed the depth-silhouette test (line_max_*) and
  // entered the refinement.
  bool left_line_used = false, right_line_used = false;
  // Mean distance (pixels) of the observed segment ends to the projected
  // cylinder boundaries; negative when not available.
  double left_line_residual_px = -1.0;
  double right_line_residual_px = -1.0;
  double final_cost = 0.0;
  int num_refined_points = 0;  // depth points in the refinement
  // Diagnostics at the polygon's middle row: x of the polygon's left and
  // right silhouette and of the two boundary lines (pixels).
  double polygon_left_px = 0.0, polygon_right_px = 0.0;
  double line_left_px = 0.0, line_right_px = 0.0;
  double registration_shift_px = 0.0;  // estimated depth-colour offset
};

// Trunk points of a frame (step 1): camera-frame points and their pixels.
// Throws std::invalid_argument for an empty / non-CV_32F depth image, a size
// other than the camera's, a polygon with fewer than 3 points or with a
// point outside the image.
void ExtractTrunkPoints(const TrunkFrameInput& input,
                        const TrunkFitOptions& options,
                        std::vector<Eigen::Vector3d>* points,
                        std::vector<Eigen::Vector2i>* pixels);

// Unit normals (towards the camera) of organised depth pixels by a plane fit
// over the (2 h + 1)^2 window; zero where the fit is not possible.
std::vector<Eigen::Vector3d> EstimateDepthNormals(
    const cv::Mat& depth_m, const CameraIntrinsics& camera,
    const std::vector<Eigen::Vector2i>& pixels, int half_window_px,
    double max_jump_m);

// The cylinder's two projected boundaries as unit interpretation-plane
// normals (trunk_cost_functions.h); false when the camera is inside it.
bool ProjectedCylinderBoundaries(const Cylinder& cylinder,
                                 Eigen::Vector3d* n_plus,
                                 Eigen::Vector3d* n_minus);

// Unit interpretation-plane normal of an image line through two pixels,
// oriented so that pixel `inside` is on the positive side.
Eigen::Vector3d InterpretationPlaneNormal(const CameraIntrinsics& camera,
                                          const Eigen::Vector2d& p1,
                                          const Eigen::Vector2d& p2,
                                          const Eigen::Vector2d& inside);

// Steps 1-3. Never throws for a failed estimate (status says why); throws
// std::invalid_argument for invalid input (see ExtractTrunkPoints) or
// options.
TrunkFitResult FitTrunkFrame(const TrunkFrameInput& input,
                             const TrunkFitOptions& options);

}  // namespace treemorph
