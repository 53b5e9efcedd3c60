// `treemorph synth`: writes a synthetic two-sided orchard row with exact
// ground truth (synth/README.md).

#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "synth/generator.h"
#include "synth/synth_config.h"

namespace treemorph::cli {
namespace {

// Value of `--name value` / `--name=value` in argv, or `fallback`.
std::string PreScan(int argc, char** argv, const std::string& name,
                    const std::string& fallback) {
  std::string value = fallback;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--" + name && i + 1 < argc) value = argv[i + 1];
    if (a.rfind("--" + name + "=", 0) == 0) value = a.substr(name.size() + 3);
  }
  return value;
}

int RunSynth(int argc, char** argv) {
  return RunGuarded("synth", [&]() {
    // Order: preset, then --config file, then --noise / --view, then every
    // other flag (flags override the file, the file overrides the preset).
    std::string preset = PreScan(argc, argv, "preset", "default");
    std::string config_path = PreScan(argc, argv, "config", "");
    std::string noise = PreScan(argc, argv, "noise", "");
    std::string view = PreScan(argc, argv, "view", "");
    synth::SynthConfig config = synth::PresetConfig(preset);
    if (!config_path.empty()) {
      config = synth::ParseConfigJson(ReadFileToString(config_path),
                                      config_path, config);
    }
    if (!noise.empty()) synth::ApplyNoiseLevel(noise, &config);
    if (!view.empty()) synth::ApplyView(view, &config);

    std::string output, write_config, truth_clouds;
    bool overwrite = false;
    Options options("synth",
                    "Renders a synthetic two-sided orchard row (RGB-D frames, "
                    "LabelMe annotations, exact ground truth) as a row "
                    "dataset. Every config field is a flag; see "
                    "synth/README.md.");
    options.Add("output", &output,
                "row folder to write (required unless --truth_clouds)");
    options.Add("preset", &preset,
                "tiny | default | row30 | hard (stakes, poles every 3 "
                "trees, 0.2 m weeds, one-sided coverage)");
    options.Add("config", &config_path,
                "JSON config file (fields as written by --write_config)");
    options.Add("noise", &noise, "none | low | default | high");
    options.Add("view", &view, "horizontal | tilted (low pass)");
    options.Add("overwrite", &overwrite,
                "replace an existing non-empty folder");
    options.Add(
        "write_config", &write_config,
        "also write the effective config JSON to this file (outside the row)");
    options.Add("truth_clouds", &truth_clouds,
                "also write each tree's exact trunk/branch/foliage vertices "
                "to DIR/T-NN.ply (outside the row); without --output only "
                "these are written (no rendering)");
    for (const synth::ConfigField& f : synth::ConfigFields(&config)) {
      if (f.flag.empty()) continue;
      const std::string help = "config field " + f.name;
      if (f.d) options.Add(f.flag, f.d, help);
      if (f.i) options.Add(f.flag, f.i, help);
      if (f.b) options.Add(f.flag, f.b, help);
      if (f.s) options.Add(f.flag, f.s, help);
    }
    if (!options.Parse(argc, argv)) return 0;
    config.Check();
    if (!write_config.empty()) {
      WriteStringAtomically(write_config, synth::ConfigToJson(config) + "\n");
    }
    if (output.empty() && truth_clouds.empty()) {
      throw InputError("--output", "required (or --truth_clouds alone)");
    }
    if (!truth_clouds.empty()) {
      const int n = synth::WriteTruthClouds(config, truth_clouds);
      std::printf("wrote %d truth clouds to %s\n", n, truth_clouds.c_str());
      if (output.empty()) return 0;
    }
    const synth::GenerateReport report = synth::GenerateRow(
        config, output, overwrite,
        [](const std::string& m) { std::cout << m << std::endl; });
    for (const std::string& w : report.warnings) {
      std::cout << "warning: " << w << "\n";
    }
    std::printf(
        "wrote %s: %d front + %d back frames, %d trunk and %d ground "
        "annotations, %.1f s\n",
        output.c_str(), report.frames_front, report.frames_back,
        report.trunk_annotations, report.ground_annotations, report.seconds);
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND(
    "synth", "write a synthetic orchard row with exact ground truth", RunSynth);

}  // namespace treemorph::cli
