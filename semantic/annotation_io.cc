#include "semantic/annotation_io.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <tuple>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"
#include "colmap_ext/pixel_convention.h"

namespace treemorph {
namespace fs = std::filesystem;
using json_util::Json;

namespace {

std::string Stem(const std::string& name) {
  return fs::path(name).stem().string();
}

std::string BaseName(const std::string& name) {
  const size_t slash = name.find_last_of("/\\");
  return slash == std::string::npos ? name : name.substr(slash + 1);
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return s;
}

const char* KindName(AnnotationKind kind) {
  switch (kind) {
    case AnnotationKind::kTrunk:
      return "trunk";
    case AnnotationKind::kGround:
      return "ground";
    default:
      return "other";
  }
}

std::string ShapeName(size_t index, const LabelMeShape& shape) {
  return "shape " + std::to_string(index) + " (\"" + shape.label + "\")";
}

// A tree id candidate from a JSON object member (string or integer).
std::optional<std::string> TreeIdMember(const Json& object,
                                        const std::string& key) {
  if (!object.is_object()) return std::nullopt;
  const auto it = object.find(key);
  if (it == object.end() || it->is_null()) return std::nullopt;
  if (it->is_string()) return it->get<std::string>();
  if (it->is_number_integer()) return std::to_string(it->get<int64_t>());
  return std::nullopt;
}

}  // namespace

std::vector<ImageAnnotations> ReadLabelMeDirectory(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw InputError(dir, "not a folder of LabelMe files");
  }
  std::vector<std::string> files;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.is_regular_file() &&
        Lower(entry.path().extension().string()) == ".json") {
      files.push_back(entry.path().string());
    }
  }
  if (ec) throw InputError(dir, "cannot list the folder: " + ec.message());
  if (files.empty()) throw InputError(dir, "no .json annotation file");
  std::sort(files.begin(), files.end());
  std::vector<ImageAnnotations> out;
  for (const std::string& file : files) {
    const LabelMeFile labelme = ReadLabelMe(file);
    ImageAnnotations a;
    a.image_ref = labelme.image_path.empty() ? Stem(file) : labelme.image_path;
    a.source = file;
    a.image_width = labelme.image_width;
    a.image_height = labelme.image_height;
    a.shapes = labelme.shapes;
    out.push_back(std::move(a));
  }
  return out;
}

