#include "synth/synth_config.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "colmap_ext/error.h"

namespace treemorph::synth {
namespace {

void Require(bool ok, const std::string& field, const std::string& what) {
  if (!ok) throw std::invalid_argument(field + ": " + what);
}

void RequireRange(double v, double lo, double hi, const std::string& field) {
  std::ostringstream s;
  s << "must be in [" << lo << ", " << hi << "], got " << v;
  Require(std::isfinite(v) && v >= lo && v <= hi, field, s.str());
}

void RequireOrdered(double lo, double hi, const std::string& lo_name,
                    const std::string& hi_name) {
  Require(lo <= hi, lo_name, "must not exceed " + hi_name);
}

void CheckLight(const LightConfig& l, const std::string& p) {
  RequireRange(l.sun_azimuth_deg, -360, 360, p + ".sun_azimuth_deg");
  RequireRange(l.sun_elevation_deg, 5, 90, p + ".sun_elevation_deg");
  RequireRange(l.sun_intensity, 0, 10, p + ".sun_intensity");
  RequireRange(l.sky_intensity, 0.01, 10, p + ".sky_intensity");
  RequireRange(l.sky_hue_shift, -1, 1, p + ".sky_hue_shift");
}

void AddLightFields(LightConfig* l, const std::string& side,
                    std::vector<ConfigField>* f) {
  const std::string p = "capture." + side + "_light.";
  const std::string q = side + "_";
  f->push_back(
      {p + "sun_azimuth_deg", q + "sun_azimuth_deg", &l->sun_azimuth_deg});
  f->push_back({p + "sun_elevation_deg", q + "sun_elevation_deg",
                &l->sun_elevation_deg});
  f->push_back({p + "sun_intensity", q + "sun_intensity", &l->sun_intensity});
  f->push_back({p + "sky_intensity", q + "sky_intensity", &l->sky_intensity});
  f->push_back({p + "sky_hue_shift", q + "sky_hue_shift", &l->sky_hue_shift});
  ConfigField shadows{p + "shadows", q + "shadows"};
  shadows.b = &l->shadows;
  f->push_back(shadows);
}

}  // namespace

void SynthConfig::Check() const {
  Require(seed >= 0, "seed", "must be >= 0");
  RequireRange(threads, 1, 64, "threads");
  const SceneConfig& s = scene;
  RequireRange(s.num_trees, 1, 500, "scene.num_trees");
  RequireRange(s.tree_spacing_min_m, 0.3, 5, "scene.tree_spacing_min_m");
  RequireRange(s.tree_spacing_max_m, 0.3, 5, "scene.tree_spacing_max_m");
  RequireOrdered(s.tree_spacing_min_m, s.tree_spacing_max_m,
                 "scene.tree_spacing_min_m", "scene.tree_spacing_max_m");
  RequireRange(s.trunk_line_jitter_m, 0, 0.2, "scene.trunk_line_jitter_m");
  RequireRange(s.pole_every_trees, 0, 100, "scene.pole_every_trees");
  RequireRange(s.pole_diameter_m, 0.03, 0.3, "scene.pole_diameter_m");
  RequireRange(s.pole_height_m, 1.0, 6.0, "scene.pole_height_m");
  RequireRange(s.num_wires, 0, 6, "scene.num_wires");
  RequireRange(s.wire_lowest_m, 0.2, 3.0, "scene.wire_lowest_m");
  RequireRange(s.wire_spacing_m, 0.1, 2.0, "scene.wire_spacing_m");
  RequireRange(s.stake_probability, 0, 1, "scene.stake_probability");
  RequireRange(s.stake_diameter_min_m, 0.005, 0.1,
               "scene.stake_diameter_min_m");
  RequireRange(s.stake_diameter_max_m, 0.005, 0.1,
               "scene.stake_diameter_max_m");
  RequireOrdered(s.stake_diameter_min_m, s.stake_diameter_max_m,
                 "scene.stake_diameter_min_m", "scene.stake_diameter_max_m");
  RequireRange(s.stake_height_min_m, 0.3, 4, "scene.stake_height_min_m");
  RequireRange(s.stake_height_max_m, 0.3, 4, "scene.stake_height_max_m");
  RequireOrdered(s.stake_height_min_m, s.stake_height_max_m,
                 "scene.stake_height_min_m", "scene.stake_height_max_m");
  RequireRange(s.stake_offset_min_m, 0.01, 0.5, "scene.stake_offset_min_m");
  RequireRange(s.stake_offset_max_m, 0.01, 0.5, "scene.stake_offset_max_m");
  RequireOrdered(s.stake_offset_min_m, s.stake_offset_max_m,
                 "scene.stake_offset_min_m", "scene.stake_offset_max_m");
  RequireRange(s.stake_tilt_max_deg, 0, 10, "scene.stake_tilt_max_deg");
  Require(
      s.neighbour_row_distance_m == 0 || (s.neighbour_row_distance_m >= 2.5 &&
                                          s.neighbour_row_distance_m <= 10),
      "scene.neighbour_row_distance_m", "must be 0 or in [2.5, 10]");
  RequireRange(s.slope_max_deg, 0, 15, "scene.slope_max_deg");
  RequireRange(s.undulation_amplitude_m, 0, 0.3,
               "scene.undulation_amplitude_m");
  RequireRange(s.undulation_wavelength_m, 0.3, 20,
               "scene.undulation_wavelength_m");
  RequireRange(s.bump_amplitude_m, 0, 0.05, "scene.bump_amplitude_m");
  RequireRange(s.weed_height_m, 0.01, 1.5, "scene.weed_height_m");
  RequireRange(s.weed_density_per_m2, 0, 3000, "scene.weed_density_per_m2");
  RequireRange(s.row_strip_weed_factor, 0, 5, "scene.row_strip_weed_factor");
  RequireRange(s.clutter_per_tree, 0, 50, "scene.clutter_per_tree");
  RequireRange(s.trunk_diameter_min_m, 0.01, 0.4, "scene.trunk_diameter_min_m");
  RequireRange(s.trunk_diameter_max_m, 0.01, 0.4, "scene.trunk_diameter_max_m");
  RequireOrdered(s.trunk_diameter_min_m, s.trunk_diameter_max_m,
                 "scene.trunk_diameter_min_m", "scene.trunk_diameter_max_m");
  RequireRange(s.trunk_tilt_max_deg, 0, 20, "scene.trunk_tilt_max_deg");
  RequireRange(s.trunk_taper_per_m, 0, 0.6, "scene.trunk_taper_per_m");
  RequireRange(s.graft_height_min_m, 0.02, 0.5, "scene.graft_height_min_m");
  RequireRange(s.graft_height_max_m, 0.02, 0.5, "scene.graft_height_max_m");
  RequireOrdered(s.graft_height_min_m, s.graft_height_max_m,
                 "scene.graft_height_min_m", "scene.graft_height_max_m");
  RequireRange(s.graft_bulge, 0, 1, "scene.graft_bulge");
  RequireRange(s.measurement_height_m, 0.1, 1.5, "scene.measurement_height_m");
  Require(s.measurement_height_m >= s.graft_height_max_m + 0.1,
          "scene.measurement_height_m",
          "must be at least 0.1 m above scene.graft_height_max_m (the "
          "diameter is measured above the graft union)");
  RequireRange(s.local_ground_radius_m, 0.1, 2.0,
               "scene.local_ground_radius_m");
  RequireRange(s.tree_height_min_m, 0.8, 8, "scene.tree_height_min_m");
  RequireRange(s.tree_height_max_m, 0.8, 8, "scene.tree_height_max_m");
  RequireOrdered(s.tree_height_min_m, s.tree_height_max_m,
                 "scene.tree_height_min_m", "scene.tree_height_max_m");
  RequireRange(s.canopy_bottom_min_m, 0.2, 3, "scene.canopy_bottom_min_m");
  RequireRange(s.canopy_bottom_max_m, 0.2, 3, "scene.canopy_bottom_max_m");
  RequireOrdered(s.canopy_bottom_min_m, s.canopy_bottom_max_m,
                 "scene.canopy_bottom_min_m", "scene.canopy_bottom_max_m");
  Require(s.canopy_bottom_max_m + 0.5 <= s.tree_height_min_m,
          "scene.canopy_bottom_max_m",
          "must be at least 0.5 m below scene.tree_height_min_m");
  Require(s.canopy_bottom_min_m >= s.measurement_height_m + 0.15,
          "scene.canopy_bottom_min_m",
          "must be at least 0.15 m above scene.measurement_height_m (the "
          "trunk band must be free of foliage)");
  RequireRange(s.canopy_blobs_min, 1, 20, "scene.canopy_blobs_min");
  RequireRange(s.canopy_blobs_max, 1, 20, "scene.canopy_blobs_max");
  RequireOrdered(s.canopy_blobs_min, s.canopy_blobs_max,
                 "scene.canopy_blobs_min", "scene.canopy_blobs_max");
  RequireRange(s.canopy_half_width_x_m, 0.15, 2, "scene.canopy_half_width_x_m");
  RequireRange(s.canopy_half_width_y_m, 0.15, 2, "scene.canopy_half_width_y_m");
  RequireRange(s.leaf_density_per_m3, 10, 20000, "scene.leaf_density_per_m3");
  RequireRange(s.leaf_length_m, 0.02, 0.2, "scene.leaf_length_m");
  RequireRange(s.canopy_gap_fraction, 0, 0.8, "scene.canopy_gap_fraction");
  RequireRange(s.branches_min, 0, 30, "scene.branches_min");
  RequireRange(s.branches_max, 0, 30, "scene.branches_max");
  RequireOrdered(s.branches_min, s.branches_max, "scene.branches_min",
                 "scene.branches_max");
  RequireRange(s.wind_leaf_amplitude_m, 0, 0.1, "scene.wind_leaf_amplitude_m");
  RequireRange(s.wind_frequency_hz, 0, 10, "scene.wind_frequency_hz");

  const CaptureConfig& c = capture;
  RequireRange(c.width, 32, 4096, "capture.width");
  RequireRange(c.height, 32, 4096, "capture.height");
  RequireRange(c.vertical_fov_deg, 20, 120, "capture.vertical_fov_deg");
  RequireRange(c.fps, 0.5, 120, "capture.fps");
  RequireRange(c.frames_per_side, 4, 100000, "capture.frames_per_side");
  Require(c.view == "horizontal" || c.view == "tilted", "capture.view",
          "must be \"horizontal\" or \"tilted\", got \"" + c.view + "\"");
  RequireRange(c.tilt_deg, 0, 60, "capture.tilt_deg");
  RequireRange(c.camera_distance_m, 0.5, 4, "capture.camera_distance_m");
  RequireRange(c.camera_height_m, 0.3, 3, "capture.camera_height_m");
  RequireRange(c.start_margin_m, 0, 5, "capture.start_margin_m");
  RequireRange(c.roi_hidden_trees, 0, 200, "capture.roi_hidden_trees");
  Require(s.num_trees - 2 * c.roi_hidden_trees >= 1, "capture.roi_hidden_trees",
          "leaves no tree in the captured region of interest");
  RequireRange(c.front_skip_start_trees, 0, 500,
               "capture.front_skip_start_trees");
  RequireRange(c.front_skip_end_trees, 0, 500, "capture.front_skip_end_trees");
  RequireRange(c.back_skip_start_trees, 0, 500,
               "capture.back_skip_start_trees");
  RequireRange(c.back_skip_end_trees, 0, 500, "capture.back_skip_end_trees");
  Require(s.num_trees - 2 * c.roi_hidden_trees - c.front_skip_start_trees -
                  c.front_skip_end_trees >=
              1,
          "capture.front_skip_start_trees",
          "plus capture.front_skip_end_trees and capture.roi_hidden_trees "
          "leave the front side no tree to capture");
  Require(s.num_trees - 2 * c.roi_hidden_trees - c.back_skip_start_trees -
                  c.back_skip_end_trees >=
              1,
          "capture.back_skip_start_trees",
          "plus capture.back_skip_end_trees and capture.roi_hidden_trees "
          "leave the back side no tree to capture");
  Require(!c.loop ||
              (c.front_skip_start_trees == 0 && c.front_skip_end_trees == 0 &&
               c.back_skip_start_trees == 0 && c.back_skip_end_trees == 0),
          "capture.loop",
          "one walk around the row covers the same trees on both sides: set "
          "the capture.*_skip_*_trees fields to 0");
  RequireRange(c.high_pass_height_m, 0.5, 5, "capture.high_pass_height_m");
  RequireRange(c.high_pass_tilt_deg, -10, 70, "capture.high_pass_tilt_deg");
  RequireRange(c.high_pass_fraction, 0.1, 0.8, "capture.high_pass_fraction");
  RequireRange(c.transition_fraction, 0.02, 0.3, "capture.transition_fraction");
  Require(!(c.loop && c.high_pass), "capture.loop",
          "a loop trajectory has no high pass: set capture.high_pass to 0");
  RequireRange(c.wobble_position_m, 0, 0.2, "capture.wobble_position_m");
  RequireRange(c.wobble_angle_deg, 0, 10, "capture.wobble_angle_deg");
  CheckLight(c.front_light, "capture.front_light");
  CheckLight(c.back_light, "capture.back_light");
  RequireRange(c.exposure_variation, 0, 0.5, "capture.exposure_variation");

  const SensorConfig& n = sensor;
  RequireRange(n.depth_scale, 1e-5, 0.1, "sensor.depth_scale");
  RequireRange(n.stereo_baseline_m, 0.01, 1, "sensor.stereo_baseline_m");
  RequireRange(n.disparity_sigma_px, 0, 2, "sensor.disparity_sigma_px");
  RequireRange(n.depth_min_m, 0.05, 5, "sensor.depth_min_m");
  RequireRange(n.depth_max_m, 0.5, 30, "sensor.depth_max_m");
  RequireOrdered(n.depth_min_m, n.depth_max_m, "sensor.depth_min_m",
                 "sensor.depth_max_m");
  Require(n.depth_max_m / n.depth_scale < 65535, "sensor.depth_max_m",
          "does not fit 16 bits at sensor.depth_scale");
  RequireRange(n.flying_pixel_probability, 0, 1,
               "sensor.flying_pixel_probability");
  RequireRange(n.edge_dropout_probability, 0, 1,
               "sensor.edge_dropout_probability");
  Require(n.flying_pixel_probability + n.edge_dropout_probability <= 1,
          "sensor.edge_dropout_probability",
          "plus sensor.flying_pixel_probability must not exceed 1");
  RequireRange(n.dropout_probability, 0, 0.5, "sensor.dropout_probability");
  RequireRange(n.dropout_blob_fraction, 0, 0.5, "sensor.dropout_blob_fraction");
  RequireRange(n.color_noise_sigma, 0, 30, "sensor.color_noise_sigma");
  RequireRange(n.ir_offset_x_m, -0.5, 0.5, "sensor.ir_offset_x_m");
  RequireRange(n.ir_focal_ratio, 0.5, 2, "sensor.ir_focal_ratio");
  RequireRange(n.supersample, 1, 4, "sensor.supersample");
}

std::vector<std::string> PresetNames() {
  return {"tiny", "default", "row30", "hard"};
}

SynthConfig PresetConfig(const std::string& name) {
  SynthConfig c;
  c.preset = name;
  c.capture.back_light.sun_azimuth_deg = 135.0;  // same light by default
  if (name == "default") return c;
  if (name == "tiny") {
    c.scene.num_trees = 4;
    c.scene.leaf_density_per_m3 = 4000;
    c.scene.weed_density_per_m2 = 80;
    c.capture.width = 320;
    c.capture.height = 240;
    c.capture.frames_per_side = 36;
    c.capture.fps = 6;
    c.capture.high_pass = false;
    c.capture.start_margin_m = 0.5;
    return c;
  }
  if (name == "row30") {
    c.scene.num_trees = 30;
    c.capture.frames_per_side = 600;
    return c;
  }
  if (name == "hard") {  // rows for testing automatic trunk detection
    c.scene.stake_probability = 1.0;
    c.scene.pole_every_trees = 3;
    c.scene.weed_height_m = 0.20;
    c.capture.back_skip_start_trees = 2;
    c.capture.front_skip_end_trees = 1;
    return c;
  }
  throw std::invalid_argument("--preset: unknown preset \"" + name +
                              "\" (expected tiny, default, row30 or hard)");
}

void ApplyNoiseLevel(const std::string& level, SynthConfig* config) {
  double k;
  if (level == "none") {
    k = 0;
  } else if (level == "low") {
    k = 0.5;
  } else if (level == "default") {
    k = 1;
  } else if (level == "high") {
    k = 2;
  } else {
    throw std::invalid_argument("--noise: unknown level \"" + level +
                                "\" (expected none, low, default or high)");
  }
  const SensorConfig d;
  SensorConfig& s = config->sensor;
  s.disparity_sigma_px = d.disparity_sigma_px * k;
  s.flying_pixel_probability = std::min(0.7, d.flying_pixel_probability * k);
  s.edge_dropout_probability = std::min(0.3, d.edge_dropout_probability * k);
  s.dropout_probability = d.dropout_probability * k;
  s.dropout_blob_fraction = d.dropout_blob_fraction * k;
  s.color_noise_sigma = d.color_noise_sigma * k;
  if (k == 0) config->capture.exposure_variation = 0;
}

void ApplyView(const std::string& view, SynthConfig* config) {
  if (view != "horizontal" && view != "tilted") {
    throw std::invalid_argument("--view: must be horizontal or tilted, got \"" +
                                view + "\"");
  }
  config->capture.view = view;
}

std::vector<ConfigField> ConfigFields(SynthConfig* c) {
  std::vector<ConfigField> f;
  auto D = [&f](const std::string& name, const std::string& flag, double* v) {
    ConfigField x{name, flag};
    x.d = v;
    f.push_back(x);
  };
  auto I = [&f](const std::string& name, const std::string& flag, int* v) {
    ConfigField x{name, flag};
    x.i = v;
    f.push_back(x);
  };
  auto B = [&f](const std::string& name, const std::string& flag, bool* v) {
    ConfigField x{name, flag};
    x.b = v;
    f.push_back(x);
  };
  auto S = [&f](const std::string& name, const std::string& flag,
                std::string* v) {
    ConfigField x{name, flag};
    x.s = v;
    f.push_back(x);
  };
  S("preset", "", &c->preset);
  I("seed", "seed", &c->seed);
  I("threads", "threads", &c->threads);
  SceneConfig& s = c->scene;
#define TM_SCENE_D(field) D("scene." #field, #field, &s.field)
#define TM_SCENE_I(field) I("scene." #field, #field, &s.field)
  I("scene.num_trees", "trees", &s.num_trees);
  TM_SCENE_D(tree_spacing_min_m);
  TM_SCENE_D(tree_spacing_max_m);
  TM_SCENE_D(trunk_line_jitter_m);
  TM_SCENE_I(pole_every_trees);
  TM_SCENE_D(pole_diameter_m);
  TM_SCENE_D(pole_height_m);
  TM_SCENE_I(num_wires);
  TM_SCENE_D(wire_lowest_m);
  TM_SCENE_D(wire_spacing_m);
  TM_SCENE_D(neighbour_row_distance_m);
  TM_SCENE_D(stake_probability);
  TM_SCENE_D(stake_diameter_min_m);
  TM_SCENE_D(stake_diameter_max_m);
  TM_SCENE_D(stake_height_min_m);
  TM_SCENE_D(stake_height_max_m);
  TM_SCENE_D(stake_offset_min_m);
  TM_SCENE_D(stake_offset_max_m);
  TM_SCENE_D(stake_tilt_max_deg);
  TM_SCENE_D(slope_max_deg);
  TM_SCENE_D(undulation_amplitude_m);
  TM_SCENE_D(undulation_wavelength_m);
  TM_SCENE_D(bump_amplitude_m);
  TM_SCENE_D(weed_height_m);
  TM_SCENE_D(weed_density_per_m2);
  TM_SCENE_D(row_strip_weed_factor);
  TM_SCENE_I(clutter_per_tree);
  TM_SCENE_D(trunk_diameter_min_m);
  TM_SCENE_D(trunk_diameter_max_m);
  TM_SCENE_D(trunk_tilt_max_deg);
  TM_SCENE_D(trunk_taper_per_m);
  TM_SCENE_D(graft_height_min_m);
  TM_SCENE_D(graft_height_max_m);
  TM_SCENE_D(graft_bulge);
  TM_SCENE_D(measurement_height_m);
  TM_SCENE_D(local_ground_radius_m);
  TM_SCENE_D(tree_height_min_m);
  TM_SCENE_D(tree_height_max_m);
  TM_SCENE_D(canopy_bottom_min_m);
  TM_SCENE_D(canopy_bottom_max_m);
  TM_SCENE_I(canopy_blobs_min);
  TM_SCENE_I(canopy_blobs_max);
  TM_SCENE_D(canopy_half_width_x_m);
  TM_SCENE_D(canopy_half_width_y_m);
  TM_SCENE_D(leaf_density_per_m3);
  TM_SCENE_D(leaf_length_m);
  TM_SCENE_D(canopy_gap_fraction);
  TM_SCENE_I(branches_min);
  TM_SCENE_I(branches_max);
  TM_SCENE_D(wind_leaf_amplitude_m);
  TM_SCENE_D(wind_frequency_hz);
#undef TM_SCENE_D
#undef TM_SCENE_I
  CaptureConfig& k = c->capture;
#define TM_CAP_D(field) D("capture." #field, #field, &k.field)
#define TM_CAP_I(field) I("capture." #field, #field, &k.field)
  TM_CAP_I(width);
  TM_CAP_I(height);
  TM_CAP_D(vertical_fov_deg);
  TM_CAP_D(fps);
  TM_CAP_I(frames_per_side);
  S("capture.view", "", &k.view);  // flag --view is handled by the command
  TM_CAP_D(tilt_deg);
  TM_CAP_D(camera_distance_m);
  TM_CAP_D(camera_height_m);
  TM_CAP_D(start_margin_m);
  TM_CAP_I(roi_hidden_trees);
  TM_CAP_I(front_skip_start_trees);
  TM_CAP_I(front_skip_end_trees);
  TM_CAP_I(back_skip_start_trees);
  TM_CAP_I(back_skip_end_trees);
  B("capture.high_pass", "high_pass", &k.high_pass);
  TM_CAP_D(high_pass_height_m);
  TM_CAP_D(high_pass_tilt_deg);
  TM_CAP_D(high_pass_fraction);
  TM_CAP_D(transition_fraction);
  B("capture.loop", "loop", &k.loop);
  TM_CAP_D(wobble_position_m);
  TM_CAP_D(wobble_angle_deg);
  AddLightFields(&k.front_light, "front", &f);
  AddLightFields(&k.back_light, "back", &f);
  TM_CAP_D(exposure_variation);
#undef TM_CAP_D
#undef TM_CAP_I
  SensorConfig& n = c->sensor;
#define TM_SEN_D(field) D("sensor." #field, #field, &n.field)
  TM_SEN_D(depth_scale);
  TM_SEN_D(stereo_baseline_m);
  TM_SEN_D(disparity_sigma_px);
  TM_SEN_D(depth_min_m);
  TM_SEN_D(depth_max_m);
  TM_SEN_D(flying_pixel_probability);
  TM_SEN_D(edge_dropout_probability);
  TM_SEN_D(dropout_probability);
  TM_SEN_D(dropout_blob_fraction);
  TM_SEN_D(color_noise_sigma);
  TM_SEN_D(ir_offset_x_m);
  TM_SEN_D(ir_focal_ratio);
  I("sensor.supersample", "supersample", &n.supersample);
#undef TM_SEN_D
  return f;
}

namespace {

nlohmann::json* JsonAt(nlohmann::json* root, const std::string& dotted,
                       bool create) {
  nlohmann::json* node = root;
  size_t start = 0;
  while (true) {
    const size_t dot = dotted.find('.', start);
    const std::string key = dotted.substr(start, dot - start);
    if (!node->is_object()) return nullptr;
    if (!node->contains(key)) {
      if (!create) return nullptr;
      (*node)[key] = dot == std::string::npos ? nlohmann::json()
                                              : nlohmann::json::object();
    }
    node = &(*node)[key];
    if (dot == std::string::npos) return node;
    start = dot + 1;
  }
}

// Collects the dotted paths of every leaf of `j` (for unknown-field checks).
void LeafPaths(const nlohmann::json& j, const std::string& prefix,
               std::vector<std::string>* out) {
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      LeafPaths(it.value(), prefix.empty() ? it.key() : prefix + "." + it.key(),
                out);
    }
  } else {
    out->push_back(prefix);
  }
}

}  // namespace

