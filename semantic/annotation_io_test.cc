#include "semantic/annotation_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;
using test::ExpectInputError;

// A database with one 640x480 camera and images 000000.png ... 000004.png.
std::string MakeDatabase(const test::TempDir& dir) {
  const std::string path = dir / "database.db";
  Database db(path, DatabaseMode::kCreate);
  DatabaseCamera camera;
  camera.model_id = 1;
  camera.width = 640;
  camera.height = 480;
  camera.params = {615, 615, 320, 240};
  const camera_t cid = db.WriteCamera(camera);
  for (int i = 0; i < 5; ++i) {
    DatabaseImage image;
    image.name = "00000" + std::to_string(i) + ".png";
    image.camera_id = cid;
    db.WriteImage(image);
  }
  return path;
}

std::string LabelMeJson(const std::string& image_path,
                        const std::string& shapes, int w = 640, int h = 480) {
  return "{\"version\": \"5.3.1\", \"flags\": {}, \"shapes\": [" + shapes +
         "], \"imagePath\": \"" + image_path +
         "\", \"imageData\": null, \"imageWidth\": " + std::to_string(w) +
         ", \"imageHeight\": " + std::to_string(h) + "}";
}

std::string Polygon(const std::string& label, const std::string& points =
                                                  "[[100, 100], [140, 100], "
                                                  "[140, 300], [100, 300]]") {
  return "{\"label\": \"" + label + "\", \"points\": " + points +
         ", \"group_id\": null, \"shape_type\": \"polygon\", \"flags\": {}}";
}

void Write(const std::string& path, const std::string& text) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path) << text;
}

TEST(AnnotationIo, LabelMeImportTwiceGivesNoDuplicates) {
  test::TempDir dir;
  const std::string db_path = MakeDatabase(dir);
  Write(dir / "ann/000001.json",
        LabelMeJson(
            "../color/000001.png",
            Polygon("trunk:T-01") + "," +
                Polygon("ground:T-01", "[[0, 400], [639, 400], [639, 479]]")));
  Write(dir / "ann/000003.json",
        LabelMeJson("../color/000003.png",
                    Polygon("trunk:T-02") + "," + Polygon("leaf")));
  for (int round = 0; round < 2; ++round) {
    Database db(db_path, DatabaseMode::kReadWrite);
    const ImportReport r =
        ImportAnnotations(db, ReadLabelMeDirectory(dir / "ann"));
    EXPECT_EQ(r.num_files, 2);
    EXPECT_EQ(r.num_images, 2);
    EXPECT_EQ(r.num_trunk, 2);
    EXPECT_EQ(r.num_ground, 1);
    EXPECT_EQ(r.num_other_ignored, 1);
    const AnnotationCounts c = CountAnnotations(db);
    EXPECT_EQ(c.trunk, 2);
    EXPECT_EQ(c.ground, 1);
    EXPECT_EQ(ReadAnnotations(db).size(), 3u);
  }
  // Re-import of a changed file replaces that image's shapes.
  Write(dir / "ann2/000001.json",
        LabelMeJson("000001.png", Polygon("trunk:T-09")));
  Database db(db_path, DatabaseMode::kReadWrite);
  ImportAnnotations(db, ReadAnnotationSource(dir / "ann2"));
  const auto one = ReadAnnotationsForImage(db, "000001.png");
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].shape.tree_id, "T-09");
  EXPECT_EQ(CountAnnotations(db).trunk, 2);  // T-09 + T-02
}

TEST(AnnotationIo, UnknownImageIsRejectedWithFileAndShape) {
  test::TempDir dir;
  const std::string db_path = MakeDatabase(dir);
  Write(dir / "ann/000001.json",
        LabelMeJson("000001.png", Polygon("trunk:T-01")));
  Write(dir / "ann/000777.json",
        LabelMeJson("../color/000777.png", Polygon("trunk:T-07")));
  Database db(db_path, DatabaseMode::kReadWrite);
  ExpectInputError(
      [&] { ImportAnnotations(db, ReadLabelMeDirectory(dir / "ann")); },
      {"000777.json", "shape 0", "trunk:T-07", "000777.png",
       "not in the database"});
  // One transaction: the valid file was not imported either.
  EXPECT_EQ(CountAnnotations(db).trunk, 0);
}