std::vector<ImageAnnotations> ReadCocoAnnotations(const std::string& path) {
  const Json j = json_util::Parse(ReadFileToString(path), path);
  if (!j.is_object()) throw InputError(path, "COCO file must be an object");
  const Json& images = json_util::Member(j, "images", path, "");
  const Json& annotations = json_util::Member(j, "annotations", path, "");
  const Json& categories = json_util::Member(j, "categories", path, "");
  if (!images.is_array() || !annotations.is_array() || !categories.is_array()) {
    throw InputError(path, "images, annotations and categories must be arrays");
  }
  std::map<int64_t, AnnotationKind> category_kind;
  for (size_t i = 0; i < categories.size(); ++i) {
    const std::string ctx = "categories[" + std::to_string(i) + "]";
    const int id = json_util::Integer(
        json_util::Member(categories[i], "id", path, ctx), path, ctx + ".id");
    const std::string name = Lower(
        json_util::String(json_util::Member(categories[i], "name", path, ctx),
                          path, ctx + ".name"));
    category_kind[id] = name == "trunk"    ? AnnotationKind::kTrunk
                        : name == "ground" ? AnnotationKind::kGround
                                           : AnnotationKind::kOther;
  }
  struct CocoImage {
    ImageAnnotations annotations;
    std::optional<std::string> tree_id;  // image-level
  };
  std::map<int64_t, CocoImage> by_id;
  std::vector<int64_t> order;
  for (size_t i = 0; i < images.size(); ++i) {
    const std::string ctx = "images[" + std::to_string(i) + "]";
    const Json& im = images[i];
    const int id = json_util::Integer(json_util::Member(im, "id", path, ctx),
                                      path, ctx + ".id");
    CocoImage ci;
    const std::string file_name =
        json_util::String(json_util::Member(im, "file_name", path, ctx), path,
                          ctx + ".file_name");
    ci.annotations.image_width = json_util::Integer(
        json_util::Member(im, "width", path, ctx), path, ctx + ".width");
    ci.annotations.image_height = json_util::Integer(
        json_util::Member(im, "height", path, ctx), path, ctx + ".height");
    if (ci.annotations.image_width <= 0 || ci.annotations.image_height <= 0) {
      throw InputError(path, ctx + " (\"" + file_name +
                                 "\"): width and height must be positive");
    }
    ci.annotations.image_ref = file_name;
    ci.annotations.source = path + "#image " + std::to_string(id);
    ci.tree_id = TreeIdMember(im, "tree_id");
    if (!ci.tree_id && im.contains("attributes")) {
      ci.tree_id = TreeIdMember(im["attributes"], "tree_id");
    }
    // "<frame>__<tree_id>.ext": tree id from the file name.
    const std::string stem = Stem(BaseName(file_name));
    const size_t sep = stem.rfind("__");
    if (sep != std::string::npos && sep > 0 && sep + 2 < stem.size()) {
      if (!ci.tree_id) ci.tree_id = stem.substr(sep + 2);
      ci.annotations.image_ref = stem.substr(0, sep);
    }
    if (!by_id.emplace(id, std::move(ci)).second) {
      throw InputError(path,
                       ctx + ": duplicate image id " + std::to_string(id));
    }
    order.push_back(id);
  }
  for (size_t i = 0; i < annotations.size(); ++i) {
    const Json& a = annotations[i];
    std::string where = "annotation " + std::to_string(i);
    if (a.is_object() && a.contains("id") && a["id"].is_number_integer()) {
      where += " (id " + std::to_string(a["id"].get<int64_t>()) + ")";
    }
    const int image_id =
        json_util::Integer(json_util::Member(a, "image_id", path, where), path,
                           where + ".image_id");
    const int category_id =
        json_util::Integer(json_util::Member(a, "category_id", path, where),
                           path, where + ".category_id");
    const auto image_it = by_id.find(image_id);
    if (image_it == by_id.end()) {
      throw InputError(
          path, where + ": unknown image_id " + std::to_string(image_id));
    }
    CocoImage& image = image_it->second;
    where += " of image \"" + image.annotations.image_ref + "\"";
    const auto cat_it = category_kind.find(category_id);
    if (cat_it == category_kind.end()) {
      throw InputError(
          path, where + ": unknown category_id " + std::to_string(category_id));
    }
    if (cat_it->second == AnnotationKind::kOther) continue;
    LabelMeShape shape;
    shape.kind = cat_it->second;
    // Tree id.
    std::optional<std::string> tree_id;
    if (a.contains("attributes"))
      tree_id = TreeIdMember(a["attributes"], "tree_id");
    if (!tree_id) tree_id = TreeIdMember(a, "tree_id");
    if (!tree_id) tree_id = image.tree_id;
    if (!tree_id) {
      throw InputError(path, where +
                                 ": no tree id (attributes.tree_id, tree_id, "
                                 "the image's tree_id, or a file name "
                                 "\"<frame>__<tree_id>\")");
    }
    if (!IsValidTreeId(*tree_id)) {
      throw InputError(path, where + ": invalid tree id \"" + *tree_id +
                                 "\" (1-64 printable characters, no spaces)");
    }
    shape.tree_id = *tree_id;
    shape.label = std::string(KindName(shape.kind)) + ":" + shape.tree_id;
    // Geometry.
    const Json empty = Json::array();
    const Json& seg = a.contains("segmentation") ? a["segmentation"] : empty;
    if (seg.is_object()) {
      throw InputError(path, where +
                                 ": RLE masks are not supported, use a "
                                 "polygon");
    }
    if (!seg.is_array()) {
      throw InputError(path, where +
                                 ": segmentation must be a list of "
                                 "polygons");
    }
    std::vector<Eigen::Vector2d> coco_points;
    if (!seg.empty()) {
      if (seg.size() != 1 || !seg[0].is_array()) {
        throw InputError(path, where +
                                   ": segmentation must be exactly one "
                                   "polygon, got " +
                                   std::to_string(seg.size()));
      }
      const Json& poly = seg[0];
      if (poly.size() % 2 != 0) {
        throw InputError(path, where +
                                   ": polygon has an odd number of "
                                   "coordinates");
      }
      for (size_t k = 0; k + 1 < poly.size(); k += 2) {
        coco_points.emplace_back(json_util::Number(poly[k], path, where),
                                 json_util::Number(poly[k + 1], path, where));
      }
      shape.shape_type = "polygon";
      if (coco_points.size() < 3) {
        throw InputError(path, where +
                                   ": a polygon needs at least 3 points, "
                                   "got " +
                                   std::to_string(coco_points.size()));
      }
    } else if (shape.kind == AnnotationKind::kGround && a.contains("bbox")) {
      const Json& b = a["bbox"];
      if (!b.is_array() || b.size() != 4) {
        throw InputError(path, where + ": bbox must be [x, y, w, h]");
      }
      const double x = json_util::Number(b[0], path, where);
      const double y = json_util::Number(b[1], path, where);
      const double w = json_util::Number(b[2], path, where);
      const double h = json_util::Number(b[3], path, where);
      coco_points = {{x, y}, {x + w, y + h}};
      shape.shape_type = "rectangle";
    } else {
      throw InputError(path, where + ": a " + KindName(shape.kind) +
                                 " annotation needs a polygon segmentation");
    }
    for (size_t k = 0; k < coco_points.size(); ++k) {
      const Eigen::Vector2d p = OpenCvFromColmapPixel(coco_points[k]);
      if (!IsInsideImage(p, image.annotations.image_width,
                         image.annotations.image_height)) {
        throw InputError(
            path, where + ": point " + std::to_string(k) + " (" +
                      std::to_string(coco_points[k].x()) + ", " +
                      std::to_string(coco_points[k].y()) + ") is outside the " +
                      std::to_string(image.annotations.image_width) + "x" +
                      std::to_string(image.annotations.image_height) +
                      " image");
      }
      shape.points.push_back(p);
    }
    for (const LabelMeShape& other : image.annotations.shapes) {
      if (other.kind == shape.kind && other.tree_id == shape.tree_id) {
        throw InputError(path, where + ": a second " + shape.label +
                                   " annotation for this image");
      }
    }
    image.annotations.shapes.push_back(std::move(shape));
  }
  std::vector<ImageAnnotations> out;
  for (const int64_t id : order) out.push_back(by_id[id].annotations);
  return out;
}

