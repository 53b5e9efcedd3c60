#pragma once

// Result files of the morphology stage (documented in docs/results.md):
//  * measurements.csv: header
//      tree_id,trunk_diameter_m,tree_height_m,canopy_volume_alpha_m3,
//      canopy_volume_convex_hull_m3,canopy_volume_cylinder_m3,alpha_m,status
//    followed by these extra columns:
//      canopy_width_along_m,canopy_width_across_m,canopy_base_height_m,
//      observed_canopy_share,top_observed,trunk_diameter_front_m,
//      trunk_diameter_back_m,num_points,num_canopy_points
//    one row per tree in input order; a value that was not measured is
//    EMPTY (never 0); `alpha_m` is the alpha RADIUS in metres (CGAL's alpha
//    is its square); top_observed is 1/0/empty; numbers with up to 9
//    significant digits.
//  * measurements.json: {"alpha_convention": ..., "trees": [...]} with the
//    same values (null when not measured) plus the details (trunk axis and
//    point, trunk base, local ground plane, track direction, pole, canopy
//    base, cylinder model, alpha topology, the volume-vs-alpha curve, point
//    counts).
//  * trees/<tree_id>_alpha.ply, trees/<tree_id>_hull.ply: the boundary
//    meshes (outward), for trees that have them.
//  * merged_cloud.ply: the merged coloured cloud with the per-point
//    segmentation label ("tree": tree index, -1 unassigned, -2 ground,
//    -3 pole, -4 small component).
// Every file is written atomically.

#include <string>

#include "morphology/measure_trees.h"

namespace treemorph {

std::string MeasurementsCsv(const std::vector<TreeMeasurement>& trees);
std::string MeasurementsJson(const RowMeasurement& row);

// Writes all of the above into `folder` (created if missing); returns the
// list of written files.
std::vector<std::string> WriteMorphologyOutputs(const std::string& folder,
                                                const PointCloud& cloud,
                                                const RowMeasurement& row);

}  // namespace treemorph