TEST(AnnotationIo, InvalidShapesAreRejectedWithFileAndShape) {
  test::TempDir dir;
  struct Case {
    std::string shapes;
    std::vector<std::string> expected;
  };
  const std::vector<Case> cases = {
      {Polygon("trunk:T-01", "[[100, 100], [700, 100], [140, 300]]"),
       {"shape 0", "trunk:T-01", "outside"}},
      {Polygon("leaf") + "," +
           Polygon("trunk:T-01", "[[100, 100], [140, 300]]"),
       {"shape 1", "trunk:T-01"}},
      {Polygon("trunk:T 01"), {"shape 0", "invalid tree id"}},
      {Polygon("ground:"), {"shape 0", "empty tree id"}},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string folder = dir / ("case" + std::to_string(i));
    Write(folder + "/000001.json", LabelMeJson("000001.png", cases[i].shapes));
    std::vector<std::string> expected = cases[i].expected;
    expected.push_back("000001.json");
    ExpectInputError([&] { ReadLabelMeDirectory(folder); }, expected);
  }
  ExpectInputError([&] { ReadLabelMeDirectory(dir / "missing"); },
                   {"missing", "not a folder"});
  fs::create_directories(dir / "empty");
  ExpectInputError([&] { ReadLabelMeDirectory(dir / "empty"); },
                   {"empty", "no .json"});
}

TEST(AnnotationIo, ImageSizeMustMatchTheCamera) {
  test::TempDir dir;
  const std::string db_path = MakeDatabase(dir);
  Write(dir / "ann/000001.json",
        LabelMeJson("000001.png", Polygon("trunk:T-01"), 1280, 720));
  Database db(db_path, DatabaseMode::kReadWrite);
  ExpectInputError(
      [&] { ImportAnnotations(db, ReadLabelMeDirectory(dir / "ann")); },
      {"000001.json", "1280x720", "640x480"});
}

TEST(AnnotationIo, ExportImportRoundTrip) {
  test::TempDir dir;
  const std::string db_path = MakeDatabase(dir);
  Write(dir / "ann/a.json",
        LabelMeJson(
            "000002.png",
            Polygon("trunk:T-01", "[[10.25, 20.5], [30, 20], [30, 90.75]]") +
                "," +
                "{\"label\": \"trunk:T-01\", \"points\": [[1, 2], [3, 4], "
                "[5, 9]], \"shape_type\": \"polygon\", \"flags\": "
                "{\"proposal\": true}}," +
                "{\"label\": \"ground:T-01\", \"points\": [[0, 300], "
                "[639, 479]], \"shape_type\": \"rectangle\"}"));
  Write(dir / "ann/b.json",
        LabelMeJson("../color/000004.png", Polygon("trunk:X_3")));
  std::vector<StoredAnnotation> first;
  {
    Database db(db_path, DatabaseMode::kReadWrite);
    ImportAnnotations(db, ReadLabelMeDirectory(dir / "ann"));
    first = ReadAnnotations(db);
    const ExportReport r = ExportAnnotations(db, dir / "out");
    EXPECT_EQ(r.num_files, 2);
    EXPECT_EQ(r.num_trunk, 3);
    EXPECT_EQ(r.num_ground, 1);
  }
  EXPECT_TRUE(fs::exists(dir / "out/000002.json"));
  EXPECT_TRUE(fs::exists(dir / "out/000004.json"));
  // Import the export into a fresh database: identical content.
  test::TempDir dir2;
  const std::string fresh = MakeDatabase(dir2);
  Database db(fresh, DatabaseMode::kReadWrite);
  ImportAnnotations(db, ReadLabelMeDirectory(dir / "out"));
  const std::vector<StoredAnnotation> second = ReadAnnotations(db);
  ASSERT_EQ(first.size(), second.size());
  for (size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(first[i].image_name, second[i].image_name);
    EXPECT_EQ(first[i].shape.label, second[i].shape.label);
    EXPECT_EQ(first[i].shape.kind, second[i].shape.kind);
    EXPECT_EQ(first[i].shape.tree_id, second[i].shape.tree_id);
    EXPECT_EQ(first[i].shape.shape_type, second[i].shape.shape_type);
    EXPECT_EQ(first[i].shape.is_proposal, second[i].shape.is_proposal);
    ASSERT_EQ(first[i].shape.points.size(), second[i].shape.points.size());
    for (size_t k = 0; k < first[i].shape.points.size(); ++k) {
      EXPECT_EQ(first[i].shape.points[k], second[i].shape.points[k]);
    }
  }
}

