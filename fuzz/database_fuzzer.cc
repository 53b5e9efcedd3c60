// libFuzzer harness: a user's COLMAP 3.8 database (colmap_ext/database.h)
// and the toolkit's annotation tables in it (colmap_ext/annotation_store.h),
// the fuzzed bytes as the SQLite file, opened read-only and read in full:
// cameras, images, keypoints, descriptors, matches, two-view geometries,
// annotations.
#include <filesystem>

#include "colmap_ext/annotation_store.h"
#include "colmap_ext/database.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  // No side file of an earlier input may be applied to this one.
  for (const char* side : {"database.db-wal", "database.db-shm",
                           "database.db-journal"}) {
    std::error_code ec;
    std::filesystem::remove(fuzz::ScratchDir() / side, ec);
  }
  const std::string path = fuzz::WriteScratchFile("database.db", data, size);
  fuzz::ExpectOnlyInputError([&] {
    Database db(path, DatabaseMode::kReadOnly);
    (void)db.NumCameras();
    (void)db.NumImages();
    (void)db.NumKeypoints();
    (void)db.NumMatchedPairs();
    (void)db.NumVerifiedPairs();
    (void)db.ReadAllCameras();
    const std::vector<DatabaseImage> images = db.ReadAllImages();
    for (const DatabaseImage& image : images) {
      (void)db.ReadImage(image.image_id);
      (void)db.ReadImageWithName(image.name);
      (void)db.ReadKeypoints(image.image_id);
      (void)db.ReadDescriptors(image.image_id);
    }
    (void)db.ReadAllMatches();
    (void)db.ReadAllTwoViewGeometries();
    (void)AnnotationSchemaVersion(db);
    (void)ReadAnnotations(db);
    (void)CountAnnotations(db);
  });
  return 0;
}
