#pragma once

// ground_truth.json of the row dataset contract (optional file). Fields a
// dataset does not know are std::nullopt and are left out when written.

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

struct GroundTruthTrunk {
  // World frame; axis is unit length and points up (away from the soil).
  Eigen::Vector3d base = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  // False when the file gives trunk measurements without base / axis (e.g.
  // caliper values of a real row); base and axis are then not written.
  bool has_geometry = true;
  std::optional<double> diameter_m;
  std::optional<double> measurement_height_m;
};

struct GroundTruthTree {
  std::string id;
  std::optional<GroundTruthTrunk> trunk;
  std::optional<double> height_m;
  std::optional<double> canopy_volume_m3;
  std::optional<double> canopy_convex_hull_volume_m3;
  std::optional<Plane> ground;
  // Any other per-tree fields of the file, kept verbatim (JSON text), so that
  // generators can add details without breaking readers: a JSON object (or
  // empty) holding the fields not modelled above, nested objects included
  // partially, e.g. {"species": "apple", "canopy": {"width_m": 1.2}}. The
  // writer merges it into the tree's object (modelled fields win).
  std::string extra_json;
};

struct GroundTruthCamera {
  std::string frame;  // file stem
  Rigid3d world_from_camera;
};

struct GroundTruth {
  std::string world = "row frame: x along the row, z up";
  std::vector<GroundTruthTree> trees;
  // "front" / "back" -> poses in frame order.
  std::map<std::string, std::vector<GroundTruthCamera>> cameras;
  std::string extra_json;  // other top-level fields, verbatim (JSON object)

  const GroundTruthTree* FindTree(const std::string& id) const;
};

// Reads and validates ground_truth.json. Throws InputError naming the file and
// the field for: malformed JSON, a missing or invalid tree id, duplicate tree
// ids, a rotation that is not orthonormal with det 1 (1e-6), a trunk axis or
// ground normal whose length differs from 1 by more than 1e-3 (smaller
// deviations are normalised), non-positive sizes, unknown camera sides
// (only "front" / "back"), duplicate camera frames.
GroundTruth ReadGroundTruth(const std::string& path);
GroundTruth ParseGroundTruth(const std::string& json_text,
                             const std::string& path);
std::string GroundTruthToJson(const GroundTruth& gt);
void WriteGroundTruth(const std::string& path,
                      const GroundTruth& gt);  // atomic

}  // namespace treemorph