std::vector<ImageAnnotations> ReadAnnotationSource(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return ReadLabelMeDirectory(path);
  if (!fs::is_regular_file(path, ec)) {
    throw InputError(path, "no such annotation folder or file");
  }
  if (Lower(fs::path(path).extension().string()) != ".json") {
    throw InputError(path, "expected a LabelMe folder or a COCO .json file");
  }
  const Json j = json_util::Parse(ReadFileToString(path), path);
  if (j.is_object() && j.contains("shapes")) {
    const LabelMeFile labelme = ReadLabelMe(path);
    ImageAnnotations a;
    a.image_ref = labelme.image_path.empty() ? Stem(path) : labelme.image_path;
    a.source = path;
    a.image_width = labelme.image_width;
    a.image_height = labelme.image_height;
    a.shapes = labelme.shapes;
    return {a};
  }
  return ReadCocoAnnotations(path);
}

std::string MatchImageName(const std::vector<std::string>& database_names,
                           const std::string& ref, const std::string& source) {
  if (std::find(database_names.begin(), database_names.end(), ref) !=
      database_names.end()) {
    return ref;
  }
  const std::string base = BaseName(ref);
  std::vector<std::string> by_base, by_stem;
  const std::string stem = Stem(base);
  for (const std::string& name : database_names) {
    if (BaseName(name) == base) by_base.push_back(name);
    if (Stem(BaseName(name)) == stem) by_stem.push_back(name);
  }
  if (by_base.size() == 1) return by_base[0];
  if (by_base.empty() && by_stem.size() == 1) return by_stem[0];
  const auto& ambiguous = by_base.size() > 1 ? by_base : by_stem;
  if (ambiguous.size() > 1) {
    throw InputError(source, "image \"" + ref + "\" matches " +
                                 std::to_string(ambiguous.size()) +
                                 " database images (\"" + ambiguous[0] +
                                 "\", \"" + ambiguous[1] + "\", ...)");
  }
  return "";
}

