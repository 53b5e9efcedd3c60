// treemorph model_info --input_path MODEL
//
// Prints the summary numbers of a COLMAP 3.8 sparse model (binary or text,
// chosen as COLMAP does), one "Name: value" per line, with the definitions
// of `colmap model_analyzer` (ModelStats in colmap_ext/model_io.h), plus the
// reprojection error recomputed from the poses and cameras.

#include <cstdio>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/model_io.h"

namespace treemorph::cli {
namespace {

std::string Fixed(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.6f", value);
  return buffer;
}

int RunModelInfo(int argc, char** argv) {
  return RunGuarded("model_info", [&] {
    std::string input_path;
    Options options(
        "model_info",
        "Prints cameras, registered images, points, observations, "
        "mean track length, mean observations per image and mean "
        "reprojection error of a COLMAP sparse model (bin or txt).");
    options.AddRequired("input_path", &input_path,
                        "COLMAP model folder (cameras/images/points3D .bin or "
                        ".txt)");
    if (!options.Parse(argc, argv)) return 0;

    const ModelFormat format = DetectModelFormat(input_path);
    const Reconstruction rec = ReadModel(input_path);
    const ModelStats s = ComputeModelStats(rec);
    std::cout << "Model: " << input_path << " ("
              << (format == ModelFormat::kBinary ? "BIN" : "TXT") << ")\n"
              << "Cameras: " << s.num_cameras << "\n"
              << "Images: " << s.num_images << "\n"
              << "Registered images: " << s.num_registered_images << "\n"
              << "Points: " << s.num_points3D << "\n"
              << "Observations: " << s.num_observations << "\n"
              << "Mean track length: " << Fixed(s.mean_track_length) << "\n"
              << "Mean observations per image: "
              << Fixed(s.mean_observations_per_image) << "\n"
              << "Mean reprojection error: "
              << Fixed(s.mean_reprojection_error_px) << " px\n"
              << "Recomputed mean reprojection error: "
              << Fixed(s.recomputed_mean_reprojection_error_px) << " px ("
              << s.num_reprojected_observations << " observations, "
              << s.num_unprojectable_observations << " not projectable)"
              << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("model_info",
                           "summary numbers of a COLMAP sparse model (bin or "
                           "txt)",
                           RunModelInfo);

}  // namespace treemorph::cli
