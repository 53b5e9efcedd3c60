#pragma once

// LabelMe annotations of the row dataset contract: "trunk:<tree_id>"
// polygons (trunk band where the diameter is measured) and
// "ground:<tree_id>" shapes (frames used for the local ground). Points are in
// the OpenCV pixel convention, as LabelMe writes them.

#include <Eigen/Core>
#include <string>
#include <vector>

namespace treemorph {

enum class AnnotationKind { kTrunk, kGround, kOther };

struct LabelMeShape {
  std::string label;        // as written, e.g. "trunk:T-07"
  AnnotationKind kind = AnnotationKind::kOther;
  std::string tree_id;      // "T-07"; empty for kOther
  std::string shape_type;   // "polygon", "rectangle", ...
  std::vector<Eigen::Vector2d> points;
  // Extra flags written by treemorph's tools (e.g. "proposal").
  bool is_proposal = false;
};

struct LabelMeFile {
  std::string image_path;
  int image_width = 0;
  int image_height = 0;
  std::vector<LabelMeShape> shapes;
};

// A tree id is free text without whitespace, 1-64 printable characters.
bool IsValidTreeId(const std::string& id);

// Parses and validates a LabelMe file. Throws InputError naming the file and
// the shape for: malformed JSON, missing fields, a trunk polygon with fewer
// than 3 points, a point outside the image, an invalid tree id. Shapes with
// labels that are neither trunk: nor ground: are kept as kOther.
LabelMeFile ReadLabelMe(const std::string& path);
LabelMeFile ParseLabelMe(const std::string& json_text, const std::string& path);
std::string LabelMeToJson(const LabelMeFile& file);
void WriteLabelMe(const std::string& path, const LabelMeFile& file);  // atomic

}  // namespace treemorph
