// treemorph rig_info: the rig of a row dataset, and its colour camera in
// COLMAP's convention (for `colmap feature_extractor --ImageReader.*`).

#include <iomanip>
#include <iostream>
#include <sstream>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/rig.h"

namespace treemorph::cli {
namespace {

std::string JoinParams(const std::vector<double>& params) {
  std::ostringstream s;
  s << std::setprecision(17);
  for (size_t i = 0; i < params.size(); ++i) s << (i ? "," : "") << params[i];
  return s.str();
}

int RunRigInfo(int argc, char** argv) {
  std::string rig_path;
  std::string print = "summary";
  Options options("rig_info",
                  "Prints a rig.json. --print colmap_model / colmap_params "
                  "print only the colour camera's COLMAP model name or its "
                  "parameters in COLMAP's pixel convention (principal point "
                  "+0.5), comma-separated, for --ImageReader.camera_params.");
  options.AddRequired("rig_path", &rig_path, "rig.json");
  options.Add("print", &print, "summary, colmap_model or colmap_params");
  return RunGuarded("rig_info", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    const Rig rig = ReadRig(rig_path);
    const std::vector<double> colmap_params =
        CameraParamsColmapFromOpenCv(rig.color.model, rig.color.params);
    if (print == "colmap_model") {
      std::cout << rig.color.info().name << "\n";
    } else if (print == "colmap_params") {
      std::cout << JoinParams(colmap_params) << "\n";
    } else if (print == "summary") {
      std::cout << "color: " << rig.color.info().name << " "
                << rig.color.width << "x" << rig.color.height
                << " params (OpenCV) " << JoinParams(rig.color.params)
                << "\ncolor params (COLMAP): " << JoinParams(colmap_params)
                << "\nir: "
                << (rig.has_ir ? std::string(rig.ir.info().name) + " " +
                                     JoinParams(rig.ir.params)
                               : std::string("none (colour camera stands in)"))
                << "\nir_from_color translation: "
                << rig.ir_from_color.translation.transpose()
                << "\ndepth_scale: " << rig.depth_scale << "\n";
    } else {
      throw std::invalid_argument("--print must be summary, colmap_model or colmap_params");
    }
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("rig_info", "print a rig.json (and its COLMAP camera)",
                           RunRigInfo);

}  // namespace treemorph::cli
