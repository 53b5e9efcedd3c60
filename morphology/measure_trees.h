#pragma once

// The per-tree morphology of a merged row (Sec. "Measuring Tree Morphology"):
// segmentation (segmentation.h), then for each tree its canopy (the points
// above the canopy base), the alpha shape of the canopy and its volume at the
// fixed or automatic radius, the convex hull, the cylinder model, the
// volume-vs-alpha-radius curve, the canopy widths, the tree height from the
// alpha shape (tree_height.h) and, with cameras, the observed canopy share
// and whether the top was seen. The trunk diameter of Eq. (8) is not computed
// here: it comes with the tree (TreeInput), measured by the trunk fitting.
//
// Failures are per tree: a tree without a ground, with too few points or a
// flat canopy gets a status reason and empty values; the others are measured.
//
// Volumes are of the CANOPY (points above the canopy base): the trunk below
// the crown is not canopy (the synthetic ground truth's canopy volume is the
// crown's solid, its hull that of the foliage). Height uses the same alpha
// shape (its top is in the crown).

#include <optional>
#include <string>
#include <vector>

#include "morphology/alpha_shape.h"
#include "morphology/canopy_volume.h"
#include "morphology/segmentation.h"
#include "morphology/tree_height.h"

namespace treemorph {

struct TreeInput {
  TreeSeed seed;
  // Canopy base above the local ground; nullopt = DetectCanopyBase.
  std::optional<double> canopy_base_height_m;
  // Eq. (8) results carried into the outputs (both sides, and each alone).
  std::optional<double> trunk_diameter_m;
  std::optional<double> trunk_diameter_front_m;
  std::optional<double> trunk_diameter_back_m;
  // Each side's own local ground (trees.json "ground_front"/"ground_back"),
  // for MeasureTree's registration of the sides at the ground.
  std::optional<Plane> ground_front, ground_back;
  // Grounds of the file left out as more than 60 degrees from the trunk
  // axis ("ground", "ground_front", "ground_back"; ReadTreeInputs).
  std::vector<std::string> rejected_grounds;
};

enum class SideRegistration { kNone, kGround, kCrown };
// "none", "ground", "crown"; std::invalid_argument otherwise.
SideRegistration SideRegistrationFromName(const std::string& name);

struct MeasureOptions {
  SegmentationOptions segmentation;
  CanopyBaseOptions canopy_base;
  AlphaSelectionOptions alpha;  // fixed_radius_m > 0: fixed (paper: 0.8 m)
  TreeHeightOptions height;
  CanopyWidthOptions width;
  VisibilityOptions visibility;
  // > 0: the canopy's points are replaced by their neighbourhood means
  // within this radius (morphology/surface_smoothing.h) before the widths,
  // the cylinder model, the hull, the alpha shape and the height.
  // 0 (the default) = the points as fused: with the ground-truth poses the
  // foliage's hull is within 1 % of the truth unsmoothed (default rows,
  // seeds 1 and 2) and 3 cm of smoothing takes it 5-8 % below; what the
  // smoothing used to remove was wood and specks (canopy_foliage_only) and
  // the sides' misregistration, which it only hid (see surface_smoothing.h).
  double surface_smoothing_radius_m = 0.0;
  // With the points' colours: the canopy's volumes, widths and height are
  // of its foliage-coloured points (CanopyBaseOptions' excess-green test),
  // when the tree has any foliage colour (the canopy base's tree share).
  // Bare wood outside the leaves (scaffold branches below and between
  // them) is not canopy: the hull of the foliage is (the synthetic
  // ground truth's hull is of the leaf vertices). Without colours, or on a
  // leafless-coloured tree, every canopy point counts.
  bool canopy_foliage_only = true;
  // ... and its foliage components (26-connected voxels of the
  // segmentation's component_voxel_m) of fewer points than this are specks
  // (a leaf-coloured mixed pixel on a branch), not canopy. At the fused
  // cloud's 2 cm voxel a single leaf is a few points. <= 1 keeps all.
  int min_foliage_component_points = 5;
  // > 0: one point per voxel of this edge (the first in input order) before
  // the alpha shape. The subsample lies inside the full cloud's hull, so
  // volumes can only drop, by at most about (hull area x voxel edge); at
  // 1 cm on a 1 m^3 crown (area ~5 m^2) that is < 5% and in practice much
  // less (the extreme points of each boundary voxel stay). 0 = all points.
  double voxel_subsample_m = 0.0;
  size_t min_canopy_points = 50;
  // MeasureTree's registration of the two sides along the ground normal
  // (needs a cloud with sides): none; ground (each side's local ground onto
  // the mean ground where the trunk axis meets them; needs both sides'
  // grounds); crown (the offset of the crown's top surface that both sides
  // see, CrownSideOffset, split evenly). An offset larger than
  // max_side_offset_m is taken for a wrong estimate and left alone.
  SideRegistration side_registration = SideRegistration::kGround;
  double max_side_offset_m = 0.15;
  double crown_cell_m = 0.05;     // CrownSideOffset's cell
  int crown_min_cells = 20;       // ... and its minimum of common cells
  bool compute_curve = true;
  bool keep_meshes = true;  // alpha/hull meshes in the result (for PLY)
  void Check() const;       // std::invalid_argument naming the field
};

struct TreeMeasurement {
  std::string tree_id;
  std::string status = "ok";  // "ok" or a short reason
  // The contract columns (empty when not measured).
  std::optional<double> trunk_diameter_m;
  std::optional<double> tree_height_m;
  std::optional<double> canopy_volume_alpha_m3;
  std::optional<double> canopy_volume_convex_hull_m3;
  std::optional<double> canopy_volume_cylinder_m3;
  std::optional<double> alpha_m;  // alpha RADIUS (CGAL alpha = alpha_m^2)
  // Extra columns.
  std::optional<double> canopy_width_along_m;
  std::optional<double> canopy_width_across_m;
  std::optional<double> canopy_base_height_m;
  std::optional<double> observed_canopy_share;
  std::optional<bool> top_observed;
  std::optional<double> trunk_diameter_front_m;
  std::optional<double> trunk_diameter_back_m;
  // Distance of the trunk base along the row from the first trunk (m), the
  // row oriented from the first tree id to the last: how a user matches
  // trees numbered by a detector to a field map.
  std::optional<double> along_row_m;
  // The back side's height above the front's, along the ground normal, as
  // side_registration estimated it (ground: where the trunk axis meets the
  // back's ground minus where it meets the front's; crown: CrownSideOffset),
  // and whether the sides were moved by it (see MeasureTree).
  std::optional<double> side_offset_m;
  bool sides_registered = false;
  std::string alpha_selection;  // "fixed", "automatic", or the failure
  // Details (JSON).
  TreeSeed seed;
  Eigen::Vector3d base = Eigen::Vector3d::Zero();
  Eigen::Vector3d along = Eigen::Vector3d::UnitX();
  std::optional<CylinderModel> cylinder;
  std::optional<AlphaShapeTopology> topology;
  std::vector<AlphaCurvePoint> curve;
  std::optional<Pole> pole;
  bool pole_detected = false;
  size_t num_points = 0;         // segmented tree
  size_t num_canopy_points = 0;  // above the canopy base (before subsample)
  size_t num_wood_points = 0;    // ... of them left out as not foliage
  size_t num_isolated_foliage_points = 0;  // ... and as foliage specks
  size_t num_alpha_input_points = 0;  // after the subsample
  size_t num_pole_points = 0;
  size_t num_small_component_points = 0;
  double seconds = 0;
  TriangleMesh alpha_mesh, hull_mesh;
};

struct RowMeasurement {
  Segmentation segmentation;
  std::vector<TreeMeasurement> trees;  // in the input order
};

// `visible` (optional): a visibility predicate for the observed share and the
// top check (e.g. FrustumVisibility of the row's cameras); without it both
// stay empty and no tree is flagged.
RowMeasurement MeasureTrees(const PointCloud& cloud,
                            const std::vector<TreeInput>& trees,
                            const MeasureOptions& options = {},
                            const VisibilityPredicate* visible = nullptr);

// The per-tree part alone, on the points of one segmented tree.
// `colors` (optional, one per point): the canopy base's foliage test.
// `sides` (optional, one per point: 0 front, 1 back, -1 unknown): the
// sides are first registered along the ground normal (side_registration):
// at the ground, each side's points moved so that its ground meets the
// trunk axis where the mean ground does; or at the crown, each side moved
// by half the crown offset. The two sides' frames agree only to a few
// centimetres vertically (Eq. (9) lets them slide along the trunks inside
// the slab phi_0; default-s2: the back's grounds 3.5-6.0 cm above the
// front's), so the crown's halves did not meet and the top of one side
// over the mean of the two grounds was off by half that offset
// (default-s2: heights +2.3 cm on average).
TreeMeasurement MeasureTree(
    const std::vector<Eigen::Vector3d>& tree_points, const TreeInput& tree,
    const Plane& ground, const Eigen::Vector3d& along,
    const MeasureOptions& options, const VisibilityPredicate* visible = nullptr,
    const std::vector<std::array<uint8_t, 3>>* colors = nullptr,
    const std::vector<int8_t>* sides = nullptr);

// The height of the back side's crown above the front's, along `up`, from
// the top surface both sides see: the canopy points (with their sides: 0
// front, 1 back) binned in cells of cell_m in the plane normal to `up`;
// per cell each side's highest point; over the cells both sides reach whose
// top lies in the upper half of the crown (between the lowest canopy point
// and the highest cell top), the median of back minus front. nullopt with
// fewer than min_cells such cells.
std::optional<double> CrownSideOffset(
    const std::vector<Eigen::Vector3d>& canopy,
    const std::vector<int8_t>& sides, const Eigen::Vector3d& up,
    double cell_m, int min_cells);

// One point per voxel (first in order), as MeasureOptions::voxel_subsample_m.
std::vector<Eigen::Vector3d> VoxelSubsample(
    const std::vector<Eigen::Vector3d>& points, double voxel_m);

}  // namespace treemorph
