#pragma once

// Hand annotations cross-checked by the automatic trunk detections
// (annotations mode "both"; beyond the paper). Each side's annotated trunks
// (a point on each tree id's axis, from extract_semantics) are put on the
// nearest detected stem of the side (semantic/trunk_detection.h) within
// match_m across up; the two sides' detections are matched along the row
// (semantic/trunk_association.h). Reported, never silently accepted:
//   id_on_different_trunks  a tree id whose front and back trunks are not
//                           the pair the detections match;
//   one_side_only           a tree annotated on one side while the other
//                           side sees its trunk;
//   unannotated_trunk       a detected trunk no tree id annotates;
//   no_trunk_detected       an annotated trunk where nothing was detected;
//   post_annotated          an annotated trunk that the detector took for
//                           a post;
//   no_association          the detections could not be matched (the ids
//                           are then not cross-checked).

#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "semantic/trunk_association.h"
#include "semantic/trunk_detection.h"

namespace treemorph {

struct AnnotationFinding {
  std::string kind;
  std::string side;     // "front", "back" or "" (both)
  std::string tree_id;  // "" for an unannotated trunk
  std::string message;
};

struct AnnotationCheckInput {
  SideTrunkDetections detections[2];  // front, back
  // Tree id -> a point on its annotated trunk's axis, per side.
  std::map<std::string, Eigen::Vector3d> annotated[2];
};

// Throws std::invalid_argument when match_m is not positive.
std::vector<AnnotationFinding> CheckAnnotations(
    const AnnotationCheckInput& input, double match_m = 0.15,
    const TrunkAssociationOptions& association = {});

}  // namespace treemorph
