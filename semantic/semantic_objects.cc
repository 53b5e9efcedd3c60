#include "semantic/semantic_objects.h"

#include <cmath>

#include <nlohmann/json.hpp>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"

namespace treemorph {

namespace {

using nlohmann::json;

json Vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

Eigen::Vector3d ToVec(const json& j, const std::string& path,
                      const std::string& what) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() ||
      !j[1].is_number() || !j[2].is_number()) {
    throw InputError(path, what + " must be an array of 3 numbers");
  }
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(),
                         j[2].get<double>());
}

Eigen::Vector3d ToUnit(const json& j, const std::string& path,
                       const std::string& what) {
  const Eigen::Vector3d v = ToVec(j, path, what);
  const double n = v.norm();
  if (!(std::abs(n - 1.0) < 1e-3)) {
    throw InputError(path, what + " must be a unit vector (norm " +
                               std::to_string(n) + ")");
  }
  return v / n;
}

const json& Field(const json& j, const char* key, const std::string& path,
                  const std::string& what) {
  if (!j.is_object() || !j.contains(key)) {
    throw InputError(path, what + " has no \"" + key + "\"");
  }
  return j.at(key);
}

double Number(const json& j, const char* key, const std::string& path,
              const std::string& what) {
  const json& v = Field(j, key, path, what);
  if (!v.is_number()) {
    throw InputError(path, what + " \"" + key + "\" must be a number");
  }
  return v.get<double>();
}

// A count: a whole number in [0, 2^31), checked before any conversion (a
// negative or huge double converted to size_t / int is undefined).
int64_t Count(const json& j, const char* key, const std::string& path,
              const std::string& what) {
  const double v = Number(j, key, path, what);
  if (!(v >= 0 && v < 2147483648.0 && v == std::floor(v))) {
    throw InputError(path, what + " \"" + key +
                               "\" must be a whole number from 0 to 2^31-1");
  }
  return static_cast<int64_t>(v);
}

std::string String(const json& j, const char* key, const std::string& path,
                   const std::string& what) {
  const json& v = Field(j, key, path, what);
  if (!v.is_string()) {
    throw InputError(path, what + " \"" + key + "\" must be a string");
  }
  return v.get<std::string>();
}

json ObservationsToJson(const std::vector<ObjectObservation>& obs) {
  json arr = json::array();
  for (const auto& o : obs) {
    json pts = json::array();
    for (const auto& p : o.points_in_camera) pts.push_back(Vec(p));
    arr.push_back({{"image_name", o.image_name}, {"points_in_camera", pts}});
  }
  return arr;
}

std::vector<ObjectObservation> ObservationsFromJson(const json& j,
                                                    const std::string& path,
                                                    const std::string& what) {
  std::vector<ObjectObservation> out;
  if (!j.is_array()) throw InputError(path, what + " observations must be an array");
  for (const auto& o : j) {
    ObjectObservation obs;
    obs.image_name = String(o, "image_name", path, what + " observation");
    const json& pts = Field(o, "points_in_camera", path, what + " observation");
    if (!pts.is_array()) {
      throw InputError(path, what + " points_in_camera must be an array");
    }
    for (const auto& p : pts) {
      obs.points_in_camera.push_back(ToVec(p, path, what + " point"));
    }
    out.push_back(std::move(obs));
  }
  return out;
}

json CylinderToJson(const Cylinder& c) {
  return {{"point", Vec(c.point)}, {"axis", Vec(c.axis)}, {"radius", c.radius}};
}

Cylinder CylinderFromJson(const json& j, const std::string& path,
                          const std::string& what) {
  Cylinder c;
  c.point = ToVec(Field(j, "point", path, what), path, what + " point");
  c.axis = ToUnit(Field(j, "axis", path, what), path, what + " axis");
  c.radius = Number(j, "radius", path, what);
  if (!(c.radius > 0)) throw InputError(path, what + " radius must be positive");
  return c;
}

}  // namespace

const TrunkObject* SideSemantics::FindTrunk(const std::string& tree_id) const {
  for (const auto& t : trunks) {
    if (t.tree_id == tree_id) return &t;
  }
  return nullptr;
}

