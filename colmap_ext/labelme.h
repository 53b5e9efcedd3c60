#pragma once

// LabelMe annotations of the row dataset contract: "trunk:<tree_id>"
// polygons (trunk band where the diameter is measured) and
// "ground:<tree_id>" shapes (frames used for the local ground). Points are in
// the OpenCV pixel convention, as LabelMe writes them.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace treemorph {

enum class AnnotationKind { kTrunk, kGround, kOther };

struct LabelMeShape {
  std::string label;  // as written, e.g. "trunk:T-07"
  AnnotationKind kind = AnnotationKind::kOther;
  std::string tree_id;                 // "T-07"; empty for kOther
  std::string shape_type = "polygon";  // "polygon", "rectangle", ...
  std::vector<Eigen::Vector2d> points;
  // Extra flags written by treemorph's tools (e.g. "proposal").
  bool is_proposal = false;
  // Optional LabelMe fields, kept so that a file round-trips.
  std::optional<int> group_id;
  std::string description;
};

struct LabelMeFile {
  std::string image_path;
  int image_width = 0;
  int image_height = 0;
  std::vector<LabelMeShape> shapes;
  // File-level LabelMe "flags" object as JSON text ("{}" when none).
  std::string flags_json = "{}";

  // Shapes of one kind, in file order.
  std::vector<const LabelMeShape*> ShapesOfKind(AnnotationKind kind) const;
};

// A point is inside a width x height image (OpenCV convention) when it lies
// in [-0.5, width - 0.5] x [-0.5, height - 0.5], i.e. on the image area
// including the outer half of the border pixels.
bool IsInsideImage(const Eigen::Vector2d& point, int width, int height);

// A tree id is free text without whitespace, 1-64 printable characters.
bool IsValidTreeId(const std::string& id);

// Parses and validates a LabelMe file. Throws InputError naming the file and
// the shape (index and label) for: malformed JSON, missing shapes /
// imageWidth / imageHeight, a trunk shape that is not a polygon or has fewer
// than 3 points, a point outside the image (IsInsideImage), a "trunk:" or
// "ground:" label with an empty or invalid tree id. "ground:" shapes may be
// of any type (polygon >= 3 points, rectangle = 2 corners, point = 1, ...).
// Shapes with labels that are neither trunk: nor ground: are kept as kOther.
// A shape flag {"proposal": true} sets is_proposal.
LabelMeFile ReadLabelMe(const std::string& path);
LabelMeFile ParseLabelMe(const std::string& json_text, const std::string& path);
std::string LabelMeToJson(const LabelMeFile& file);
void WriteLabelMe(const std::string& path, const LabelMeFile& file);  // atomic

}  // namespace treemorph
