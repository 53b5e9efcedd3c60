#pragma once

// Configuration of the synthetic orchard row generator (`treemorph synth`).
//
// Every scene, capture and sensor parameter lives here with its default, so
// that a preset, a JSON config file (`--config FILE`) and command-line flags
// all set the same fields. Lengths in metres, angles in degrees, times in
// seconds. World frame: x along the row, y across (front side at +y), z up.

#include <functional>
#include <string>
#include <vector>

namespace treemorph::synth {

// Sun and sky for one side of the row (the two sides may be recorded under
// different light: another time of day or another day).
struct LightConfig {
  double sun_azimuth_deg = 135.0;   // from +x towards +y
  double sun_elevation_deg = 45.0;  // above the horizon
  double sun_intensity = 1.0;       // irradiance of a surface facing the sun
  double sky_intensity = 0.45;      // ambient from the sky hemisphere
  double sky_hue_shift = 0.0;       // -1 (warm/evening) .. 1 (cold/overcast)
  bool shadows = true;              // cast shadows from the sun
};

struct SceneConfig {
  // Row layout.
  int num_trees = 8;
  double tree_spacing_min_m = 0.8;
  double tree_spacing_max_m = 1.2;
  double trunk_line_jitter_m = 0.03;  // trunk offset across the row (sd)
  int pole_every_trees = 4;           // a pole between trees every N trees
  double pole_diameter_m = 0.10;
  double pole_height_m = 3.3;
  int num_wires = 3;  // 2-3 trellis wires
  double wire_lowest_m = 0.75;
  double wire_spacing_m = 0.75;
  double neighbour_row_distance_m = 3.6;  // 0 = no neighbouring rows

  // Bamboo stakes tied to the trunks: with this probability a tree gets a
  // straight rigid stake from the ground up, beside its trunk along the row
  // (+-x) or across it (+-y), at random. 0 = no stakes (and no random draw:
  // the scene is the same as without the stake fields).
  double stake_probability = 0.0;
  double stake_diameter_min_m = 0.012;
  double stake_diameter_max_m = 0.025;
  double stake_height_min_m = 1.2;  // top above the stake's base, vertical
  double stake_height_max_m = 1.8;
  // Surface-to-surface clearance between stake and trunk, horizontal, at the
  // trunk's measurement height.
  double stake_offset_min_m = 0.04;
  double stake_offset_max_m = 0.10;
  double stake_tilt_max_deg = 3.0;  // from vertical

  // Ground: z = slope + undulation + small bumps.
  double slope_max_deg = 4.0;  // |slope| along and across the row
  double undulation_amplitude_m = 0.05;
  double undulation_wavelength_m = 1.8;
  double bump_amplitude_m = 0.012;
  double weed_height_m = 0.12;  // typical grass/weed height
  double weed_density_per_m2 = 120.0;
  double row_strip_weed_factor = 0.5;  // weed density under the trees
  int clutter_per_tree = 2;            // stones, fallen branches

  // Trunks.
  double trunk_diameter_min_m = 0.04;  // at the measurement height
  double trunk_diameter_max_m = 0.09;
  double trunk_tilt_max_deg = 5.0;
  double trunk_taper_per_m = 0.18;   // relative radius decrease per metre
  double graft_height_min_m = 0.08;  // graft union above the local ground
  double graft_height_max_m = 0.15;
  double graft_bulge = 0.28;           // relative radius increase at the union
  double measurement_height_m = 0.30;  // above the local ground, along axis
  double local_ground_radius_m = 0.5;  // disc for the local ground plane fit

  // Canopies.
  double tree_height_min_m = 1.8;
  double tree_height_max_m = 3.0;
  double canopy_bottom_min_m = 0.6;  // lowest foliage above the ground
  double canopy_bottom_max_m = 0.9;
  int canopy_blobs_min = 3;
  int canopy_blobs_max = 6;
  double canopy_half_width_x_m = 0.45;  // typical half extent along the row
  double canopy_half_width_y_m = 0.40;  // typical half extent across the row
  double leaf_density_per_m3 = 5000.0;
  double leaf_length_m = 0.075;
  double canopy_gap_fraction = 0.30;  // share of the canopy left as holes
  int branches_min = 5;
  int branches_max = 9;