const GroundObject* SideSemantics::FindGround(const std::string& tree_id) const {
  for (const auto& g : grounds) {
    if (g.tree_id == tree_id) return &g;
  }
  return nullptr;
}

std::string SideSemanticsToJson(const SideSemantics& s) {
  json j;
  j["side"] = s.side;
  j["trunks"] = json::array();
  for (const auto& t : s.trunks) {
    json jt = {{"tree_id", t.tree_id},
               {"cylinder", CylinderToJson(t.cylinder)},
               {"status", t.status}};
    if (t.measurement_height_m) jt["measurement_height_m"] = *t.measurement_height_m;
    jt["frame_fits"] = json::array();
    for (const auto& f : t.frame_fits) {
      jt["frame_fits"].push_back({{"image_name", f.image_name},
                                  {"cylinder", CylinderToJson(f.cylinder)},
                                  {"height_min", f.height_min},
                                  {"height_max", f.height_max},
                                  {"num_inliers", f.num_inliers},
                                  {"rms_point_m", f.rms_point_m},
                                  {"status", f.status}});
    }
    jt["observations"] = ObservationsToJson(t.observations);
    j["trunks"].push_back(jt);
  }
  j["grounds"] = json::array();
  for (const auto& g : s.grounds) {
    j["grounds"].push_back({{"tree_id", g.tree_id},
                            {"point", Vec(g.plane.point)},
                            {"normal", Vec(g.plane.normal)},
                            {"t_s", g.t_s},
                            {"status", g.status},
                            {"observations", ObservationsToJson(g.observations)}});
  }
  j["poles"] = json::array();
  for (const auto& p : s.poles) {
    j["poles"].push_back({{"id", p.id},
                          {"cylinder", CylinderToJson(p.cylinder)},
                          {"height_min", p.height_min},
                          {"height_max", p.height_max},
                          {"num_inliers", p.num_inliers},
                          {"rms_m", p.rms_m},
                          {"coverage", p.coverage}});
  }
  if (s.trellis_plane) {
    const TrellisPlaneObject& t = *s.trellis_plane;
    j["trellis_plane"] = {{"point", Vec(t.plane.point)},
                          {"normal", Vec(t.plane.normal)},
                          {"tilt_sigma_rad", t.tilt_sigma_rad},
                          {"yaw_sigma_rad", t.yaw_sigma_rad},
                          {"num_wire_points", t.num_wire_points},
                          {"rms_m", t.rms_m},
                          {"along_span_m", t.along_span_m},
                          {"height_span_m", t.height_span_m}};
  }
  return j.dump(1) + "\n";
}

