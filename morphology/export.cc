#include "morphology/export.h"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "morphology/ply_io.h"

namespace treemorph {
namespace {

using Json = nlohmann::ordered_json;

std::string Number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

std::string Cell(const std::optional<double>& v) {
  return v ? Number(*v) : std::string();
}

std::string CsvText(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

Json Opt(const std::optional<double>& v) {
  return v ? Json(*v) : Json(nullptr);
}
Json Vec(const Eigen::Vector3d& v) {
  return Json::array({v.x(), v.y(), v.z()});
}

}  // namespace

std::string MeasurementsCsv(const std::vector<TreeMeasurement>& trees) {
  std::ostringstream out;
  out << "tree_id,trunk_diameter_m,tree_height_m,canopy_volume_alpha_m3,"
         "canopy_volume_convex_hull_m3,canopy_volume_cylinder_m3,alpha_m,"
         "status,canopy_width_along_m,canopy_width_across_m,"
         "canopy_base_height_m,observed_canopy_share,top_observed,"
         "trunk_diameter_front_m,trunk_diameter_back_m,num_points,"
         "num_canopy_points,along_row_m\n";
  for (const TreeMeasurement& t : trees) {
    out << CsvText(t.tree_id) << ',' << Cell(t.trunk_diameter_m) << ','
        << Cell(t.tree_height_m) << ',' << Cell(t.canopy_volume_alpha_m3) << ','
        << Cell(t.canopy_volume_convex_hull_m3) << ','
        << Cell(t.canopy_volume_cylinder_m3) << ',' << Cell(t.alpha_m) << ','
        << CsvText(t.status) << ',' << Cell(t.canopy_width_along_m) << ','
        << Cell(t.canopy_width_across_m) << ',' << Cell(t.canopy_base_height_m)
        << ',' << Cell(t.observed_canopy_share) << ','
        << (t.top_observed ? (*t.top_observed ? "1" : "0") : "") << ','
        << Cell(t.trunk_diameter_front_m) << ','
        << Cell(t.trunk_diameter_back_m) << ',' << t.num_points << ','
        << t.num_canopy_points << ',' << Cell(t.along_row_m) << '\n';
  }
  return out.str();
}

std::string MeasurementsJson(const RowMeasurement& row) {
  Json root;
  root["alpha_convention"] =
      "alpha_m is the alpha radius in metres; CGAL's alpha is its square "
      "(paper: 0.8 m -> 0.64 m^2)";
  root["row_up"] = Vec(row.segmentation.up);
  root["num_ground_points"] = row.segmentation.num_ground_points;
  root["num_wire_points"] = row.segmentation.num_wire_points;
  root["num_wires"] = row.segmentation.num_wires;
  Json trees = Json::array();
  for (const TreeMeasurement& t : row.trees) {
    Json j;
    j["tree_id"] = t.tree_id;
    j["trunk_diameter_m"] = Opt(t.trunk_diameter_m);
    j["tree_height_m"] = Opt(t.tree_height_m);
    j["canopy_volume_alpha_m3"] = Opt(t.canopy_volume_alpha_m3);
    j["canopy_volume_convex_hull_m3"] = Opt(t.canopy_volume_convex_hull_m3);
    j["canopy_volume_cylinder_m3"] = Opt(t.canopy_volume_cylinder_m3);
    j["alpha_m"] = Opt(t.alpha_m);
    j["status"] = t.status;
    j["canopy_width_along_m"] = Opt(t.canopy_width_along_m);
    j["canopy_width_across_m"] = Opt(t.canopy_width_across_m);
    j["canopy_base_height_m"] = Opt(t.canopy_base_height_m);
    j["observed_canopy_share"] = Opt(t.observed_canopy_share);
    j["along_row_m"] = Opt(t.along_row_m);
    j["top_observed"] = t.top_observed ? Json(*t.top_observed) : Json(nullptr);
    j["trunk_diameter_front_m"] = Opt(t.trunk_diameter_front_m);
    j["trunk_diameter_back_m"] = Opt(t.trunk_diameter_back_m);
    Json d;
    d["trunk"] = {{"point", Vec(t.seed.trunk_point)},
                  {"axis", Vec(t.seed.trunk_axis)},
                  {"base", Vec(t.base)}};
    if (t.seed.trunk_radius_m) d["trunk"]["radius_m"] = *t.seed.trunk_radius_m;
    d["ground"] = t.seed.ground ? Json{{"point", Vec(t.seed.ground->point)},
                                       {"normal", Vec(t.seed.ground->normal)}}
                                : Json(nullptr);
    d["side_offset_m"] = Opt(t.side_offset_m);
    d["sides_registered"] = t.sides_registered;
    d["track_direction"] = Vec(t.along);
    d["pole"] = t.pole ? Json{{"point", Vec(t.pole->point)},
                              {"axis", Vec(t.pole->axis)},
                              {"radius_m", t.pole->radius_m},
                              {"detected", t.pole_detected}}
                       : Json(nullptr);
    d["alpha_selection"] = t.alpha_selection;
    if (t.cylinder) {
      d["cylinder_model"] = {{"diameter_m", t.cylinder->diameter_m},
                             {"height_m", t.cylinder->height_m},
                             {"volume_m3", t.cylinder->volume_m3}};
    }
    if (t.topology) {
      d["alpha_topology"] = {{"radius_m", t.topology->radius_m},
                             {"volume_m3", t.topology->volume_m3},
                             {"num_components", t.topology->num_components},
                             {"largest_component_volume_m3",
                              t.topology->largest_component_volume_m3},
                             {"num_voids", t.topology->num_voids},
                             {"void_volume_m3", t.topology->void_volume_m3},
                             {"point_coverage", t.topology->point_coverage}};
    }
    Json curve = Json::array();
    for (const AlphaCurvePoint& c : t.curve) {
      curve.push_back({{"radius_m", c.radius_m},
                       {"volume_m3", c.volume_m3},
                       {"num_components", c.num_components},
                       {"num_voids", c.num_voids},
                       {"void_volume_m3", c.void_volume_m3}});
    }
    d["volume_vs_alpha_radius"] = curve;
    d["num_points"] = t.num_points;
    d["num_canopy_points"] = t.num_canopy_points;
    d["num_wood_points"] = t.num_wood_points;
    d["num_isolated_foliage_points"] = t.num_isolated_foliage_points;
    d["num_alpha_input_points"] = t.num_alpha_input_points;
    d["num_pole_points"] = t.num_pole_points;
    d["num_small_component_points"] = t.num_small_component_points;
    d["seconds"] = t.seconds;
    j["details"] = d;
    trees.push_back(j);
  }
  root["trees"] = trees;
  return root.dump(2) + "\n";
}

std::vector<std::string> WriteMorphologyOutputs(const std::string& folder,
                                                const PointCloud& cloud,
                                                const RowMeasurement& row) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(fs::path(folder) / "trees", ec);
  RequireInput(!ec, folder, "cannot create the output folder: " + ec.message());
  std::vector<std::string> written;
  const std::string csv = (fs::path(folder) / "measurements.csv").string();
  WriteStringAtomically(csv, MeasurementsCsv(row.trees));
  written.push_back(csv);
  const std::string json = (fs::path(folder) / "measurements.json").string();
  WriteStringAtomically(json, MeasurementsJson(row));
  written.push_back(json);
  for (const TreeMeasurement& t : row.trees) {
    const fs::path base = fs::path(folder) / "trees";
    if (!t.alpha_mesh.triangles.empty()) {
      const std::string p = (base / (t.tree_id + "_alpha.ply")).string();
      WriteMeshPly(p, t.alpha_mesh);
      written.push_back(p);
    }
    if (!t.hull_mesh.triangles.empty()) {
      const std::string p = (base / (t.tree_id + "_hull.ply")).string();
      WriteMeshPly(p, t.hull_mesh);
      written.push_back(p);
    }
  }
  const std::string cloud_path =
      (fs::path(folder) / "merged_cloud.ply").string();
  WritePointCloudPly(cloud_path, cloud, &row.segmentation.labels);
  written.push_back(cloud_path);
  return written;
}

}  // namespace treemorph