ImportReport ImportAnnotations(
    Database& db, const std::vector<ImageAnnotations>& annotations) {
  std::vector<std::string> names;
  std::map<std::string, DatabaseImage> images;
  for (const DatabaseImage& image : db.ReadAllImages()) {
    names.push_back(image.name);
    images[image.name] = image;
  }
  std::map<camera_t, DatabaseCamera> cameras;
  for (const DatabaseCamera& camera : db.ReadAllCameras()) {
    cameras[camera.camera_id] = camera;
  }
  struct Planned {
    std::string image_name;
    std::vector<LabelMeShape> shapes;
    std::string source;
  };
  std::vector<Planned> plan;
  std::map<std::string, std::string> seen;  // image name -> source
  ImportReport report;
  for (const ImageAnnotations& a : annotations) {
    ++report.num_files;
    Planned p;
    p.source = a.source;
    std::string first_shape = "file";
    for (size_t i = 0; i < a.shapes.size(); ++i) {
      if (a.shapes[i].kind != AnnotationKind::kOther) {
        first_shape = ShapeName(i, a.shapes[i]);
        break;
      }
    }
    p.image_name = MatchImageName(names, a.image_ref, a.source);
    if (p.image_name.empty()) {
      throw InputError(a.source, first_shape + ": image \"" + a.image_ref +
                                     "\" is not in the database " + db.path());
    }
    const auto [it, inserted] = seen.emplace(p.image_name, a.source);
    if (!inserted) {
      throw InputError(a.source, "image \"" + p.image_name +
                                     "\" is also annotated by " + it->second);
    }
    const DatabaseImage& image = images[p.image_name];
    const auto cam = cameras.find(image.camera_id);
    if (cam != cameras.end() &&
        (static_cast<uint64_t>(a.image_width) != cam->second.width ||
         static_cast<uint64_t>(a.image_height) != cam->second.height)) {
      throw InputError(a.source, first_shape + ": annotated image size " +
                                     std::to_string(a.image_width) + "x" +
                                     std::to_string(a.image_height) +
                                     " differs from the camera of \"" +
                                     p.image_name + "\" (" +
                                     std::to_string(cam->second.width) + "x" +
                                     std::to_string(cam->second.height) + ")");
    }
    std::set<std::tuple<AnnotationKind, std::string, bool>> keys;
    for (size_t i = 0; i < a.shapes.size(); ++i) {
      const LabelMeShape& s = a.shapes[i];
      if (s.kind == AnnotationKind::kOther) {
        ++report.num_other_ignored;
        continue;
      }
      if (!IsValidTreeId(s.tree_id)) {
        throw InputError(a.source, ShapeName(i, s) + ": invalid tree id \"" +
                                       s.tree_id + "\"");
      }
      if (s.kind == AnnotationKind::kTrunk && s.points.size() < 3) {
        throw InputError(a.source, ShapeName(i, s) +
                                       ": a trunk polygon needs at least 3 "
                                       "points");
      }
      for (const Eigen::Vector2d& pt : s.points) {
        if (!IsInsideImage(pt, a.image_width, a.image_height)) {
          throw InputError(a.source,
                           ShapeName(i, s) + ": a point is outside the image");
        }
      }
      if (!keys.emplace(s.kind, s.tree_id, s.is_proposal).second) {
        throw InputError(a.source, ShapeName(i, s) + ": a second " +
                                       KindName(s.kind) + " shape of tree " +
                                       s.tree_id);
      }
      (s.kind == AnnotationKind::kTrunk ? report.num_trunk
                                        : report.num_ground)++;
      p.shapes.push_back(s);
    }
    plan.push_back(std::move(p));
  }
  // One transaction for everything, the treemorph tables included: a
  // process killed at any point leaves the database as it was or with the
  // whole import, never with new tables but no rows, or half the images.
  db.InTransaction([&] {
    EnsureSchema(db);  // nested: a savepoint of this transaction
    for (const Planned& p : plan) {
      ReplaceAnnotationsForImage(db, p.image_name, p.shapes, p.source);
    }
  });
  report.num_images = static_cast<int>(plan.size());
  return report;
}

ExportReport ExportAnnotations(const Database& db, const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir, ec)) {
    throw InputError(dir, "cannot create the output folder");
  }
  std::map<std::string, DatabaseImage> images;
  for (const DatabaseImage& image : db.ReadAllImages()) {
    images[image.name] = image;
  }
  std::map<camera_t, DatabaseCamera> cameras;
  for (const DatabaseCamera& camera : db.ReadAllCameras()) {
    cameras[camera.camera_id] = camera;
  }
  std::map<std::string, LabelMeFile> files;  // by image name
  ExportReport report;
  for (const StoredAnnotation& a : ReadAnnotations(db)) {
    LabelMeFile& file = files[a.image_name];
    if (file.image_path.empty()) {
      file.image_path = a.image_name;
      const DatabaseImage& image = images.at(a.image_name);
      const auto cam = cameras.find(image.camera_id);
      if (cam == cameras.end()) {
        throw InputError(db.path(),
                         "image \"" + a.image_name + "\" has no camera");
      }
      file.image_width = static_cast<int>(cam->second.width);
      file.image_height = static_cast<int>(cam->second.height);
    }
    file.shapes.push_back(a.shape);
    (a.shape.kind == AnnotationKind::kTrunk ? report.num_trunk
                                            : report.num_ground)++;
  }
  std::set<std::string> stems;
  for (const auto& [name, file] : files) {
    const std::string stem = Stem(BaseName(name));
    if (!stems.insert(stem).second) {
      throw InputError(db.path(), "two annotated images share the stem \"" +
                                      stem + "\"; cannot name their files");
    }
    WriteLabelMe((fs::path(dir) / (stem + ".json")).string(), file);
    ++report.num_files;
  }
  return report;
}

}  // namespace treemorph
