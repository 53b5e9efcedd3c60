#pragma once

// The per-tree input of `treemorph measure_trees` (trees.json): what the
// merge stage knows about each tree, in the merged frame (metres).
//
// {
//   "frame": "merged",                      (optional, free text)
//   "trees": [
//     {"id": "T-01",                        (required, unique, no spaces)
//      "trunk": {"point": [x, y, z],        (required: a point on the axis)
//                "axis": [ax, ay, az],      (optional, default [0, 0, 1];
//                                            normalised, pointing up)
//                "radius_m": 0.03,          (optional, > 0)
//                "diameter_m": 0.061,       (optional: Eq. (8), both sides)
//                "diameter_front_m": 0.062, (optional: front side alone)
//                "diameter_back_m": 0.060}, (optional: back side alone)
//      "ground": {"point": [x, y, z], "normal": [nx, ny, nz]},
//                                           (optional; normal flipped up if
//                                            it points against the trunk
//                                            axis; absent -> "no_ground")
//      "ground_front": {...}, "ground_back": {...},
//                                           (optional, as "ground": each
//                                            side's own local ground; with
//                                            both and a cloud with sides,
//                                            the sides are registered at
//                                            the ground before measuring)
//      "pole": {"point": [x, y, z], "axis": [0, 0, 1], "radius_m": 0.04},
//                                           (optional; absent -> detected)
//      "canopy_base_height_m": 0.7}         (optional; absent -> detected)
//   ]
// }
// Every malformed field is an InputError naming the file, the tree and the
// field.

#include <string>
#include <vector>

#include "morphology/measure_trees.h"

namespace treemorph {

std::vector<TreeInput> ParseTreeInputs(const std::string& json_text,
                                       const std::string& path);
std::vector<TreeInput> ReadTreeInputs(const std::string& path);
std::string TreeInputsToJson(const std::vector<TreeInput>& trees);

}  // namespace treemorph
