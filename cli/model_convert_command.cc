// treemorph model_convert --input_path MODEL --output_path OUT
//                         --output_type BIN|TXT
//
// Converts a COLMAP 3.8 sparse model between the binary and the text format
// (values kept exactly). The three output files are written atomically; other
// files in OUT are left alone.

#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/model_io.h"

namespace treemorph::cli {
namespace {

int RunModelConvert(int argc, char** argv) {
  return RunGuarded("model_convert", [&] {
    std::string input_path, output_path, output_type;
    Options options("model_convert",
                    "Converts a COLMAP sparse model between BIN and TXT.");
    options.AddRequired("input_path", &input_path,
                        "COLMAP model folder (bin or txt, as COLMAP chooses)");
    options.AddRequired("output_path", &output_path,
                        "output folder (created if missing)");
    options.AddRequired("output_type", &output_type, "BIN or TXT");
    if (!options.Parse(argc, argv)) return 0;
    ModelFormat format;
    if (output_type == "BIN") {
      format = ModelFormat::kBinary;
    } else if (output_type == "TXT") {
      format = ModelFormat::kText;
    } else {
      throw std::invalid_argument("--output_type must be BIN or TXT, got '" +
                                  output_type + "'");
    }

    const Reconstruction rec = ReadModel(input_path);
    WriteModel(output_path, rec, format);
    std::cout << "Wrote " << rec.cameras.size() << " cameras, "
              << rec.images.size() << " images, " << rec.points3D.size()
              << " points to " << output_path << " (" << output_type << ")"
              << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("model_convert",
                           "convert a COLMAP sparse model between BIN and TXT",
                           RunModelConvert);

}  // namespace treemorph::cli
