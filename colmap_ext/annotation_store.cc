#include "colmap_ext/annotation_store.h"

#include <cmath>
#include <cstring>
#include <set>
#include <tuple>

#include "colmap_ext/error.h"

namespace treemorph {
namespace {

const char kCreateSchemaTable[] =
    "CREATE TABLE IF NOT EXISTS treemorph_schema (version INTEGER NOT NULL)";

// The tables of the current schema version (kAnnotationSchemaVersion = 1).
const char* const kCurrentTables[] = {
    "CREATE TABLE IF NOT EXISTS treemorph_annotations ("
    "annotation_id INTEGER PRIMARY KEY AUTOINCREMENT, "
    "image_id INTEGER NOT NULL REFERENCES images(image_id) ON DELETE CASCADE, "
    "kind TEXT NOT NULL CHECK(kind IN ('trunk', 'ground')), "
    "tree_id TEXT NOT NULL, "
    "shape_type TEXT NOT NULL, "
    "points BLOB NOT NULL, "
    "is_proposal INTEGER NOT NULL DEFAULT 0 CHECK(is_proposal IN (0, 1)), "
    "source TEXT, "
    "UNIQUE(image_id, kind, tree_id, is_proposal))",
    "CREATE INDEX IF NOT EXISTS treemorph_annotations_image_id "
    "ON treemorph_annotations(image_id)",
};

const char* KindName(AnnotationKind kind) {
  return kind == AnnotationKind::kTrunk ? "trunk" : "ground";
}

std::string ShapeWhere(const std::string& image_name, const LabelMeShape& shape,
                       size_t index) {
  return "image '" + image_name + "', shape " + std::to_string(index) + " ('" +
         shape.label + "')";
}

std::string NewerSchemaProblem(int version) {
  return "treemorph tables have schema version " + std::to_string(version) +
         ", newer than this treemorph understands (" +
         std::to_string(kAnnotationSchemaVersion) + ")";
}

// The schema version, rejecting one newer than this code (never misread a
// layout we do not know); 0 when the tables are absent.
int CheckedSchemaVersion(const Database& db) {
  if (!db.HasTable("treemorph_schema")) return 0;
  const int version = AnnotationSchemaVersion(db);
  if (version > kAnnotationSchemaVersion) {
    throw InputError(db.path(), NewerSchemaProblem(version));
  }
  if (version < 1) {
    throw InputError(db.path(),
                     "treemorph tables have unknown schema version " +
                         std::to_string(version));
  }
  return version;
}

image_t ImageIdOrThrow(const Database& db, const std::string& image_name) {
  const std::optional<DatabaseImage> image = db.ReadImageWithName(image_name);
  if (!image) {
    throw InputError(db.path(),
                     "no image named '" + image_name + "' in the database");
  }
  return image->image_id;
}

std::vector<StoredAnnotation> ReadWhere(const Database& db,
                                        const std::string& where,
                                        const image_t* image_id) {
  std::vector<StoredAnnotation> out;
  if (CheckedSchemaVersion(db) == 0) return out;
  Statement stmt = db.Prepare(
      "SELECT a.annotation_id, a.image_id, i.name, a.kind, a.tree_id, "
      "a.shape_type, a.points, a.is_proposal, a.source "
      "FROM treemorph_annotations a JOIN images i ON a.image_id = i.image_id " +
      where + " ORDER BY i.name, a.annotation_id");
  if (image_id) stmt.BindInt64(1, *image_id);
  while (stmt.Step()) {
    StoredAnnotation a;
    a.annotation_id = stmt.ColumnInt64(0);
    a.image_id = static_cast<image_t>(stmt.ColumnInt64(1));
    a.image_name = stmt.ColumnText(2);
    const std::string kind = stmt.ColumnText(3);
    a.shape.kind =
        kind == "trunk" ? AnnotationKind::kTrunk : AnnotationKind::kGround;
    a.shape.tree_id = stmt.ColumnText(4);
    a.shape.label = kind + ":" + a.shape.tree_id;
    a.shape.shape_type = stmt.ColumnText(5);
    size_t num_bytes = 0;
    const void* data = stmt.ColumnBlob(6, &num_bytes);
    const size_t pair_bytes = 2 * sizeof(double);
    if (num_bytes == 0 || num_bytes % pair_bytes != 0) {
      throw InputError(db.path(),
                       "treemorph_annotations (annotation_id " +
                           std::to_string(a.annotation_id) +
                           "): points blob of " + std::to_string(num_bytes) +
                           " bytes is not a list of float64 (x, y) pairs");
    }
    std::vector<double> values(num_bytes / sizeof(double));
    std::memcpy(values.data(), data, num_bytes);
    for (size_t i = 0; i + 1 < values.size(); i += 2) {
      a.shape.points.emplace_back(values[i], values[i + 1]);
    }
    a.shape.is_proposal = stmt.ColumnInt64(7) != 0;
    a.source = stmt.ColumnText(8);
    out.push_back(std::move(a));
  }
  return out;
}

}  // namespace

int AnnotationSchemaVersion(const Database& db) {
  if (!db.HasTable("treemorph_schema")) return 0;
  Statement stmt = db.Prepare("SELECT version FROM treemorph_schema");
  std::vector<int64_t> versions;
  while (stmt.Step()) versions.push_back(stmt.ColumnInt64(0));
  if (versions.size() != 1) {
    throw InputError(db.path(), "treemorph_schema holds " +
                                    std::to_string(versions.size()) +
                                    " rows, expected exactly one version row");
  }
  return static_cast<int>(versions[0]);
}

void MigrateAnnotationSchema(Database& db, int from_version) {
  if (from_version < 1 || from_version > kAnnotationSchemaVersion) {
    throw InputError(db.path(),
                     "treemorph tables have unknown schema version " +
                         std::to_string(from_version) +
                         " (this treemorph knows 1 to " +
                         std::to_string(kAnnotationSchemaVersion) + ")");
  }
  for (int version = from_version; version < kAnnotationSchemaVersion;
       ++version) {
    // One case per step version -> version + 1, added with each new schema
    // version (none yet: version 1 is the first).
    switch (version) {
      default:
        throw InputError(db.path(), "no migration from treemorph schema " +
                                        std::to_string(version));
    }
  }
  if (from_version != kAnnotationSchemaVersion) {
    Statement update = db.Prepare("UPDATE treemorph_schema SET version = ?");
    update.BindInt64(1, kAnnotationSchemaVersion).Run();
  }
}

void EnsureSchema(Database& db) {
  const int version = CheckedSchemaVersion(db);
  if (version == kAnnotationSchemaVersion &&
      db.HasTable("treemorph_annotations")) {
    return;  // up to date: nothing to write
  }
  if (db.read_only()) {
    throw InputError(db.path(),
                     "cannot create the treemorph tables: database is opened "
                     "read-only");
  }
  Transaction transaction(db);
  const int current = CheckedSchemaVersion(db);  // re-read under the lock
  if (current == 0) {
    db.Execute(kCreateSchemaTable);
    for (const char* sql : kCurrentTables) db.Execute(sql);
    Statement insert =
        db.Prepare("INSERT INTO treemorph_schema(version) VALUES(?)");
    insert.BindInt64(1, kAnnotationSchemaVersion).Run();
  } else {
    MigrateAnnotationSchema(db, current);
    for (const char* sql : kCurrentTables) db.Execute(sql);
  }
  transaction.Commit();
}

int ReplaceAnnotationsForImage(Database& db, const std::string& image_name,
                               const std::vector<LabelMeShape>& shapes,
                               const std::string& source) {
  // Validate everything before touching the database.
  const image_t image_id = ImageIdOrThrow(db, image_name);
  std::set<std::tuple<AnnotationKind, std::string, bool>> seen;
  for (size_t i = 0; i < shapes.size(); ++i) {
    const LabelMeShape& shape = shapes[i];
    if (shape.kind == AnnotationKind::kOther) continue;
    const std::string where = ShapeWhere(image_name, shape, i);
    RequireInput(IsValidTreeId(shape.tree_id), db.path(),
                 where + ": invalid tree id '" + shape.tree_id + "'");
    RequireInput(!shape.shape_type.empty(), db.path(),
                 where + ": empty shape_type");
    RequireInput(!shape.points.empty(), db.path(), where + ": no points");
    for (const auto& p : shape.points) {
      RequireInput(std::isfinite(p.x()) && std::isfinite(p.y()), db.path(),
                   where + ": non-finite point");
    }
    if (shape.kind == AnnotationKind::kTrunk && shape.shape_type == "polygon") {
      RequireInput(shape.points.size() >= 3, db.path(),
                   where + ": a trunk polygon needs at least 3 points, has " +
                       std::to_string(shape.points.size()));
    }
    RequireInput(
        seen.emplace(shape.kind, shape.tree_id, shape.is_proposal).second,
        db.path(),
        where + ": a second " + KindName(shape.kind) + " shape for tree '" +
            shape.tree_id + "'" + (shape.is_proposal ? " (proposal)" : ""));
  }

  int stored = 0;
  Transaction transaction(db);
  EnsureSchema(db);
  Statement del =
      db.Prepare("DELETE FROM treemorph_annotations WHERE image_id = ?");
  del.BindInt64(1, image_id).Run();
  Statement insert = db.Prepare(
      "INSERT INTO treemorph_annotations(image_id, kind, tree_id, shape_type, "
      "points, is_proposal, source) VALUES(?, ?, ?, ?, ?, ?, ?)");
  for (const LabelMeShape& shape : shapes) {
    if (shape.kind == AnnotationKind::kOther) continue;
    std::vector<double> values;
    values.reserve(2 * shape.points.size());
    for (const auto& p : shape.points) {
      values.push_back(p.x());
      values.push_back(p.y());
    }
    insert.Reset();
    insert.BindInt64(1, image_id);
    insert.BindText(2, KindName(shape.kind));
    insert.BindText(3, shape.tree_id);
    insert.BindText(4, shape.shape_type);
    insert.BindBlob(5, values.data(), values.size() * sizeof(double));
    insert.BindInt64(6, shape.is_proposal ? 1 : 0);
    if (source.empty()) {
      insert.BindNull(7);
    } else {
      insert.BindText(7, source);
    }
    insert.Run();
    ++stored;
  }
  transaction.Commit();
  return stored;
}

std::vector<StoredAnnotation> ReadAnnotations(const Database& db) {
  return ReadWhere(db, "", nullptr);
}

std::vector<StoredAnnotation> ReadAnnotationsForImage(
    const Database& db, const std::string& image_name) {
  const image_t image_id = ImageIdOrThrow(db, image_name);
  return ReadWhere(db, "WHERE a.image_id = ?", &image_id);
}

AnnotationCounts CountAnnotations(const Database& db) {
  AnnotationCounts counts;
  if (CheckedSchemaVersion(db) == 0) return counts;
  Statement stmt = db.Prepare(
      "SELECT kind, COUNT(*) FROM treemorph_annotations GROUP BY kind");
  while (stmt.Step()) {
    const std::string kind = stmt.ColumnText(0);
    if (kind == "trunk") counts.trunk = stmt.ColumnInt64(1);
    if (kind == "ground") counts.ground = stmt.ColumnInt64(1);
  }
  return counts;
}

}  // namespace treemorph
