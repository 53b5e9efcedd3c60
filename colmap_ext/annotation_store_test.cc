#include "colmap_ext/annotation_store.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::ExpectInputErrorAt;
using test::TempDir;

LabelMeShape Shape(AnnotationKind kind, const std::string& tree_id,
                   const std::string& shape_type,
                   std::vector<Eigen::Vector2d> points,
                   bool is_proposal = false) {
  LabelMeShape s;
  s.kind = kind;
  s.tree_id = tree_id;
  s.label = (kind == AnnotationKind::kTrunk    ? "trunk:"
             : kind == AnnotationKind::kGround ? "ground:"
                                               : "") +
            tree_id;
  s.shape_type = shape_type;
  s.points = std::move(points);
  s.is_proposal = is_proposal;
  return s;
}

LabelMeShape Trunk(const std::string& tree_id, double x0 = 100.25) {
  return Shape(
      AnnotationKind::kTrunk, tree_id, "polygon",
      {{x0, 200.5}, {x0 + 30.0, 200.5}, {x0 + 30.0, 260.0}, {x0, 260.0}});
}

struct Fixture {
  TempDir dir{"treemorph_annotation_store_test"};
  std::string path = dir / "db.db";
  Database db{path, DatabaseMode::kCreate};
  Fixture() {
    DatabaseCamera camera;
    camera.model_id = 1;
    camera.width = 640;
    camera.height = 480;
    camera.params = {600, 600, 320, 240};
    const camera_t camera_id = db.WriteCamera(camera);
    // Ids in reverse name order: the store must go by name.
    for (const char* name : {"front/000002.png", "front/000001.png"}) {
      DatabaseImage image;
      image.name = name;
      image.camera_id = camera_id;
      db.WriteImage(image);
    }
  }
  int64_t Count(const std::string& sql) {
    Statement stmt = db.Prepare(sql);
    EXPECT_TRUE(stmt.Step());
    return stmt.ColumnInt64(0);
  }
};

TEST(AnnotationStore, EnsureSchemaIsIdempotent) {
  Fixture f;
  EXPECT_EQ(AnnotationSchemaVersion(f.db), 0);
  EXPECT_TRUE(ReadAnnotations(f.db).empty());  // tables absent: nothing
  EnsureSchema(f.db);
  EXPECT_EQ(AnnotationSchemaVersion(f.db), 1);
  EXPECT_TRUE(f.db.HasTable("treemorph_annotations"));
  EXPECT_EQ(f.db.TableColumns("treemorph_annotations"),
            (std::vector<std::string>{"annotation_id", "image_id", "kind",
                                      "tree_id", "shape_type", "points",
                                      "is_proposal", "source"}));
  EXPECT_EQ(f.Count("SELECT COUNT(*) FROM sqlite_master WHERE name = "
                    "'treemorph_annotations_image_id'"),
            1);
  ReplaceAnnotationsForImage(f.db, "front/000001.png", {Trunk("T-01")});
  const int64_t changes_before = f.Count("SELECT total_changes()");
  EnsureSchema(f.db);
  EnsureSchema(f.db);
  EXPECT_EQ(f.Count("SELECT total_changes()"), changes_before);  // no-op
  EXPECT_EQ(f.Count("SELECT COUNT(*) FROM treemorph_schema"), 1);
  EXPECT_EQ(ReadAnnotations(f.db).size(), 1u);
  // The stock tables are untouched: the database still opens as COLMAP 3.8.
  f.db.Close();
  Database again(f.path, DatabaseMode::kReadOnly);
  EXPECT_EQ(AnnotationSchemaVersion(again), 1);
  EnsureSchema(again);  // up to date: fine even read-only
}

