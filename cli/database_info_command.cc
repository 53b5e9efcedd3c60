// treemorph database_info --database_path DB
//
// Prints what a COLMAP 3.8 database holds, one "name: value" per line:
// cameras, images, keypoints (total over all images), matched_pairs (pairs
// with raw matches), verified_pairs (two-view geometries with inliers),
// trunk_annotations and ground_annotations (the toolkit's own tables; 0 when
// absent). The database is opened read-only.

#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/annotation_store.h"
#include "colmap_ext/database.h"

namespace treemorph::cli {
namespace {

int RunDatabaseInfo(int argc, char** argv) {
  return RunGuarded("database_info", [&] {
    std::string database_path;
    Options options("database_info",
                    "Counts the cameras, images, keypoints, matched and "
                    "verified pairs and treemorph annotations of a COLMAP 3.8 "
                    "database (opened read-only).");
    options.AddRequired("database_path", &database_path,
                        "COLMAP database (SQLite file)");
    if (!options.Parse(argc, argv)) return 0;

    const Database db(database_path, DatabaseMode::kReadOnly);
    const AnnotationCounts annotations = CountAnnotations(db);
    std::cout << "cameras: " << db.NumCameras() << "\n"
              << "images: " << db.NumImages() << "\n"
              << "keypoints: " << db.NumKeypoints() << "\n"
              << "matched_pairs: " << db.NumMatchedPairs() << "\n"
              << "verified_pairs: " << db.NumVerifiedPairs() << "\n"
              << "trunk_annotations: " << annotations.trunk << "\n"
              << "ground_annotations: " << annotations.ground << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("database_info",
                           "counts of a COLMAP database and its treemorph "
                           "annotations",
                           RunDatabaseInfo);

}  // namespace treemorph::cli