std::string Coco(const std::string& images, const std::string& annotations) {
  return "{\"images\": [" + images + "], \"annotations\": [" + annotations +
         "], \"categories\": [{\"id\": 1, \"name\": \"trunk\"}, {\"id\": 2, "
         "\"name\": \"Ground\"}, {\"id\": 3, \"name\": \"leaf\"}]}";
}

TEST(AnnotationIo, CocoImport) {
  test::TempDir dir;
  const std::string db_path = MakeDatabase(dir);
  const std::string coco = Coco(
      "{\"id\": 1, \"file_name\": \"color/000001.png\", \"width\": 640, "
      "\"height\": 480},"
      "{\"id\": 2, \"file_name\": \"000002.png\", \"width\": 640, \"height\": "
      "480, \"attributes\": {\"tree_id\": \"T-05\"}},"
      "{\"id\": 3, \"file_name\": \"000003__T-08.jpg\", \"width\": 640, "
      "\"height\": 480}",
      // tree id from the annotation's attributes (CVAT)
      "{\"id\": 10, \"image_id\": 1, \"category_id\": 1, \"segmentation\": "
      "[[100.5, 100.5, 140.5, 100.5, 140.5, 300.5]], \"attributes\": "
      "{\"tree_id\": \"T-01\"}},"
      // image-level attribute; ground from a bbox
      "{\"id\": 11, \"image_id\": 2, \"category_id\": 2, \"segmentation\": [], "
      "\"bbox\": [0, 400, 640, 80]},"
      // from the file name
      "{\"id\": 12, \"image_id\": 3, \"category_id\": 1, \"segmentation\": "
      "[[10, 10, 20, 10, 20, 50, 10, 50]]},"
      // other category: ignored
      "{\"id\": 13, \"image_id\": 3, \"category_id\": 3, \"segmentation\": "
      "[[10, 10, 20, 10, 20, 50]]}");
  Write(dir / "coco.json", coco);
  Database db(db_path, DatabaseMode::kReadWrite);
  const ImportReport r =
      ImportAnnotations(db, ReadAnnotationSource(dir / "coco.json"));
  EXPECT_EQ(r.num_images, 3);
  EXPECT_EQ(r.num_trunk, 2);
  EXPECT_EQ(r.num_ground, 1);
  const auto a1 = ReadAnnotationsForImage(db, "000001.png");
  ASSERT_EQ(a1.size(), 1u);
  EXPECT_EQ(a1[0].shape.tree_id, "T-01");
  ASSERT_EQ(a1[0].shape.points.size(), 3u);
  // COCO (corner at 0, 0) -> OpenCV (centre at 0, 0): -0.5.
  EXPECT_EQ(a1[0].shape.points[0], Eigen::Vector2d(100, 100));
  const auto a2 = ReadAnnotationsForImage(db, "000002.png");
  ASSERT_EQ(a2.size(), 1u);
  EXPECT_EQ(a2[0].shape.kind, AnnotationKind::kGround);
  EXPECT_EQ(a2[0].shape.tree_id, "T-05");
  EXPECT_EQ(a2[0].shape.shape_type, "rectangle");
  EXPECT_EQ(a2[0].shape.points[1], Eigen::Vector2d(639.5, 479.5));
  const auto a3 = ReadAnnotationsForImage(db, "000003.png");
  ASSERT_EQ(a3.size(), 1u);
  EXPECT_EQ(a3[0].shape.tree_id, "T-08");
  // Re-import: no duplicates.
  ImportAnnotations(db, ReadAnnotationSource(dir / "coco.json"));
  EXPECT_EQ(CountAnnotations(db).trunk, 2);
  EXPECT_EQ(CountAnnotations(db).ground, 1);
}