TEST(AnnotationStore, ReplaceAndReadByImageName) {
  Fixture f;
  const std::vector<LabelMeShape> shapes = {
      Trunk("T-07"),
      Shape(AnnotationKind::kGround, "T-07", "rectangle",
            {{0.0, 400.0}, {639.0, 479.0}}),
      Shape(AnnotationKind::kOther, "", "point", {{5.0, 5.0}}),  // not stored
      Shape(AnnotationKind::kTrunk, "T-07", "polygon",
            {{1.0, 1.0}, {2.0, 1.0}, {2.0, 2.0}}, /*is_proposal=*/true),
  };
  EXPECT_EQ(ReplaceAnnotationsForImage(f.db, "front/000001.png", shapes,
                                       "front/annotations/000001.json"),
            3);
  EXPECT_EQ(ReplaceAnnotationsForImage(f.db, "front/000002.png",
                                       {Trunk("T-08", 300.0)}),
            1);
  const auto all = ReadAnnotations(f.db);
  ASSERT_EQ(all.size(), 4u);
  // Ordered by image name, then insertion.
  EXPECT_EQ(all[0].image_name, "front/000001.png");
  EXPECT_EQ(all[0].image_id, f.db.ImageIdsByName().at("front/000001.png"));
  EXPECT_EQ(all[0].image_id, 2u);
  EXPECT_EQ(all[0].shape.label, "trunk:T-07");
  EXPECT_EQ(all[0].shape.kind, AnnotationKind::kTrunk);
  EXPECT_EQ(all[0].shape.tree_id, "T-07");
  EXPECT_EQ(all[0].shape.shape_type, "polygon");
  EXPECT_EQ(all[0].shape.points, shapes[0].points);  // bit-exact, OpenCV px
  EXPECT_FALSE(all[0].shape.is_proposal);
  EXPECT_EQ(all[0].source, "front/annotations/000001.json");
  EXPECT_EQ(all[1].shape.label, "ground:T-07");
  EXPECT_EQ(all[1].shape.kind, AnnotationKind::kGround);
  EXPECT_EQ(all[1].shape.shape_type, "rectangle");
  EXPECT_EQ(all[1].shape.points, shapes[1].points);
  EXPECT_TRUE(all[2].shape.is_proposal);
  EXPECT_EQ(all[3].image_name, "front/000002.png");
  EXPECT_EQ(all[3].shape.tree_id, "T-08");
  EXPECT_EQ(all[3].source, "");  // NULL
  const AnnotationCounts counts = CountAnnotations(f.db);
  EXPECT_EQ(counts.trunk, 3);
  EXPECT_EQ(counts.ground, 1);

  // Re-import replaces, never duplicates.
  EXPECT_EQ(ReplaceAnnotationsForImage(f.db, "front/000001.png",
                                       {Trunk("T-07", 110.0)}),
            1);
  EXPECT_EQ(ReplaceAnnotationsForImage(f.db, "front/000001.png",
                                       {Trunk("T-07", 120.0)}),
            1);
  const auto one = ReadAnnotationsForImage(f.db, "front/000001.png");
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].shape.points[0].x(), 120.0);
  EXPECT_EQ(ReadAnnotationsForImage(f.db, "front/000002.png").size(), 1u);
  EXPECT_EQ(ReadAnnotations(f.db).size(), 2u);
  // An empty list clears the image.
  EXPECT_EQ(ReplaceAnnotationsForImage(f.db, "front/000001.png", {}), 0);
  EXPECT_TRUE(ReadAnnotationsForImage(f.db, "front/000001.png").empty());
}

