#pragma once

// The toolkit's own tables inside a COLMAP 3.8 database: trunk and ground
// annotations (and, in later versions of the schema, fit results), kept next
// to the images they belong to so that one file carries a whole side.
//
// Schema, version kAnnotationSchemaVersion = 1:
//   treemorph_schema(version INTEGER NOT NULL)          -- exactly one row
//   treemorph_annotations(
//     annotation_id INTEGER PRIMARY KEY AUTOINCREMENT,
//     image_id INTEGER NOT NULL REFERENCES images(image_id) ON DELETE CASCADE,
//     kind TEXT NOT NULL CHECK(kind IN ('trunk', 'ground')),
//     tree_id TEXT NOT NULL,
//     shape_type TEXT NOT NULL,                          -- LabelMe shape_type
//     points BLOB NOT NULL,      -- float64 (x, y) pairs, OpenCV pixels
//     is_proposal INTEGER NOT NULL DEFAULT 0,            -- 0 or 1
//     source TEXT,                                       -- e.g. LabelMe file
//     UNIQUE(image_id, kind, tree_id, is_proposal))
//   index treemorph_annotations_image_id on (image_id)
//
// Design rules (COLMAP 3.8's schema: src/base/database.cc):
//  * Images are referenced by image_id with ON DELETE CASCADE, so stock
//    `colmap database_cleaner` (which deletes images) keeps working and the
//    annotations of a deleted image vanish with it. Callers name images by
//    `name`, never by id (ids change with every extraction or merge; after
//    `colmap database_merger`, which copies only the stock tables, re-import).
//  * The UNIQUE key means: per image at most one trunk shape and one ground
//    shape per tree (and one proposal of each). Re-importing an image's
//    annotations replaces them, it never duplicates them.
//  * Every write runs in one transaction: it happens entirely or not at all.
//  * The tables are created idempotently; a database whose treemorph tables
//    are newer than this code is rejected rather than misread; older ones are
//    migrated forward by MigrateAnnotationSchema.

#include <cstdint>
#include <string>
#include <vector>

#include "colmap_ext/database.h"
#include "colmap_ext/labelme.h"

namespace treemorph {

inline constexpr int kAnnotationSchemaVersion = 1;

// Version of the treemorph tables in `db`; 0 when they are absent. Throws
// InputError when treemorph_schema exists but does not hold exactly one row.
int AnnotationSchemaVersion(const Database& db);

// Creates the treemorph tables if they are missing (version
// kAnnotationSchemaVersion) or migrates older ones; a no-op when they are up
// to date. Throws InputError naming the database when its treemorph schema
// is newer than kAnnotationSchemaVersion or not a known version, or when the
// tables are missing and `db` is read-only.
void EnsureSchema(Database& db);

// Upgrades the treemorph tables from `from_version` to
// kAnnotationSchemaVersion, one step per version, inside the caller's
// transaction. Versions below 1 or above the current one throw InputError.
void MigrateAnnotationSchema(Database& db, int from_version);

// One stored annotation. `shape.points` are in the OpenCV pixel convention
// (as LabelMe); `shape.label` is rebuilt as "<kind>:<tree_id>".
struct StoredAnnotation {
  int64_t annotation_id = 0;
  image_t image_id = 0;
  std::string image_name;
  LabelMeShape shape;
  std::string source;  // empty when NULL
};

// Replaces every annotation of the image named `image_name` by the trunk and
// ground shapes of `shapes` (shapes of kind kOther are not stored), in one
// transaction; calls EnsureSchema first. `source` (e.g. the LabelMe file) is
// stored with each row. Returns the number of shapes stored. Throws
// InputError naming the database and the image for: an image name that is
// not in the database, an invalid tree id, an empty shape_type, a shape
// without points or with a non-finite coordinate, a trunk polygon with fewer
// than 3 points, and two shapes with the same kind, tree id and proposal
// flag. On error nothing is changed.
int ReplaceAnnotationsForImage(Database& db, const std::string& image_name,
                               const std::vector<LabelMeShape>& shapes,
                               const std::string& source = "");

// All annotations, ordered by image name then annotation_id; empty when the
// treemorph tables are absent. Throws InputError for a newer schema or a
// points blob that is not float64 (x, y) pairs.
std::vector<StoredAnnotation> ReadAnnotations(const Database& db);
// The annotations of one image; InputError when no image has that name.
std::vector<StoredAnnotation> ReadAnnotationsForImage(
    const Database& db, const std::string& image_name);

struct AnnotationCounts {
  int64_t trunk = 0;
  int64_t ground = 0;
};
// Number of stored annotations per kind (zeros when the tables are absent).
AnnotationCounts CountAnnotations(const Database& db);

}  // namespace treemorph