SideSemantics ParseSideSemantics(const std::string& text,
                                 const std::string& path) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    // Any parser error, a number that overflows a double (out_of_range)
    // included (fuzzing finding), is this file's error.
    throw InputError(path, std::string("malformed JSON: ") + e.what());
  }
  SideSemantics s;
  s.side = String(j, "side", path, "file");
  if (s.side != "front" && s.side != "back") {
    throw InputError(path, "side must be \"front\" or \"back\"");
  }
  const json& trunks = Field(j, "trunks", path, "file");
  const json& grounds = Field(j, "grounds", path, "file");
  if (!trunks.is_array() || !grounds.is_array()) {
    throw InputError(path, "trunks and grounds must be arrays");
  }
  for (const auto& jt : trunks) {
    TrunkObject t;
    t.tree_id = String(jt, "tree_id", path, "trunk");
    const std::string what = "trunk " + t.tree_id;
    if (s.FindTrunk(t.tree_id)) throw InputError(path, what + " appears twice");
    t.cylinder = CylinderFromJson(Field(jt, "cylinder", path, what), path, what);
    t.status = String(jt, "status", path, what);
    if (jt.contains("measurement_height_m")) {
      t.measurement_height_m = Number(jt, "measurement_height_m", path, what);
    }
    if (jt.contains("frame_fits")) {
      for (const auto& jf : jt.at("frame_fits")) {
        TrunkFrameFit f;
        f.image_name = String(jf, "image_name", path, what + " frame fit");
        f.cylinder = CylinderFromJson(Field(jf, "cylinder", path, what), path,
                                      what + " frame fit " + f.image_name);
        f.height_min = Number(jf, "height_min", path, what);
        f.height_max = Number(jf, "height_max", path, what);
        f.num_inliers = static_cast<size_t>(Count(jf, "num_inliers", path, what));
        f.rms_point_m = Number(jf, "rms_point_m", path, what);
        f.status = String(jf, "status", path, what);
        t.frame_fits.push_back(f);
      }
    }
    if (jt.contains("observations")) {
      t.observations = ObservationsFromJson(jt.at("observations"), path, what);
    }
    s.trunks.push_back(std::move(t));
  }
  for (const auto& jg : grounds) {
    GroundObject g;
    g.tree_id = String(jg, "tree_id", path, "ground");
    const std::string what = "ground " + g.tree_id;
    if (s.FindGround(g.tree_id)) throw InputError(path, what + " appears twice");
    g.plane.point = ToVec(Field(jg, "point", path, what), path, what + " point");
    g.plane.normal = ToUnit(Field(jg, "normal", path, what), path, what + " normal");
    g.t_s = Number(jg, "t_s", path, what);
    if (!(g.t_s >= 0)) throw InputError(path, what + " t_s must be non-negative");
    g.status = String(jg, "status", path, what);
    if (jg.contains("observations")) {
      g.observations = ObservationsFromJson(jg.at("observations"), path, what);
    }
    s.grounds.push_back(std::move(g));
  }
  if (j.contains("poles")) {  // absent in files written before the poles
    const json& poles = j.at("poles");
    if (!poles.is_array()) throw InputError(path, "poles must be an array");
    for (const auto& jp : poles) {
      PoleObject p;
      p.id = String(jp, "id", path, "pole");
      const std::string what = "pole " + p.id;
      for (const auto& other : s.poles) {
        if (other.id == p.id) throw InputError(path, what + " appears twice");
      }
      p.cylinder = CylinderFromJson(Field(jp, "cylinder", path, what), path, what);
      p.height_min = Number(jp, "height_min", path, what);
      p.height_max = Number(jp, "height_max", path, what);
      if (!(p.height_max > p.height_min)) {
        throw InputError(path, what + " height_max must exceed height_min");
      }
      p.num_inliers = static_cast<size_t>(Count(jp, "num_inliers", path, what));
      p.rms_m = Number(jp, "rms_m", path, what);
      p.coverage = Number(jp, "coverage", path, what);
      s.poles.push_back(std::move(p));
    }
  }
  if (j.contains("trellis_plane")) {  // absent when none was found
    const json& jt = j.at("trellis_plane");
    const std::string what = "trellis_plane";
    TrellisPlaneObject t;
    t.plane.point = ToVec(Field(jt, "point", path, what), path, what + " point");
    t.plane.normal =
        ToUnit(Field(jt, "normal", path, what), path, what + " normal");
    t.tilt_sigma_rad = Number(jt, "tilt_sigma_rad", path, what);
    t.yaw_sigma_rad = Number(jt, "yaw_sigma_rad", path, what);
    if (!(t.tilt_sigma_rad > 0) || !(t.yaw_sigma_rad > 0)) {
      throw InputError(path, what + " sigmas must be positive");
    }
    t.num_wire_points =
        static_cast<int>(Count(jt, "num_wire_points", path, what));
    t.rms_m = Number(jt, "rms_m", path, what);
    t.along_span_m = Number(jt, "along_span_m", path, what);
    t.height_span_m = Number(jt, "height_span_m", path, what);
    s.trellis_plane = t;
  }
  return s;
}

SideSemantics ReadSideSemantics(const std::string& path) {
  return ParseSideSemantics(ReadFileToString(path), path);
}

SideSemantics ReadSideSemantics(const std::string& path,
                                const std::string& expected_side) {
  SideSemantics s = ReadSideSemantics(path);
  if (s.side != expected_side) {
    throw InputError(path, "holds side \"" + s.side + "\", expected \"" +
                               expected_side + "\"");
  }
  return s;
}

void WriteSideSemantics(const std::string& path, const SideSemantics& s) {
  WriteStringAtomically(path, SideSemanticsToJson(s));
}

}  // namespace treemorph
