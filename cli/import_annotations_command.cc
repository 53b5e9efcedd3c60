// treemorph import_annotations --database_path DB --annotations SRC
//
// Trunk and ground annotations into the toolkit's tables of a side's COLMAP
// database (colmap_ext/annotation_store.h), keyed by image name. SRC is a
// LabelMe folder (every *.json in it), one LabelMe file, or a COCO instance
// JSON file (rules in semantic/annotation_io.h). Everything is validated
// first and written in one transaction; re-importing an image replaces its
// annotations, it never duplicates them.

#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/database.h"
#include "semantic/annotation_io.h"

namespace treemorph::cli {
namespace {

int RunImportAnnotations(int argc, char** argv) {
  return RunGuarded("import_annotations", [&] {
    std::string database_path, annotations;
    Options options("import_annotations",
                    "Imports LabelMe (folder or file) or COCO instance JSON "
                    "trunk/ground annotations into the COLMAP database, in "
                    "one transaction; re-import replaces.");
    options.AddRequired("database_path", &database_path,
                        "COLMAP database of the side");
    options.AddRequired("annotations", &annotations,
                        "LabelMe folder, LabelMe .json or COCO .json");
    if (!options.Parse(argc, argv)) return 0;
    const std::vector<ImageAnnotations> source =
        ReadAnnotationSource(annotations);
    Database db(database_path, DatabaseMode::kReadWrite);
    const ImportReport r = ImportAnnotations(db, source);
    const AnnotationCounts counts = CountAnnotations(db);
    std::cout << "Annotation files / entries read: " << r.num_files << "\n"
              << "Images updated: " << r.num_images << "\n"
              << "Trunk shapes imported: " << r.num_trunk << "\n"
              << "Ground shapes imported: " << r.num_ground << "\n"
              << "Other shapes ignored: " << r.num_other_ignored << "\n"
              << "Database now holds: " << counts.trunk << " trunk, "
              << counts.ground << " ground" << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("import_annotations",
                           "LabelMe / COCO trunk and ground annotations into "
                           "the COLMAP database",
                           RunImportAnnotations);

}  // namespace treemorph::cli
