// treemorph export_annotations --database_path DB --output_path DIR
//
// Writes the annotations stored in a side's COLMAP database back as LabelMe
// files, one <image stem>.json per annotated image (semantic/annotation_io.h).

#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/database.h"
#include "semantic/annotation_io.h"

namespace treemorph::cli {
namespace {

int RunExportAnnotations(int argc, char** argv) {
  return RunGuarded("export_annotations", [&] {
    std::string database_path, output_path;
    Options options("export_annotations",
                    "Writes the database's trunk/ground annotations as "
                    "LabelMe files (one per image).");
    options.AddRequired("database_path", &database_path,
                        "COLMAP database of the side");
    options.AddRequired("output_path", &output_path,
                        "folder for the LabelMe files");
    if (!options.Parse(argc, argv)) return 0;
    const Database db(database_path, DatabaseMode::kReadOnly);
    const ExportReport r = ExportAnnotations(db, output_path);
    std::cout << "LabelMe files written: " << r.num_files << " into "
              << output_path << "\n"
              << "Trunk shapes: " << r.num_trunk << "\n"
              << "Ground shapes: " << r.num_ground << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("export_annotations",
                           "database annotations back to LabelMe files",
                           RunExportAnnotations);

}  // namespace treemorph::cli