  // Wind (leaves only; trunks, ground and poles are rigid).
  double wind_leaf_amplitude_m = 0.006;
  double wind_frequency_hz = 0.8;
};

struct CaptureConfig {
  int width = 640;
  int height = 480;
  double vertical_fov_deg = 58.0;  // colour camera
  double fps = 5.0;                // frame rate of the written sequence
  // Frames of a side covering the whole row (see the *_skip_* fields).
  int frames_per_side = 200;
  std::string view = "tilted";      // "horizontal" or "tilted"
  double tilt_deg = 12.0;           // downward tilt of the low pass if tilted
  double camera_distance_m = 1.3;   // from the trunk line (1.0-1.6)
  double camera_height_m = 0.9;     // above the ground (0.7-1.6)
  double start_margin_m = 0.9;      // capture starts/ends beyond end trees
  int roi_hidden_trees = 0;         // trees at each end never seen (ROI)
  bool high_pass = true;            // second, raised pass per side
  double high_pass_height_m = 2.6;  // raised stick
  double high_pass_tilt_deg = 14.0;
  double high_pass_fraction = 0.45;   // share of a side's frames
  double transition_fraction = 0.08;  // share spent raising the stick
  bool loop = false;                  // front then back in one sequence
  double wobble_position_m = 0.015;
  double wobble_angle_deg = 1.2;
  LightConfig front_light;
  LightConfig back_light;
  double exposure_variation = 0.06;  // relative, smooth over time
  // One-sided coverage: a side's capture leaves out this many more trees at
  // the row's start (the T-01 end, low x) or end (the last tree, high x),
  // counted in tree order whichever way the side is walked. A side that
  // skips trees walks a shorter stretch with proportionally fewer frames
  // (frames_per_side is for the whole row), at the same speed.
  int front_skip_start_trees = 0;
  int front_skip_end_trees = 0;
  int back_skip_start_trees = 0;
  int back_skip_end_trees = 0;
};

struct SensorConfig {
  double depth_scale = 0.001;       // metres per depth unit
  double stereo_baseline_m = 0.07;  // for sigma_z = z^2 sigma_d / (f b)
  double disparity_sigma_px = 0.08;
  double depth_min_m = 0.25;
  double depth_max_m = 6.0;
  double flying_pixel_probability = 0.5;   // at a depth edge
  double edge_dropout_probability = 0.25;  // at a depth edge
  double dropout_probability = 0.01;       // random single pixels
  double dropout_blob_fraction = 0.02;     // image share lost in blobs
  double color_noise_sigma = 2.0;          // 8-bit units
  double ir_offset_x_m = -0.059;           // ir_from_color translation x
  double ir_focal_ratio = 0.96;            // ir focal / colour focal
  int supersample = 2;                     // per axis, colour and depth
};

struct SynthConfig {
  std::string preset = "default";
  int seed = 1;
  int threads = 2;
  SceneConfig scene;
  CaptureConfig capture;
  SensorConfig sensor;

  // Throws std::invalid_argument naming the first bad field.
  void Check() const;
};

// "tiny" (CI), "default" (demo), "row30" (benchmark) or "hard" (default
// with a bamboo stake at every trunk, a trellis pole every 3 trees, 0.2 m
// weeds, and one-sided coverage: the back skips the first 2 trees, the
// front the last one). Throws
// std::invalid_argument for an unknown name.
SynthConfig PresetConfig(const std::string& name);
std::vector<std::string> PresetNames();

// Noise levels for `--noise`: "none", "low", "default", "high". Scales the
// sensor noise fields of `config` (throws std::invalid_argument otherwise).
void ApplyNoiseLevel(const std::string& level, SynthConfig* config);
// `--view horizontal|tilted`.
void ApplyView(const std::string& view, SynthConfig* config);

// One field of the config, for JSON and flags. Exactly one pointer is set.
struct ConfigField {
  std::string name;  // dotted JSON path, e.g. "scene.num_trees"
  std::string flag;  // command-line flag without "--", e.g. "num_trees"
  double* d = nullptr;
  int* i = nullptr;
  bool* b = nullptr;
  std::string* s = nullptr;
};
std::vector<ConfigField> ConfigFields(SynthConfig* config);

// JSON (de)serialisation. ParseConfigJson starts from `base` and overrides
// the fields present; unknown fields and wrong types throw InputError naming
// `path`.
std::string ConfigToJson(const SynthConfig& config);
SynthConfig ParseConfigJson(const std::string& json_text,
                            const std::string& path, SynthConfig base);

}  // namespace treemorph::synth
