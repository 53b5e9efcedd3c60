#include "synth/synth_config.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph::synth {
namespace {

void ExpectRejected(const SynthConfig& config, const std::string& field) {
  test::ExpectInvalidArgumentNaming([&] { config.Check(); }, field);
}

TEST(SynthConfig, PresetsPassCheck) {
  for (const std::string& name : PresetNames()) {
    const SynthConfig c = PresetConfig(name);
    EXPECT_NO_THROW(c.Check()) << name;
    EXPECT_EQ(c.preset, name);
  }
  EXPECT_EQ(PresetConfig("tiny").scene.num_trees, 4);
  EXPECT_LE(PresetConfig("tiny").capture.frames_per_side, 40);
  EXPECT_EQ(PresetConfig("default").capture.width, 640);
  EXPECT_EQ(PresetConfig("row30").scene.num_trees, 30);
  EXPECT_TRUE(PresetConfig("default").capture.high_pass);
  EXPECT_TRUE(PresetConfig("row30").capture.high_pass);
  // No stakes and both sides covering the whole row unless asked for.
  for (const char* name : {"tiny", "default", "row30"}) {
    const SynthConfig c = PresetConfig(name);
    EXPECT_EQ(c.scene.stake_probability, 0) << name;
    EXPECT_EQ(
        c.capture.front_skip_start_trees + c.capture.front_skip_end_trees +
            c.capture.back_skip_start_trees + c.capture.back_skip_end_trees,
        0)
        << name;
  }
}

// "hard" = "default" plus stakes, poles every 3 trees, 0.2 m weeds and
// one-sided coverage; every other field is the default's.
TEST(SynthConfig, HardPresetIsTheDefaultWithTheHardConditions) {
  SynthConfig hard = PresetConfig("hard");
  EXPECT_EQ(hard.preset, "hard");
  EXPECT_EQ(hard.scene.stake_probability, 1.0);
  EXPECT_EQ(hard.scene.pole_every_trees, 3);
  EXPECT_EQ(hard.scene.weed_height_m, 0.20);
  EXPECT_EQ(hard.capture.back_skip_start_trees, 2);
  EXPECT_EQ(hard.capture.front_skip_end_trees, 1);
  EXPECT_EQ(hard.capture.front_skip_start_trees, 0);
  EXPECT_EQ(hard.capture.back_skip_end_trees, 0);
  EXPECT_EQ(hard.capture.frames_per_side,
            PresetConfig("default").capture.frames_per_side);
  SynthConfig d = PresetConfig("default");
  d.preset = "hard";
  d.scene.stake_probability = 1.0;
  d.scene.pole_every_trees = 3;
  d.scene.weed_height_m = 0.20;
  d.capture.back_skip_start_trees = 2;
  d.capture.front_skip_end_trees = 1;
  EXPECT_EQ(ConfigToJson(hard), ConfigToJson(d));
  // Stake ranges of bamboo stakes.
  EXPECT_EQ(hard.scene.stake_diameter_min_m, 0.012);
  EXPECT_EQ(hard.scene.stake_diameter_max_m, 0.025);
  EXPECT_EQ(hard.scene.stake_height_min_m, 1.2);
  EXPECT_EQ(hard.scene.stake_height_max_m, 1.8);
  EXPECT_EQ(hard.scene.stake_offset_min_m, 0.04);
  EXPECT_EQ(hard.scene.stake_offset_max_m, 0.10);
  EXPECT_EQ(hard.scene.stake_tilt_max_deg, 3.0);
}

TEST(SynthConfig, BadStakeAndCoverageValuesRejectedNamingTheField) {
  SynthConfig c;
  c.scene.stake_probability = 1.5;
  ExpectRejected(c, "scene.stake_probability");
  c = SynthConfig();
  c.scene.stake_diameter_min_m = 0.03;
  c.scene.stake_diameter_max_m = 0.02;
  ExpectRejected(c, "scene.stake_diameter_min_m");
  c = SynthConfig();
  c.scene.stake_height_max_m = 9;
  ExpectRejected(c, "scene.stake_height_max_m");
  c = SynthConfig();
  c.scene.stake_offset_min_m = 0;
  ExpectRejected(c, "scene.stake_offset_min_m");
  c = SynthConfig();
  c.scene.stake_tilt_max_deg = -1;
  ExpectRejected(c, "scene.stake_tilt_max_deg");
  c = SynthConfig();
  c.capture.back_skip_end_trees = -1;
  ExpectRejected(c, "capture.back_skip_end_trees");
  c = SynthConfig();  // 8 trees: 7 + 1 leave the front nothing
  c.capture.front_skip_start_trees = 7;
  c.capture.front_skip_end_trees = 1;
  ExpectRejected(c, "capture.front_skip_start_trees");
  c = SynthConfig();  // 2 x 2 ROI + 3 + 1
  c.capture.roi_hidden_trees = 2;
  c.capture.back_skip_start_trees = 3;
  c.capture.back_skip_end_trees = 1;
  ExpectRejected(c, "capture.back_skip_start_trees");
  c = SynthConfig();
  c.capture.roi_hidden_trees = 2;
  c.capture.back_skip_start_trees = 3;  // leaves T-06
  EXPECT_NO_THROW(c.Check());
  c = SynthConfig();
  c.capture.high_pass = false;
  c.capture.loop = true;
  EXPECT_NO_THROW(c.Check());
  c.capture.back_skip_start_trees = 1;  // a loop covers the same trees
  ExpectRejected(c, "capture.loop");
}

TEST(SynthConfig, UnknownNamesRejected) {
  EXPECT_THROW(PresetConfig("huge"), std::invalid_argument);
  SynthConfig c;
  EXPECT_THROW(ApplyNoiseLevel("extreme", &c), std::invalid_argument);
  EXPECT_THROW(ApplyView("sideways", &c), std::invalid_argument);
  ApplyView("horizontal", &c);
  EXPECT_EQ(c.capture.view, "horizontal");
  ApplyNoiseLevel("none", &c);
  EXPECT_EQ(c.sensor.disparity_sigma_px, 0);
  EXPECT_EQ(c.sensor.color_noise_sigma, 0);
  ApplyNoiseLevel("high", &c);
  EXPECT_GT(c.sensor.disparity_sigma_px, SensorConfig().disparity_sigma_px);
}

TEST(SynthConfig, BadValuesRejectedNamingTheField) {
  SynthConfig c;
  c.scene.num_trees = 0;
  ExpectRejected(c, "scene.num_trees");
  c = SynthConfig();
  c.scene.tree_spacing_min_m = 1.5;
  c.scene.tree_spacing_max_m = 1.0;
  ExpectRejected(c, "scene.tree_spacing_min_m");
  c = SynthConfig();
  c.scene.measurement_height_m = 0.2;  // too close to the graft union
  ExpectRejected(c, "scene.measurement_height_m");
  c = SynthConfig();
  c.scene.canopy_bottom_min_m = 0.35;  // foliage in the trunk band
  ExpectRejected(c, "scene.canopy_bottom_min_m");
  c = SynthConfig();
  c.capture.view = "up";
  ExpectRejected(c, "capture.view");
  c = SynthConfig();
  c.capture.width = 0;
  ExpectRejected(c, "capture.width");
  c = SynthConfig();
  c.capture.loop = true;  // with the default high pass
  ExpectRejected(c, "capture.loop");
  c = SynthConfig();
  c.capture.roi_hidden_trees = 4;  // 8 trees: nothing left
  ExpectRejected(c, "capture.roi_hidden_trees");
  c = SynthConfig();
  c.capture.back_light.sun_elevation_deg = 95;
  ExpectRejected(c, "capture.back_light.sun_elevation_deg");
  c = SynthConfig();
  c.sensor.depth_max_m = 100;
  ExpectRejected(c, "sensor.depth_max_m");
  c = SynthConfig();
  c.sensor.flying_pixel_probability = 0.8;
  c.sensor.edge_dropout_probability = 0.5;
  ExpectRejected(c, "sensor.edge_dropout_probability");
  c = SynthConfig();
  c.sensor.supersample = 0;
  ExpectRejected(c, "sensor.supersample");
  c = SynthConfig();
  c.scene.leaf_length_m = std::nan("");
  ExpectRejected(c, "scene.leaf_length_m");
}

TEST(SynthConfig, JsonRoundTrip) {
  SynthConfig c = PresetConfig("tiny");
  c.seed = 42;
  c.scene.wind_leaf_amplitude_m = 0.02;
  c.capture.back_light.sun_azimuth_deg = -60;
  c.capture.back_light.shadows = false;
  c.capture.view = "horizontal";
  const std::string text = ConfigToJson(c);
  const SynthConfig d = ParseConfigJson(text, "c.json", SynthConfig());
  EXPECT_EQ(ConfigToJson(d), text);
  EXPECT_EQ(d.seed, 42);
  EXPECT_FALSE(d.capture.back_light.shadows);
  EXPECT_EQ(d.scene.num_trees, 4);
}

TEST(SynthConfig, JsonPartialOverridesBase) {
  const SynthConfig d =
      ParseConfigJson(R"({"scene": {"num_trees": 5}, "capture": {"fps": 10}})",
                      "c.json", PresetConfig("tiny"));
  EXPECT_EQ(d.scene.num_trees, 5);
  EXPECT_EQ(d.capture.fps, 10);
  EXPECT_EQ(d.capture.width, 320);  // from the base (tiny)
}

TEST(SynthConfig, BadJsonRejectedNamingTheFile) {
  auto expect_input_error = [](const std::string& text,
                               const std::string& what) {
    SCOPED_TRACE(text);
    test::ExpectInputError(
        [&] { ParseConfigJson(text, "/tmp/bad_config.json", SynthConfig()); },
        {"/tmp/bad_config.json", what});
  };
  expect_input_error("{", "malformed JSON");
  expect_input_error("[1]", "object");
  expect_input_error(R"({"scene": {"trees": 3}})", "scene.trees");
  expect_input_error(R"({"scene": {"num_trees": 2.5}})", "integer");
  expect_input_error(R"({"capture": {"fps": "fast"}})", "capture.fps");
  expect_input_error(R"({"capture": {"high_pass": 1}})", "boolean");
  expect_input_error(R"({"scene": {"num_trees": -3}})", "scene.num_trees");
}

TEST(SynthConfig, EveryFieldHasAUniqueFlag) {
  SynthConfig c;
  std::vector<ConfigField> fields = ConfigFields(&c);
  std::set<std::string> flags, names;
  for (const ConfigField& f : fields) {
    EXPECT_TRUE(names.insert(f.name).second) << f.name;
    if (!f.flag.empty()) {
      EXPECT_TRUE(flags.insert(f.flag).second) << f.flag;
    }
    EXPECT_EQ((f.d != nullptr) + (f.i != nullptr) + (f.b != nullptr) +
                  (f.s != nullptr),
              1)
        << f.name;
  }
  EXPECT_TRUE(flags.count("trees"));
  EXPECT_TRUE(flags.count("frames_per_side"));
  EXPECT_TRUE(flags.count("width"));
  EXPECT_TRUE(flags.count("height"));
  EXPECT_TRUE(flags.count("fps"));
  EXPECT_TRUE(flags.count("seed"));
  for (const char* flag :
       {"stake_probability", "stake_diameter_min_m", "stake_diameter_max_m",
        "stake_height_min_m", "stake_height_max_m", "stake_offset_min_m",
        "stake_offset_max_m", "stake_tilt_max_deg", "front_skip_start_trees",
        "front_skip_end_trees", "back_skip_start_trees",
        "back_skip_end_trees"}) {
    EXPECT_TRUE(flags.count(flag)) << flag;
  }
}

}  // namespace
}  // namespace treemorph::synth