TEST(AnnotationIo, CocoRejectsBadAnnotations) {
  test::TempDir dir;
  const std::string image =
      "{\"id\": 1, \"file_name\": \"000001.png\", \"width\": 640, \"height\": "
      "480}";
  struct Case {
    std::string annotation;
    std::vector<std::string> expected;
  };
  const std::vector<Case> cases = {
      {"{\"id\": 5, \"image_id\": 1, \"category_id\": 1, \"segmentation\": "
       "[[1, 1, 2, 2, 3, 1]]}",
       {"annotation 0 (id 5)", "000001.png", "no tree id"}},
      {"{\"id\": 5, \"image_id\": 1, \"category_id\": 1, \"tree_id\": \"T 1\", "
       "\"segmentation\": [[1, 1, 2, 2, 3, 1]]}",
       {"annotation 0 (id 5)", "invalid tree id"}},
      {"{\"id\": 5, \"image_id\": 1, \"category_id\": 1, \"tree_id\": \"T1\", "
       "\"segmentation\": [[1, 1, 2, 2]]}",
       {"annotation 0 (id 5)", "at least 3 points"}},
      {"{\"id\": 5, \"image_id\": 1, \"category_id\": 1, \"tree_id\": \"T1\", "
       "\"segmentation\": [[1, 1, 2, 2, 900, 1]]}",
       {"annotation 0 (id 5)", "point 2", "outside"}},
      {"{\"id\": 5, \"image_id\": 1, \"category_id\": 1, \"tree_id\": \"T1\", "
       "\"segmentation\": {\"counts\": [1, 2], \"size\": [480, 640]}}",
       {"annotation 0 (id 5)", "RLE"}},
      {"{\"id\": 5, \"image_id\": 9, \"category_id\": 1, \"tree_id\": \"T1\", "
       "\"segmentation\": [[1, 1, 2, 2, 3, 1]]}",
       {"annotation 0 (id 5)", "unknown image_id 9"}},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string path = dir / ("coco" + std::to_string(i) + ".json");
    Write(path, Coco(image, cases[i].annotation));
    std::vector<std::string> expected = cases[i].expected;
    expected.push_back(path);
    ExpectInputError([&] { ReadCocoAnnotations(path); }, expected);
  }
}

TEST(AnnotationIo, MatchImageName) {
  const std::vector<std::string> names = {"000001.png", "sub/000002.jpg",
                                          "a/000003.png", "b/000003.png"};
  EXPECT_EQ(MatchImageName(names, "000001.png", "f"), "000001.png");
  EXPECT_EQ(MatchImageName(names, "../color/000001.png", "f"), "000001.png");
  EXPECT_EQ(MatchImageName(names, "000002", "f"), "sub/000002.jpg");
  EXPECT_EQ(MatchImageName(names, "000002.png", "f"), "sub/000002.jpg");
  EXPECT_EQ(MatchImageName(names, "000009.png", "f"), "");
  ExpectInputError([&] { MatchImageName(names, "000003.png", "ann.json"); },
                   {"ann.json", "matches 2"});
}

}  // namespace
}  // namespace treemorph
