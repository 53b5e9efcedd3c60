#include "colmap_ext/labelme.h"

#include <cctype>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"

namespace treemorph {
namespace {

using json_util::Json;

constexpr char kTrunkPrefix[] = "trunk:";
constexpr char kGroundPrefix[] = "ground:";

bool StartsWith(const std::string& s, const std::string& prefix) {
  return s.compare(0, prefix.size(), prefix) == 0;
}

// Minimum / exact point counts of LabelMe's shape types.
void CheckPointCount(const LabelMeShape& shape, const std::string& path,
                     const std::string& where) {
  const size_t n = shape.points.size();
  const std::string& type = shape.shape_type;
  auto fail = [&](const std::string& need) {
    throw InputError(path, where + ": " + type + " needs " + need + ", got " +
                               std::to_string(n));
  };
  if (type == "polygon") {
    if (n < 3) fail("at least 3 points");
  } else if (type == "rectangle" || type == "circle" || type == "line") {
    if (n != 2) fail("2 points");
  } else if (type == "point") {
    if (n != 1) fail("1 point");
  } else if (type == "linestrip") {
    if (n < 2) fail("at least 2 points");
  } else if (n == 0) {
    fail("at least 1 point");
  }
}

}  // namespace

bool IsValidTreeId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (const char c : id) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x21 || u > 0x7e) return false;  // printable, not a space
  }
  return true;
}

bool IsInsideImage(const Eigen::Vector2d& point, int width, int height) {
  constexpr double kEps = 1e-9;
  return point.x() >= -0.5 - kEps && point.x() <= width - 0.5 + kEps &&
         point.y() >= -0.5 - kEps && point.y() <= height - 0.5 + kEps;
}

std::vector<const LabelMeShape*> LabelMeFile::ShapesOfKind(
    AnnotationKind kind) const {
  std::vector<const LabelMeShape*> out;
  for (const auto& s : shapes) {
    if (s.kind == kind) out.push_back(&s);
  }
  return out;
}