TEST(AnnotationStore, RejectsBadShapesAndChangesNothing) {
  Fixture f;
  ReplaceAnnotationsForImage(f.db, "front/000001.png", {Trunk("T-01")});
  const auto before = ReadAnnotations(f.db);
  ExpectInputErrorAt(f.path,
                     [&] {
                       ReplaceAnnotationsForImage(f.db, "front/999.png",
                                                  {Trunk("T-01")});
                     },
                     {"no image named 'front/999.png' in the database"});
  ExpectInputErrorAt(f.path,
                     [&] { ReadAnnotationsForImage(f.db, "front/999.png"); },
                     {"no image named 'front/999.png'"});
  const std::string image = "front/000001.png";
  ExpectInputErrorAt(
      f.path,
      [&] {
        ReplaceAnnotationsForImage(
            f.db, image,
            {Trunk("T-02"), Shape(AnnotationKind::kTrunk, "T-02", "polygon",
                                  {{1, 1}, {2, 2}}, true)});
      },
      {"image 'front/000001.png', shape 1 ('trunk:T-02'): a trunk "
       "polygon needs at least 3 points, has 2"});
  ExpectInputErrorAt(
      f.path, [&] { ReplaceAnnotationsForImage(f.db, image, {Trunk("T 02")}); },
      {"invalid tree id 'T 02'"});
  ExpectInputErrorAt(
      f.path, [&] { ReplaceAnnotationsForImage(f.db, image, {Trunk("")}); },
      {"invalid tree id ''"});
  ExpectInputErrorAt(f.path,
                     [&] {
                       ReplaceAnnotationsForImage(
                           f.db, image, {Trunk("T-02"), Trunk("T-02", 5)});
                     },
                     {"a second trunk shape for tree 'T-02'"});
  ExpectInputErrorAt(
      f.path,
      [&] {
        ReplaceAnnotationsForImage(
            f.db, image,
            {Shape(AnnotationKind::kGround, "T-02", "point",
                   {{std::numeric_limits<double>::quiet_NaN(), 1.0}})});
      },
      {"non-finite point"});
  ExpectInputErrorAt(
      f.path,
      [&] {
        ReplaceAnnotationsForImage(
            f.db, image,
            {Shape(AnnotationKind::kGround, "T-02", "polygon", {})});
      },
      {"no points"});
  ExpectInputErrorAt(
      f.path,
      [&] {
        ReplaceAnnotationsForImage(
            f.db, image,
            {Shape(AnnotationKind::kGround, "T-02", "", {{1, 1}})});
      },
      {"empty shape_type"});
  const auto after = ReadAnnotations(f.db);
  ASSERT_EQ(after.size(), before.size());
  EXPECT_EQ(after[0].annotation_id, before[0].annotation_id);
  EXPECT_EQ(after[0].shape.points, before[0].shape.points);
}

TEST(AnnotationStore, WriteIsOneTransaction) {
  Fixture f;
  ReplaceAnnotationsForImage(f.db, "front/000001.png", {Trunk("T-01")});
  // Make the second insert fail inside SQLite, after the delete and the first
  // insert have run: the whole replacement must roll back.
  f.db.Execute(
      "CREATE TRIGGER fail_t3 BEFORE INSERT ON treemorph_annotations "
      "WHEN NEW.tree_id = 'T-03' BEGIN SELECT RAISE(ABORT, 'boom'); END");
  EXPECT_THROW(ReplaceAnnotationsForImage(f.db, "front/000001.png",
                                          {Trunk("T-02"), Trunk("T-03")}),
               InputError);
  const auto after = ReadAnnotations(f.db);
  ASSERT_EQ(after.size(), 1u);
  EXPECT_EQ(after[0].shape.tree_id, "T-01");
}

TEST(AnnotationStore, TableConstraintsHold) {
  Fixture f;
  EnsureSchema(f.db);
  const std::string blob = "zeroblob(16)";
  // kind outside ('trunk', 'ground').
  EXPECT_THROW(f.db.Execute("INSERT INTO treemorph_annotations(image_id, kind, "
                            "tree_id, shape_type, points) VALUES(1, 'leaf', "
                            "'T', 'polygon', " +
                            blob + ")"),
               InputError);
  // image_id must exist (foreign key, foreign_keys=ON).
  EXPECT_THROW(f.db.Execute("INSERT INTO treemorph_annotations(image_id, kind, "
                            "tree_id, shape_type, points) VALUES(77, 'trunk', "
                            "'T', 'polygon', " +
                            blob + ")"),
               InputError);
  // UNIQUE(image_id, kind, tree_id, is_proposal).
  const std::string insert =
      "INSERT INTO treemorph_annotations(image_id, kind, tree_id, shape_type, "
      "points) VALUES(1, 'trunk', 'T', 'polygon', " +
      blob + ")";
  f.db.Execute(insert);
  EXPECT_THROW(f.db.Execute(insert), InputError);
  EXPECT_EQ(f.Count("SELECT COUNT(*) FROM treemorph_annotations"), 1);
}

