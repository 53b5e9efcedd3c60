#include "colmap_ext/ground_truth.h"

#include <cmath>
#include <functional>
#include <set>
#include <stdexcept>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"
#include "colmap_ext/labelme.h"

namespace treemorph {
namespace {

using json_util::Json;

constexpr double kRotationTolerance = 1e-6;
constexpr double kUnitTolerance = 1e-3;

Eigen::Vector3d UnitVector(const Json& value, const std::string& path,
                           const std::string& context) {
  const Eigen::Vector3d v = json_util::Vector3(value, path, context);
  const double n = v.norm();
  if (std::abs(n - 1.0) > kUnitTolerance) {
    throw InputError(path, context + " must be a unit vector (length " +
                               std::to_string(n) + ")");
  }
  return v / n;
}

std::optional<double> OptionalPositive(const Json& object,
                                       const std::string& key,
                                       const std::string& path,
                                       const std::string& context) {
  const auto it = object.find(key);
  if (it == object.end() || it->is_null()) return std::nullopt;
  const double v = json_util::Number(*it, path, context + "." + key);
  if (!(v > 0)) {
    throw InputError(path, context + "." + key + " must be positive");
  }
  return v;
}

// Removes `keys` from object[name] and then object[name] itself if empty.
void EraseKnown(Json* object, const std::string& name,
                const std::vector<std::string>& keys) {
  const auto it = object->find(name);
  if (it == object->end()) return;
  if (it->is_object()) {
    for (const auto& k : keys) it->erase(k);
    if (!it->empty()) return;
  }
  object->erase(name);
}

// Merges `extra` (JSON object text) into `target`: keys missing in target
// are added; nested objects are merged recursively.
void MergeExtra(const std::string& extra, Json* target,
                const std::string& what) {
  if (extra.empty()) return;
  Json e;
  try {
    e = Json::parse(extra);
  } catch (const Json::exception& ex) {
    throw std::invalid_argument(what +
                                ".extra_json is not valid JSON: " + ex.what());
  }
  if (e.is_null()) return;
  if (!e.is_object()) {
    throw std::invalid_argument(what + ".extra_json is not a JSON object");
  }
  std::function<void(const Json&, Json*)> merge = [&](const Json& from,
                                                      Json* to) {
    for (auto it = from.begin(); it != from.end(); ++it) {
      auto existing = to->find(it.key());
      if (existing == to->end()) {
        (*to)[it.key()] = it.value();
      } else if (existing->is_object() && it.value().is_object()) {
        merge(it.value(), &*existing);
      }
    }
  };
  merge(e, target);
}

Rigid3d ParsePose(const Json& j, const std::string& path,
                  const std::string& context) {
  const Eigen::Matrix3d r =
      json_util::Matrix3(json_util::Member(j, "rotation", path, context), path,
                         context + ".rotation");
  json_util::RequireRotation(r, kRotationTolerance, path,
                             context + ".rotation");
  const Eigen::Vector3d t =
      json_util::Vector3(json_util::Member(j, "translation", path, context),
                         path, context + ".translation");
  return Rigid3d(r, t);
}

GroundTruthTree ParseTree(const Json& jt, const std::string& path,
                          const std::string& context) {
  GroundTruthTree tree;
  if (!jt.is_object()) throw InputError(path, context + " must be an object");
  tree.id = json_util::String(json_util::Member(jt, "id", path, context), path,
                              context + ".id");
  if (!IsValidTreeId(tree.id)) {
    throw InputError(path, context + ".id \"" + tree.id +
                               "\" is not a valid tree id (1-64 printable "
                               "characters, no spaces)");
  }
  const std::string ctx = "tree " + tree.id;
  if (jt.contains("trunk") && !jt["trunk"].is_null()) {
    const Json& j = jt["trunk"];
    if (!j.is_object()) throw InputError(path, ctx + ": trunk not an object");
    GroundTruthTrunk trunk;
    const bool has_base = j.contains("base"), has_axis = j.contains("axis");
    if (has_base != has_axis) {
      throw InputError(path, ctx +
                                 ": trunk needs both base and axis (or "
                                 "neither)");
    }
    trunk.has_geometry = has_base;
    if (has_base) {
      trunk.base = json_util::Vector3(j["base"], path, ctx + ".trunk.base");
      trunk.axis = UnitVector(j["axis"], path, ctx + ".trunk.axis");
    }
    trunk.diameter_m = OptionalPositive(j, "diameter_m", path, ctx + ".trunk");
    if (j.contains("measurement_height_m") &&
        !j["measurement_height_m"].is_null()) {
      trunk.measurement_height_m = json_util::Number(
          j["measurement_height_m"], path, ctx + ".trunk.measurement_height_m");
    }
    tree.trunk = trunk;
  }
  tree.height_m = OptionalPositive(jt, "height_m", path, ctx);
  if (jt.contains("canopy") && jt["canopy"].is_object()) {
    tree.canopy_volume_m3 =
        OptionalPositive(jt["canopy"], "volume_m3", path, ctx + ".canopy");
    tree.canopy_convex_hull_volume_m3 = OptionalPositive(
        jt["canopy"], "convex_hull_volume_m3", path, ctx + ".canopy");
  }
  if (jt.contains("ground") && !jt["ground"].is_null()) {
    const Json& j = jt["ground"];
    Plane plane;
    plane.point =
        json_util::Vector3(json_util::Member(j, "point", path, ctx + ".ground"),
                           path, ctx + ".ground.point");
    plane.normal =
        UnitVector(json_util::Member(j, "normal", path, ctx + ".ground"), path,
                   ctx + ".ground.normal");
    tree.ground = plane;
  }
  Json extra = jt;
  extra.erase("id");
  EraseKnown(&extra, "trunk",
             {"base", "axis", "diameter_m", "measurement_height_m"});
  extra.erase("height_m");
  EraseKnown(&extra, "canopy", {"volume_m3", "convex_hull_volume_m3"});
  EraseKnown(&extra, "ground", {"point", "normal"});
  if (!extra.empty()) tree.extra_json = extra.dump();
  return tree;
}

}  // namespace

const GroundTruthTree* GroundTruth::FindTree(const std::string& id) const {
  for (const auto& t : trees) {
    if (t.id == id) return &t;
  }
  return nullptr;
}

GroundTruth ParseGroundTruth(const std::string& json_text,
                             const std::string& path) {
  const Json j = json_util::Parse(json_text, path);
  if (!j.is_object()) throw InputError(path, "must be a JSON object");
  GroundTruth gt;
  if (j.contains("world") && !j["world"].is_null()) {
    gt.world = json_util::String(j["world"], path, "world");
  }
  std::set<std::string> ids;
  if (j.contains("trees") && !j["trees"].is_null()) {
    const Json& trees = j["trees"];
    if (!trees.is_array()) throw InputError(path, "trees must be an array");
    for (size_t i = 0; i < trees.size(); ++i) {
      GroundTruthTree tree =
          ParseTree(trees[i], path, "trees[" + std::to_string(i) + "]");
      if (!ids.insert(tree.id).second) {
        throw InputError(path, "duplicate tree id \"" + tree.id + "\"");
      }
      gt.trees.push_back(std::move(tree));
    }
  }
  if (j.contains("cameras") && !j["cameras"].is_null()) {
    const Json& cams = j["cameras"];
    if (!cams.is_object()) throw InputError(path, "cameras must be an object");
    for (auto it = cams.begin(); it != cams.end(); ++it) {
      const std::string side = it.key();
      if (side != "front" && side != "back") {
        throw InputError(path, "cameras: unknown side \"" + side +
                                   "\" (expected front or back)");
      }
      if (!it.value().is_array()) {
        throw InputError(path, "cameras." + side + " must be an array");
      }
      auto& list = gt.cameras[side];
      std::set<std::string> frames;
      for (size_t i = 0; i < it.value().size(); ++i) {
        const Json& jc = it.value()[i];
        const std::string ctx =
            "cameras." + side + "[" + std::to_string(i) + "]";
        GroundTruthCamera cam;
        cam.frame = json_util::String(json_util::Member(jc, "frame", path, ctx),
                                      path, ctx + ".frame");
        if (!frames.insert(cam.frame).second) {
          throw InputError(path,
                           ctx + ": duplicate frame \"" + cam.frame + "\"");
        }
        cam.world_from_camera =
            ParsePose(json_util::Member(jc, "world_from_camera", path, ctx),
                      path, ctx + ".world_from_camera");
        list.push_back(std::move(cam));
      }
    }
  }
  Json extra = j;
  extra.erase("world");
  extra.erase("trees");
  extra.erase("cameras");
  if (!extra.empty()) gt.extra_json = extra.dump();
  return gt;
}

GroundTruth ReadGroundTruth(const std::string& path) {
  return ParseGroundTruth(ReadFileToString(path), path);
}

std::string GroundTruthToJson(const GroundTruth& gt) {
  Json j;
  j["world"] = gt.world;
  j["trees"] = Json::array();
  for (const auto& tree : gt.trees) {
    Json t;
    t["id"] = tree.id;
    if (tree.trunk) {
      Json trunk = Json::object();
      if (tree.trunk->has_geometry) {
        trunk["base"] = json_util::ToJson(tree.trunk->base);
        trunk["axis"] = json_util::ToJson(tree.trunk->axis);
      }
      if (tree.trunk->diameter_m) trunk["diameter_m"] = *tree.trunk->diameter_m;
      if (tree.trunk->measurement_height_m) {
        trunk["measurement_height_m"] = *tree.trunk->measurement_height_m;
      }
      t["trunk"] = trunk;
    }
    if (tree.height_m) t["height_m"] = *tree.height_m;
    if (tree.canopy_volume_m3 || tree.canopy_convex_hull_volume_m3) {
      Json canopy = Json::object();
      if (tree.canopy_volume_m3) canopy["volume_m3"] = *tree.canopy_volume_m3;
      if (tree.canopy_convex_hull_volume_m3) {
        canopy["convex_hull_volume_m3"] = *tree.canopy_convex_hull_volume_m3;
      }
      t["canopy"] = canopy;
    }
    if (tree.ground) {
      t["ground"] = {{"point", json_util::ToJson(tree.ground->point)},
                     {"normal", json_util::ToJson(tree.ground->normal)}};
    }
    MergeExtra(tree.extra_json, &t, "tree " + tree.id);
    j["trees"].push_back(t);
  }
  Json cams = Json::object();
  for (const auto& [side, list] : gt.cameras) {
    Json arr = Json::array();
    for (const auto& cam : list) {
      Json pose;
      pose["rotation"] =
          json_util::ToJson(cam.world_from_camera.RotationMatrix());
      pose["translation"] =
          json_util::ToJson(cam.world_from_camera.translation);
      arr.push_back({{"frame", cam.frame}, {"world_from_camera", pose}});
    }
    cams[side] = arr;
  }
  j["cameras"] = cams;
  MergeExtra(gt.extra_json, &j, "ground truth");
  return j.dump(2) + "\n";
}

void WriteGroundTruth(const std::string& path, const GroundTruth& gt) {
  const std::string text = GroundTruthToJson(gt);
  ParseGroundTruth(text, path);  // never write a file the reader rejects
  WriteStringAtomically(path, text);
}

}  // namespace treemorph