LabelMeFile ParseLabelMe(const std::string& json_text,
                         const std::string& path) {
  const Json j = json_util::Parse(json_text, path);
  if (!j.is_object()) throw InputError(path, "LabelMe file must be an object");
  LabelMeFile file;
  file.image_width = json_util::Integer(
      json_util::Member(j, "imageWidth", path, ""), path, "imageWidth");
  file.image_height = json_util::Integer(
      json_util::Member(j, "imageHeight", path, ""), path, "imageHeight");
  if (file.image_width <= 0 || file.image_height <= 0) {
    throw InputError(path, "imageWidth and imageHeight must be positive, got " +
                               std::to_string(file.image_width) + "x" +
                               std::to_string(file.image_height));
  }
  if (j.contains("imagePath") && !j["imagePath"].is_null()) {
    file.image_path = json_util::String(j["imagePath"], path, "imagePath");
  }
  if (j.contains("flags") && j["flags"].is_object()) {
    file.flags_json = j["flags"].dump();
  }
  const Json& shapes = json_util::Member(j, "shapes", path, "");
  if (!shapes.is_array()) throw InputError(path, "shapes must be an array");
  for (size_t i = 0; i < shapes.size(); ++i) {
    const Json& js = shapes[i];
    std::string where = "shape " + std::to_string(i);
    const std::string ctx = "shapes[" + std::to_string(i) + "]";
    LabelMeShape shape;
    shape.label = json_util::String(json_util::Member(js, "label", path, ctx),
                                    path, ctx + ".label");
    where += " (\"" + shape.label + "\")";
    shape.shape_type = "polygon";  // LabelMe's default
    if (js.contains("shape_type") && !js["shape_type"].is_null()) {
      shape.shape_type =
          json_util::String(js["shape_type"], path, ctx + ".shape_type");
    }
    const Json& points = json_util::Member(js, "points", path, ctx);
    if (!points.is_array()) {
      throw InputError(path, where + ": points must be an array");
    }
    for (size_t k = 0; k < points.size(); ++k) {
      const std::string pctx = where + ": point " + std::to_string(k);
      if (!points[k].is_array() || points[k].size() != 2) {
        throw InputError(path, pctx + " must be [x, y]");
      }
      const Eigen::Vector2d p(json_util::Number(points[k][0], path, pctx),
                              json_util::Number(points[k][1], path, pctx));
      if (!IsInsideImage(p, file.image_width, file.image_height)) {
        throw InputError(path,
                         pctx + " (" + std::to_string(p.x()) + ", " +
                             std::to_string(p.y()) + ") is outside the " +
                             std::to_string(file.image_width) + "x" +
                             std::to_string(file.image_height) +
                             " image (allowed: [-0.5, w-0.5] x [-0.5, h-0.5])");
      }
      shape.points.push_back(p);
    }
    if (js.contains("group_id") && !js["group_id"].is_null()) {
      shape.group_id =
          json_util::Integer(js["group_id"], path, ctx + ".group_id");
    }
    if (js.contains("description") && js["description"].is_string()) {
      shape.description = js["description"].get<std::string>();
    }
    if (js.contains("flags") && js["flags"].is_object()) {
      const Json& flags = js["flags"];
      const auto it = flags.find("proposal");
      shape.is_proposal =
          it != flags.end() && it->is_boolean() && it->get<bool>();
    }
    if (StartsWith(shape.label, kTrunkPrefix)) {
      shape.kind = AnnotationKind::kTrunk;
      shape.tree_id = shape.label.substr(sizeof(kTrunkPrefix) - 1);
    } else if (StartsWith(shape.label, kGroundPrefix)) {
      shape.kind = AnnotationKind::kGround;
      shape.tree_id = shape.label.substr(sizeof(kGroundPrefix) - 1);
    }
    if (shape.kind != AnnotationKind::kOther) {
      if (shape.tree_id.empty()) {
        throw InputError(path, where + ": empty tree id");
      }
      if (!IsValidTreeId(shape.tree_id)) {
        throw InputError(path, where + ": invalid tree id \"" + shape.tree_id +
                                   "\" (1-64 printable characters, no "
                                   "spaces)");
      }
      if (shape.kind == AnnotationKind::kTrunk &&
          shape.shape_type != "polygon") {
        throw InputError(path, where +
                                   ": a trunk shape must be a polygon, "
                                   "got " +
                                   shape.shape_type);
      }
      CheckPointCount(shape, path, where);
    }
    file.shapes.push_back(std::move(shape));
  }
  return file;
}

LabelMeFile ReadLabelMe(const std::string& path) {
  return ParseLabelMe(ReadFileToString(path), path);
}

std::string LabelMeToJson(const LabelMeFile& file) {
  Json j;
  j["version"] = "5.3.1";
  j["flags"] = Json::parse(file.flags_json.empty() ? "{}" : file.flags_json);
  j["shapes"] = Json::array();
  for (const auto& shape : file.shapes) {
    Json s;
    std::string label = shape.label;
    if (label.empty() && shape.kind == AnnotationKind::kTrunk) {
      label = kTrunkPrefix + shape.tree_id;
    } else if (label.empty() && shape.kind == AnnotationKind::kGround) {
      label = kGroundPrefix + shape.tree_id;
    }
    s["label"] = label;
    Json points = Json::array();
    for (const auto& p : shape.points) points.push_back({p.x(), p.y()});
    s["points"] = points;
    s["group_id"] = shape.group_id ? Json(*shape.group_id) : Json(nullptr);
    if (!shape.description.empty()) s["description"] = shape.description;
    s["shape_type"] = shape.shape_type.empty() ? "polygon" : shape.shape_type;
    s["flags"] = Json::object();
    if (shape.is_proposal) s["flags"]["proposal"] = true;
    j["shapes"].push_back(s);
  }
  j["imagePath"] = file.image_path;
  j["imageData"] = nullptr;
  j["imageHeight"] = file.image_height;
  j["imageWidth"] = file.image_width;
  return j.dump(1) + "\n";
}

void WriteLabelMe(const std::string& path, const LabelMeFile& file) {
  const std::string text = LabelMeToJson(file);
  ParseLabelMe(text, path);  // never write a file the reader rejects
  WriteStringAtomically(path, text);
}

}  // namespace treemorph