TEST(AnnotationStore, DeletingAnImageCascades) {
  Fixture f;
  ReplaceAnnotationsForImage(f.db, "front/000001.png",
                             {Trunk("T-01"), Trunk("T-02")});
  ReplaceAnnotationsForImage(f.db, "front/000002.png", {Trunk("T-01")});
  EXPECT_EQ(ReadAnnotations(f.db).size(), 3u);
  f.db.Execute("DELETE FROM images WHERE name = 'front/000001.png'");
  const auto left = ReadAnnotations(f.db);
  ASSERT_EQ(left.size(), 1u);
  EXPECT_EQ(left[0].image_name, "front/000002.png");
  EXPECT_EQ(f.Count("SELECT COUNT(*) FROM treemorph_annotations"), 1);
}

TEST(AnnotationStore, SchemaVersionsNewerOrUnknownAreRejected) {
  Fixture f;
  ReplaceAnnotationsForImage(f.db, "front/000001.png", {Trunk("T-01")});
  f.db.Execute("UPDATE treemorph_schema SET version = 2");
  const std::string newer =
      "treemorph tables have schema version 2, newer than this treemorph "
      "understands (1)";
  ExpectInputErrorAt(f.path, [&] { EnsureSchema(f.db); }, {newer});
  ExpectInputErrorAt(f.path, [&] { ReadAnnotations(f.db); }, {newer});
  ExpectInputErrorAt(f.path, [&] { CountAnnotations(f.db); }, {newer});
  ExpectInputErrorAt(f.path,
                     [&] {
                       ReplaceAnnotationsForImage(f.db, "front/000001.png",
                                                  {Trunk("T-01")});
                     },
                     {newer});
  f.db.Execute("UPDATE treemorph_schema SET version = 0");
  ExpectInputErrorAt(f.path, [&] { EnsureSchema(f.db); },
                     {"unknown schema version 0"});
  ExpectInputErrorAt(f.path, [&] { MigrateAnnotationSchema(f.db, 3); },
                     {"unknown schema version 3"});
  f.db.Execute("UPDATE treemorph_schema SET version = 1");
  MigrateAnnotationSchema(f.db, 1);  // current: nothing to do
  EXPECT_EQ(AnnotationSchemaVersion(f.db), 1);
  f.db.Execute("INSERT INTO treemorph_schema VALUES(1)");
  ExpectInputErrorAt(f.path, [&] { AnnotationSchemaVersion(f.db); },
                     {"treemorph_schema holds 2 rows"});
}

TEST(AnnotationStore, CorruptPointsBlobNamesTheRow) {
  Fixture f;
  ReplaceAnnotationsForImage(f.db, "front/000001.png", {Trunk("T-01")});
  f.db.Execute("UPDATE treemorph_annotations SET points = zeroblob(17)");
  ExpectInputErrorAt(f.path, [&] { ReadAnnotations(f.db); },
                     {"treemorph_annotations (annotation_id 1): points blob of "
                      "17 bytes is not a list of float64 (x, y) pairs"});
}

TEST(AnnotationStore, ReadOnlyDatabaseWithoutTables) {
  Fixture f;
  f.db.Close();
  Database db(f.path, DatabaseMode::kReadOnly);
  EXPECT_TRUE(ReadAnnotations(db).empty());
  EXPECT_EQ(CountAnnotations(db).trunk, 0);
  ExpectInputErrorAt(f.path, [&] { EnsureSchema(db); },
                     {"cannot create the treemorph tables: database is "
                      "opened read-only"});
}

}  // namespace
}  // namespace treemorph