std::string ConfigToJson(const SynthConfig& config) {
  SynthConfig copy = config;
  nlohmann::json j = nlohmann::json::object();
  for (const ConfigField& f : ConfigFields(&copy)) {
    nlohmann::json* v = JsonAt(&j, f.name, true);
    if (f.d) *v = *f.d;
    if (f.i) *v = *f.i;
    if (f.b) *v = *f.b;
    if (f.s) *v = *f.s;
  }
  return j.dump(2);
}

SynthConfig ParseConfigJson(const std::string& json_text,
                            const std::string& path, SynthConfig base) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json_text);
  } catch (const std::exception& e) {
    throw InputError(path, std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object()) throw InputError(path, "config must be a JSON object");
  std::vector<ConfigField> fields = ConfigFields(&base);
  std::vector<std::string> leaves;
  LeafPaths(j, "", &leaves);
  for (const std::string& leaf : leaves) {
    bool known = false;
    for (const ConfigField& f : fields) known = known || f.name == leaf;
    if (!known) throw InputError(path, "unknown config field \"" + leaf + "\"");
  }
  for (const ConfigField& f : fields) {
    const nlohmann::json* v = JsonAt(&j, f.name, false);
    if (!v) continue;
    if (f.d) {
      if (!v->is_number()) throw InputError(path, f.name + " must be a number");
      *f.d = v->get<double>();
    } else if (f.i) {
      if (!v->is_number_integer()) {
        throw InputError(path, f.name + " must be an integer");
      }
      *f.i = v->get<int>();
    } else if (f.b) {
      if (!v->is_boolean())
        throw InputError(path, f.name + " must be a boolean");
      *f.b = v->get<bool>();
    } else if (f.s) {
      if (!v->is_string()) throw InputError(path, f.name + " must be a string");
      *f.s = v->get<std::string>();
    }
  }
  try {
    base.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(path, e.what());
  }
  return base;
}

}  // namespace treemorph::synth
