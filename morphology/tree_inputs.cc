#include "morphology/tree_inputs.h"

#include <set>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"

namespace treemorph {
namespace {

using json_util::Json;

Eigen::Vector3d UnitVector(const Json& v, const std::string& path,
                           const std::string& context) {
  const Eigen::Vector3d x = json_util::Vector3(v, path, context);
  RequireInput(x.norm() > 1e-9, path, context + ": zero vector");
  return x.normalized();
}

std::optional<double> Positive(const Json& object, const std::string& key,
                               const std::string& path,
                               const std::string& context) {
  if (!object.contains(key) || object[key].is_null()) return std::nullopt;
  const double v = json_util::Number(object[key], path, context + "." + key);
  RequireInput(v > 0, path, context + "." + key + ": must be > 0");
  return v;
}

}  // namespace

std::vector<TreeInput> ParseTreeInputs(const std::string& json_text,
                                       const std::string& path) {
  const Json root = json_util::Parse(json_text, path);
  RequireInput(root.is_object(), path, "top level is not a JSON object");
  const Json& list = json_util::Member(root, "trees", path, "trees");
  RequireInput(list.is_array(), path, "trees: not an array");
  RequireInput(!list.empty(), path, "trees: empty");
  std::vector<TreeInput> trees;
  std::set<std::string> ids;
  for (size_t i = 0; i < list.size(); ++i) {
    const Json& t = list[i];
    std::string ctx = "trees[" + std::to_string(i) + "]";
    RequireInput(t.is_object(), path, ctx + ": not an object");
    TreeInput in;
    in.seed.id = json_util::String(
        json_util::Member(t, "id", path, ctx + ".id"), path, ctx + ".id");
    RequireInput(!in.seed.id.empty() &&
                     in.seed.id.find_first_of(" \t\n/\\") == std::string::npos,
                 path, ctx + ".id: empty or has spaces or slashes");
    RequireInput(ids.insert(in.seed.id).second, path,
                 ctx + ".id: duplicate tree id '" + in.seed.id + "'");
    ctx += " (" + in.seed.id + ")";
    const Json& trunk = json_util::Member(t, "trunk", path, ctx + ".trunk");
    RequireInput(trunk.is_object(), path, ctx + ".trunk: not an object");
    in.seed.trunk_point = json_util::Vector3(
        json_util::Member(trunk, "point", path, ctx + ".trunk.point"), path,
        ctx + ".trunk.point");
    if (trunk.contains("axis")) {
      in.seed.trunk_axis = UnitVector(trunk["axis"], path, ctx + ".trunk.axis");
    }
    in.seed.trunk_radius_m = Positive(trunk, "radius_m", path, ctx + ".trunk");
    in.trunk_diameter_m = Positive(trunk, "diameter_m", path, ctx + ".trunk");
    in.trunk_diameter_front_m =
        Positive(trunk, "diameter_front_m", path, ctx + ".trunk");
    in.trunk_diameter_back_m =
        Positive(trunk, "diameter_back_m", path, ctx + ".trunk");
    const auto ground = [&](const char* key) -> std::optional<Plane> {
      if (!t.contains(key) || t[key].is_null()) return std::nullopt;
      const Json& g = t[key];
      const std::string c = ctx + "." + key;
      RequireInput(g.is_object(), path, c + ": not an object");
      Plane plane;
      plane.point = json_util::Vector3(
          json_util::Member(g, "point", path, c + ".point"), path,
          c + ".point");
      plane.normal = UnitVector(
          json_util::Member(g, "normal", path, c + ".normal"), path,
          c + ".normal");
      if (plane.normal.dot(in.seed.trunk_axis) < 0)
        plane.normal = -plane.normal;
      // Well-formed but no ground for this trunk (a failed fit): that
      // tree's problem, not the file's. It goes without this ground (no
      // "ground": status no_ground; a side's: no side registration).
      if (!(std::abs(plane.normal.dot(in.seed.trunk_axis)) > 0.5)) {
        in.rejected_grounds.push_back(key);
        return std::nullopt;
      }
      return plane;
    };
    in.seed.ground = ground("ground");
    in.ground_front = ground("ground_front");
    in.ground_back = ground("ground_back");
    if (t.contains("pole") && !t["pole"].is_null()) {
      const Json& p = t["pole"];
      RequireInput(p.is_object(), path, ctx + ".pole: not an object");
      Pole pole;
      pole.point = json_util::Vector3(
          json_util::Member(p, "point", path, ctx + ".pole.point"), path,
          ctx + ".pole.point");
      if (p.contains("axis"))
        pole.axis = UnitVector(p["axis"], path, ctx + ".pole.axis");
      const auto r = Positive(p, "radius_m", path, ctx + ".pole");
      RequireInput(r.has_value(), path, ctx + ".pole.radius_m: required");
      pole.radius_m = *r;
      in.seed.pole = pole;
    }
    if (t.contains("canopy_base_height_m") &&
        !t["canopy_base_height_m"].is_null()) {
      in.canopy_base_height_m = json_util::Number(
          t["canopy_base_height_m"], path, ctx + ".canopy_base_height_m");
      RequireInput(*in.canopy_base_height_m >= 0, path,
                   ctx + ".canopy_base_height_m: must be >= 0");
    }
    trees.push_back(in);
  }
  return trees;
}

std::vector<TreeInput> ReadTreeInputs(const std::string& path) {
  return ParseTreeInputs(ReadFileToString(path), path);
}

std::string TreeInputsToJson(const std::vector<TreeInput>& trees) {
  Json root;
  root["frame"] = "merged";
  Json list = Json::array();
  for (const TreeInput& t : trees) {
    Json j;
    j["id"] = t.seed.id;
    Json trunk;
    trunk["point"] = json_util::ToJson(t.seed.trunk_point);
    trunk["axis"] = json_util::ToJson(t.seed.trunk_axis);
    if (t.seed.trunk_radius_m) trunk["radius_m"] = *t.seed.trunk_radius_m;
    if (t.trunk_diameter_m) trunk["diameter_m"] = *t.trunk_diameter_m;
    if (t.trunk_diameter_front_m)
      trunk["diameter_front_m"] = *t.trunk_diameter_front_m;
    if (t.trunk_diameter_back_m)
      trunk["diameter_back_m"] = *t.trunk_diameter_back_m;
    j["trunk"] = trunk;
    const auto put = [&](const char* key, const std::optional<Plane>& g) {
      if (!g) return;
      j[key] = {{"point", json_util::ToJson(g->point)},
                {"normal", json_util::ToJson(g->normal)}};
    };
    put("ground", t.seed.ground);
    put("ground_front", t.ground_front);
    put("ground_back", t.ground_back);
    if (t.seed.pole) {
      j["pole"] = {{"point", json_util::ToJson(t.seed.pole->point)},
                   {"axis", json_util::ToJson(t.seed.pole->axis)},
                   {"radius_m", t.seed.pole->radius_m}};
    }
    if (t.canopy_base_height_m)
      j["canopy_base_height_m"] = *t.canopy_base_height_m;
    list.push_back(j);
  }
  root["trees"] = list;
  return root.dump(2) + "\n";
}

}  // namespace treemorph
