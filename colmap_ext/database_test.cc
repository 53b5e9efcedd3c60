#include "colmap_ext/database.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <random>

#include "colmap_ext/error.h"
#include "colmap_ext/pixel_convention.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::ExpectInputErrorAt;
using test::TempDir;

// Runs SQL on a database file through a separate raw connection (to build
// malformed databases the Database class would refuse to write).
void RawSql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  EXPECT_EQ(rc, SQLITE_OK) << (error ? error : "") << " in " << sql;
  sqlite3_free(error);
  sqlite3_close(db);
}

DatabaseCamera Pinhole() {
  DatabaseCamera camera;
  camera.model_id = 1;
  camera.width = 640;
  camera.height = 480;
  camera.params = {615.0, 616.5, 320.0, 240.0};
  return camera;
}

// A database with one camera and images "b.png" (id 1) and "a.png" (id 2).
struct Fixture {
  TempDir dir{"treemorph_database_test"};
  std::string path = dir / "db.db";
  Database db{path, DatabaseMode::kCreate};
  camera_t camera_id = db.WriteCamera(Pinhole());
  image_t b = AddImage("b.png");
  image_t a = AddImage("a.png");

  image_t AddImage(const std::string& name) {
    DatabaseImage image;
    image.name = name;
    image.camera_id = camera_id;
    return db.WriteImage(image);
  }
};

Keypoints RandomKeypoints(int n, int cols, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(0.0f, 640.0f);
  Keypoints kp;
  kp.data.resize(n, cols);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < cols; ++c) kp.data(i, c) = u(*rng);
  }
  return kp;
}

TEST(PairId, MatchesColmapFormulaAndRoundTrips) {
  EXPECT_EQ(kMaxNumImages, 2147483647u);
  EXPECT_EQ(PairIdFromImageIds(1, 2), 2147483647ull + 2);
  EXPECT_EQ(PairIdFromImageIds(2, 1), PairIdFromImageIds(1, 2));
  EXPECT_EQ(PairIdFromImageIds(7, 3), 3ull * 2147483647ull + 7);
  EXPECT_TRUE(ShouldSwapImagePair(7, 3));
  EXPECT_FALSE(ShouldSwapImagePair(3, 7));
  std::mt19937 rng(5);
  std::uniform_int_distribution<uint32_t> id(1, 2147483646u);
  for (int i = 0; i < 1000; ++i) {
    const image_t a = id(rng), b = id(rng);
    if (a == b) continue;
    const auto [lo, hi] = ImageIdsFromPairId(PairIdFromImageIds(a, b));
    EXPECT_EQ(lo, std::min(a, b));
    EXPECT_EQ(hi, std::max(a, b));
  }
  const auto [lo, hi] =
      ImageIdsFromPairId(PairIdFromImageIds(2147483646u, 2147483645u));
  EXPECT_EQ(lo, 2147483645u);
  EXPECT_EQ(hi, 2147483646u);
}

TEST(Database, CreateWritesColmapSchemaAndPragmas) {
  TempDir dir;
  const std::string path = dir / "new.db";
  {
    Database db(path, DatabaseMode::kCreate);
    EXPECT_EQ(db.UserVersion(), 3800);
    for (const char* t : {"cameras", "images", "keypoints", "descriptors",
                          "matches", "two_view_geometries"}) {
      EXPECT_TRUE(db.HasTable(t)) << t;
    }
    EXPECT_EQ(db.TableColumns("images"),
              (std::vector<std::string>{
                  "image_id", "name", "camera_id", "prior_qw", "prior_qx",
                  "prior_qy", "prior_qz", "prior_tx", "prior_ty", "prior_tz"}));
    EXPECT_EQ(
        db.TableColumns("two_view_geometries"),
        (std::vector<std::string>{"pair_id", "rows", "cols", "data", "config",
                                  "F", "E", "H", "qvec", "tvec"}));
    Statement journal = db.Prepare("PRAGMA journal_mode");
    ASSERT_TRUE(journal.Step());
    EXPECT_EQ(journal.ColumnText(0), "wal");
    Statement fk = db.Prepare("PRAGMA foreign_keys");
    ASSERT_TRUE(fk.Step());
    EXPECT_EQ(fk.ColumnInt64(0), 1);
    // The COLMAP image id constraint is there.
    EXPECT_THROW(db.Execute("INSERT INTO cameras VALUES(1, 1, 2, 2, NULL, 0);"
                            "INSERT INTO images(image_id, name, camera_id) "
                            "VALUES(2147483647, 'x', 1)"),
                 InputError);
  }
  // Opening an existing COLMAP database in kCreate mode keeps its contents.
  {
    Database db(path, DatabaseMode::kCreate);
    EXPECT_EQ(db.NumCameras(), 1);
    EXPECT_EQ(db.NumImages(), 0);
  }
}

TEST(Database, CamerasRoundTripEveryModel) {
  Fixture f;
  EXPECT_EQ(f.camera_id, 1u);
  const int counts[] = {3, 4, 4, 5, 8, 8, 12, 5, 4, 5, 12};
  std::vector<camera_t> ids;
  for (int model = 0; model <= 10; ++model) {
    DatabaseCamera c;
    c.model_id = model;
    c.width = 100 + model;
    c.height = 50 + model;
    for (int i = 0; i < counts[model]; ++i) c.params.push_back(0.1 * i + model);
    c.prior_focal_length = model % 2 == 0;
    if (model == 4) c.camera_id = 42;  // explicit id
    ids.push_back(f.db.WriteCamera(c));
  }
  EXPECT_EQ(ids[4], 42u);
  EXPECT_EQ(f.db.NumCameras(), 12);
  for (int model = 0; model <= 10; ++model) {
    const auto c = f.db.ReadCamera(ids[model]);
    ASSERT_TRUE(c.has_value());
    EXPECT_EQ(c->model_id, model);
    EXPECT_EQ(c->width, 100u + model);
    EXPECT_EQ(c->height, 50u + model);
    ASSERT_EQ(static_cast<int>(c->params.size()), counts[model]);
    for (int i = 0; i < counts[model]; ++i) {
      EXPECT_EQ(c->params[i], 0.1 * i + model);  // bit-exact
    }
    EXPECT_EQ(c->prior_focal_length, model % 2 == 0);
  }
  DatabaseCamera updated = *f.db.ReadCamera(f.camera_id);
  updated.params[0] = 700.0;
  f.db.UpdateCamera(updated);
  EXPECT_EQ(f.db.ReadCamera(f.camera_id)->params[0], 700.0);
  EXPECT_FALSE(f.db.ReadCamera(999).has_value());

  DatabaseCamera bad = Pinhole();
  bad.model_id = 11;
  ExpectInputErrorAt(f.path, [&] { f.db.WriteCamera(bad); },
                     {"unknown camera model id 11"});
  bad = Pinhole();
  bad.params.pop_back();
  ExpectInputErrorAt(f.path, [&] { f.db.WriteCamera(bad); },
                     {"PINHOLE needs 4 parameters, got 3"});
  bad = Pinhole();
  bad.camera_id = 4242;
  ExpectInputErrorAt(f.path, [&] { f.db.UpdateCamera(bad); },
                     {"no camera with camera_id 4242"});
}

TEST(Database, ImagesAreMappedByNameWithPriors) {
  Fixture f;
  // Ids follow insertion order, not names.
  EXPECT_EQ(f.b, 1u);
  EXPECT_EQ(f.a, 2u);
  DatabaseImage c;
  c.image_id = 10;
  c.name = "sub/c.png";
  c.camera_id = f.camera_id;
  c.prior_qvec = Eigen::Vector4d(1, 0, 0, 0);
  c.prior_tvec = Eigen::Vector3d(1.5, -2.0, 3.25);
  EXPECT_EQ(f.db.WriteImage(c), 10u);

  const std::vector<DatabaseImage> images = f.db.ReadAllImages();
  ASSERT_EQ(images.size(), 3u);
  EXPECT_EQ(images[0].name, "a.png");
  EXPECT_EQ(images[0].image_id, 2u);
  EXPECT_EQ(images[1].name, "b.png");
  EXPECT_EQ(images[2].name, "sub/c.png");
  EXPECT_EQ(images[2].prior_tvec, c.prior_tvec);
  EXPECT_EQ(images[2].prior_qvec, c.prior_qvec);
  // Unset priors are NaN in memory and NULL in the database.
  EXPECT_TRUE(images[0].prior_qvec.array().isNaN().all());
  EXPECT_TRUE(images[0].prior_tvec.array().isNaN().all());
  Statement nulls = f.db.Prepare(
      "SELECT COUNT(*) FROM images WHERE prior_qw IS NULL AND prior_tz IS "
      "NULL");
  ASSERT_TRUE(nulls.Step());
  EXPECT_EQ(nulls.ColumnInt64(0), 2);

  const auto ids = f.db.ImageIdsByName();
  EXPECT_EQ(ids.at("a.png"), 2u);
  EXPECT_EQ(ids.at("b.png"), 1u);
  EXPECT_EQ(ids.at("sub/c.png"), 10u);
  EXPECT_EQ(f.db.ReadImageWithName("sub/c.png")->image_id, 10u);
  EXPECT_FALSE(f.db.ReadImageWithName("nope.png").has_value());

  DatabaseImage renamed = *f.db.ReadImage(f.a);
  renamed.name = "a2.png";
  f.db.UpdateImage(renamed);
  EXPECT_EQ(f.db.ReadImage(f.a)->name, "a2.png");

  DatabaseImage dup;
  dup.name = "b.png";
  dup.camera_id = f.camera_id;
  ExpectInputErrorAt(f.path, [&] { f.db.WriteImage(dup); },
                     {"an image named 'b.png' exists already"});
  DatabaseImage orphan;
  orphan.name = "orphan.png";
  orphan.camera_id = 77;
  ExpectInputErrorAt(f.path, [&] { f.db.WriteImage(orphan); },
                     {"camera_id 77, which does not exist"});
}

TEST(Database, KeypointsRoundTripAndConvertPixelConvention) {
  Fixture f;
  std::mt19937 rng(11);
  for (int cols : {2, 4, 6}) {
    const Keypoints kp = RandomKeypoints(37, cols, &rng);
    f.db.WriteKeypoints(f.a, kp);
    const Keypoints back = f.db.ReadKeypoints(f.a);
    EXPECT_EQ(back.cols(), cols);
    ASSERT_EQ(back.size(), 37);
    EXPECT_EQ(back.data, kp.data);  // bit-exact
    // OpenCV convention = COLMAP convention - 0.5 (pixel_convention.h).
    EXPECT_EQ(back.OpenCvPixel(5),
              Eigen::Vector2d(kp.data(5, 0) - 0.5, kp.data(5, 1) - 0.5));
    EXPECT_EQ(back.ColmapPixel(5),
              Eigen::Vector2d(kp.data(5, 0), kp.data(5, 1)));
  }
  // Rewriting replaced the row: one row, the last data.
  {
    Statement rows = f.db.Prepare("SELECT COUNT(*), cols FROM keypoints");
    ASSERT_TRUE(rows.Step());
    EXPECT_EQ(rows.ColumnInt64(0), 1);
    EXPECT_EQ(rows.ColumnInt64(1), 6);
    EXPECT_EQ(f.db.NumLiveStatements(), 1);  // this one
  }

  const std::vector<Eigen::Vector2d> cv_px = {{0.0, 0.0}, {319.5, 239.5}};
  const Keypoints from_cv = Keypoints::FromOpenCvPixels(cv_px);
  ASSERT_EQ(from_cv.cols(), 6);
  EXPECT_EQ(from_cv.ColmapPixel(0), Eigen::Vector2d(0.5, 0.5));
  EXPECT_EQ(from_cv.ColmapPixel(1), Eigen::Vector2d(320.0, 240.0));
  EXPECT_EQ(from_cv.data(1, 2), 1.0f);  // a11
  EXPECT_EQ(from_cv.data(1, 3), 0.0f);  // a12
  EXPECT_EQ(from_cv.data(1, 5), 1.0f);  // a22
  f.db.WriteKeypoints(f.b, from_cv);
  EXPECT_EQ(f.db.ReadKeypoints(f.b).OpenCvPixels(), cv_px);
  EXPECT_EQ(Keypoints::FromOpenCvPixels(cv_px, 4).data(1, 2), 1.0f);  // scale
  EXPECT_THROW(Keypoints::FromOpenCvPixels(cv_px, 3), std::invalid_argument);

  EXPECT_EQ(f.db.NumKeypoints(), 37 + 2);
  EXPECT_TRUE(f.db.ExistsKeypoints(f.a));
  const image_t c = f.AddImage("c.png");
  EXPECT_FALSE(f.db.ExistsKeypoints(c));
  EXPECT_EQ(f.db.ReadKeypoints(c).size(), 0);
  ExpectInputErrorAt(f.path, [&] { f.db.WriteKeypoints(99, from_cv); },
                     {"keypoints (image_id 99): no such image"});
  Keypoints bad_cols;
  bad_cols.data.resize(3, 5);
  EXPECT_THROW(f.db.WriteKeypoints(f.a, bad_cols), std::invalid_argument);
  EXPECT_EQ(f.db.NumLiveStatements(), 0);
}

TEST(Database, DescriptorsRoundTrip) {
  Fixture f;
  std::mt19937 rng(3);
  DescriptorMatrix d(20, 128);
  for (int i = 0; i < d.size(); ++i) d.data()[i] = rng() % 256;
  f.db.WriteDescriptors(f.b, d);
  EXPECT_EQ(f.db.ReadDescriptors(f.b), d);
  DescriptorMatrix d2 = d.topRows(5);
  f.db.WriteDescriptors(f.b, d2);
  EXPECT_EQ(f.db.ReadDescriptors(f.b), d2);
  EXPECT_TRUE(f.db.ExistsDescriptors(f.b));
  EXPECT_FALSE(f.db.ExistsDescriptors(f.a));
  EXPECT_EQ(f.db.ReadDescriptors(f.a).rows(), 0);
}

TEST(Database, MatchesStoreSmallerImageIdInColumnZero) {
  Fixture f;  // b = 1, a = 2
  MatchMatrix m(3, 2);
  m << 10, 20, 11, 21, 12, 22;     // (keypoint in a, keypoint in b)
  f.db.WriteMatches(f.a, f.b, m);  // id1 = 2 > id2 = 1: swapped on disk

  // On disk: pair_id of (1, 2), column 0 = image 1 = b.
  Statement raw = f.db.Prepare("SELECT pair_id, rows, cols, data FROM matches");
  ASSERT_TRUE(raw.Step());
  EXPECT_EQ(raw.ColumnInt64(0), int64_t{2147483647} + 2);
  EXPECT_EQ(raw.ColumnInt64(1), 3);
  EXPECT_EQ(raw.ColumnInt64(2), 2);
  size_t bytes = 0;
  const auto* data = static_cast<const uint32_t*>(raw.ColumnBlob(3, &bytes));
  ASSERT_EQ(bytes, 3 * 2 * sizeof(uint32_t));
  EXPECT_EQ(data[0], 20u);
  EXPECT_EQ(data[1], 10u);
  EXPECT_EQ(data[4], 22u);
  EXPECT_EQ(data[5], 12u);

  EXPECT_EQ(f.db.ReadMatches(f.a, f.b), m);  // order of the call
  const MatchMatrix swapped = f.db.ReadMatches(f.b, f.a);
  EXPECT_EQ(swapped.col(0), m.col(1));
  EXPECT_EQ(swapped.col(1), m.col(0));
  const auto all = f.db.ReadAllMatches();
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].image_id1, 1u);
  EXPECT_EQ(all[0].image_id2, 2u);
  EXPECT_EQ(all[0].matches, swapped);

  // Rewriting replaces; writing in the other order gives the same row.
  f.db.WriteMatches(f.b, f.a, swapped.topRows(2));
  EXPECT_EQ(f.db.ReadMatches(f.a, f.b), m.topRows(2));
  EXPECT_EQ(f.db.NumMatchedPairs(), 1);
  EXPECT_TRUE(f.db.ExistsMatches(f.b, f.a));
  EXPECT_EQ(f.db.ReadMatches(f.a, 77).rows(), 0);
  EXPECT_THROW(f.db.WriteMatches(f.a, f.a, m), std::invalid_argument);
}

TwoViewGeometry SampleGeometry() {
  TwoViewGeometry g;
  g.config = static_cast<int>(TwoViewConfig::kCalibrated);
  g.inlier_matches.resize(2, 2);
  g.inlier_matches << 1, 2, 3, 4;
  Eigen::Matrix3d F;
  F << 1, 2, 3, 4, 5, 6, 7, 8, 9.5;
  g.F = F;
  g.E = 2.0 * F;
  Eigen::Matrix3d H;
  H << 1.1, 0.01, 5, -0.02, 0.95, -3, 1e-4, 2e-4, 1;
  g.H = H;
  const Eigen::Quaterniond q(
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  g.qvec = Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
  g.tvec = Eigen::Vector3d(0.5, -0.25, 1.0);
  return g;
}

TEST(Database, TwoViewGeometryRowMajorAndInvertedForSwappedPairs) {
  Fixture f;  // b = 1, a = 2
  const TwoViewGeometry g = SampleGeometry();
  // Stored for (1, 2) as given: F blob is row-major.
  f.db.WriteTwoViewGeometry(f.b, f.a, g);
  {
    Statement raw =
        f.db.Prepare("SELECT F, qvec, config FROM two_view_geometries");
    ASSERT_TRUE(raw.Step());
    size_t bytes = 0;
    const auto* F = static_cast<const double*>(raw.ColumnBlob(0, &bytes));
    ASSERT_EQ(bytes, 72u);
    EXPECT_EQ(F[1], 2.0);  // F(0, 1)
    EXPECT_EQ(F[3], 4.0);  // F(1, 0)
    const auto* q = static_cast<const double*>(raw.ColumnBlob(1, &bytes));
    ASSERT_EQ(bytes, 32u);
    EXPECT_EQ(q[0], (*g.qvec)(0));  // w first
    EXPECT_EQ(raw.ColumnInt64(2), 2);
  }
  const auto same = f.db.ReadTwoViewGeometry(f.b, f.a);
  ASSERT_TRUE(same.has_value());
  EXPECT_EQ(same->config, g.config);
  EXPECT_EQ(same->inlier_matches, g.inlier_matches);
  EXPECT_EQ(*same->F, *g.F);
  EXPECT_EQ(*same->E, *g.E);
  EXPECT_EQ(*same->H, *g.H);
  EXPECT_EQ(*same->qvec, *g.qvec);
  EXPECT_EQ(*same->tvec, *g.tvec);

  // Read in the other order: the inverse geometry.
  const auto inv = f.db.ReadTwoViewGeometry(f.a, f.b);
  ASSERT_TRUE(inv.has_value());
  EXPECT_EQ(*inv->F, g.F->transpose());
  EXPECT_EQ(*inv->E, g.E->transpose());
  EXPECT_TRUE((*inv->H * *g.H).isApprox(Eigen::Matrix3d::Identity(), 1e-12));
  EXPECT_EQ(inv->inlier_matches.col(0), g.inlier_matches.col(1));
  EXPECT_EQ(inv->inlier_matches.col(1), g.inlier_matches.col(0));
  // Poses compose to identity: cam1_from_cam2 * cam2_from_cam1.
  const Eigen::Quaterniond q((*g.qvec)(0), (*g.qvec)(1), (*g.qvec)(2),
                             (*g.qvec)(3));
  const Eigen::Quaterniond qi((*inv->qvec)(0), (*inv->qvec)(1), (*inv->qvec)(2),
                              (*inv->qvec)(3));
  EXPECT_LT((qi * q).vec().norm(), 1e-12);
  const Eigen::Vector3d x(0.3, -1.2, 4.0);
  EXPECT_LT(((qi * (q * x + *g.tvec) + *inv->tvec) - x).norm(), 1e-12);

  // Writing the inverse for the swapped order stores the same row.
  f.db.WriteTwoViewGeometry(f.a, f.b, *inv);
  const auto again = f.db.ReadTwoViewGeometry(f.b, f.a);
  EXPECT_TRUE(again->F->isApprox(*g.F, 1e-15));
  EXPECT_TRUE(again->H->isApprox(*g.H, 1e-12));
  EXPECT_LT((*again->tvec - *g.tvec).norm(), 1e-12);
  EXPECT_EQ(f.db.NumVerifiedPairs(), 1);
  EXPECT_EQ(f.db.ReadAllTwoViewGeometries().size(), 1u);
  EXPECT_FALSE(f.db.ReadTwoViewGeometry(f.a, 55).has_value());
}

TEST(Database, TwoViewGeometryNullAndEmptyBlobs) {
  Fixture f;
  TwoViewGeometry g;
  g.config = static_cast<int>(TwoViewConfig::kDegenerate);
  f.db.WriteTwoViewGeometry(f.a, f.b, g);
  auto back = f.db.ReadTwoViewGeometry(f.a, f.b);
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->config, 1);
  EXPECT_EQ(back->inlier_matches.rows(), 0);
  EXPECT_FALSE(back->F || back->E || back->H || back->qvec || back->tvec);
  EXPECT_EQ(f.db.NumVerifiedPairs(), 0);
  // Zero-length blobs read as absent too; H singular stays as is on invert.
  f.db.Execute("UPDATE two_view_geometries SET F = X'', H = zeroblob(72)");
  back = f.db.ReadTwoViewGeometry(f.a, f.b);
  EXPECT_FALSE(back->F.has_value());
  ASSERT_TRUE(back->H.has_value());
  EXPECT_TRUE(back->H->isZero());
  EXPECT_TRUE(IsValidTwoViewConfig(8));
  EXPECT_FALSE(IsValidTwoViewConfig(9));
  EXPECT_FALSE(IsValidTwoViewConfig(-1));
}

TEST(Database, BlobOfWrongSizeNamesTableAndRow) {
  Fixture f;
  std::mt19937 rng(1);
  f.db.WriteKeypoints(f.a, RandomKeypoints(4, 6, &rng));
  DescriptorMatrix d = DescriptorMatrix::Zero(4, 128);
  f.db.WriteDescriptors(f.a, d);
  MatchMatrix m = MatchMatrix::Zero(4, 2);
  f.db.WriteMatches(f.a, f.b, m);
  TwoViewGeometry g = SampleGeometry();
  f.db.WriteTwoViewGeometry(f.a, f.b, g);

  f.db.Execute("UPDATE keypoints SET rows = 5");
  ExpectInputErrorAt(
      f.path, [&] { f.db.ReadKeypoints(f.a); },
      {"keypoints (image_id 2): blob of 96 bytes, expected 120"});
  f.db.Execute("UPDATE keypoints SET rows = 8, cols = 3");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadKeypoints(f.a); },
                     {"keypoints (image_id 2): 3 columns, expected 2, 4 or 6"});
  f.db.Execute("UPDATE descriptors SET cols = 127");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadDescriptors(f.a); },
                     {"descriptors (image_id 2): blob of 512 bytes"});
  f.db.Execute("UPDATE matches SET rows = 2, cols = 4");
  ExpectInputErrorAt(
      f.path, [&] { f.db.ReadMatches(f.a, f.b); },
      {"matches (pair_id 2147483649, images 1 and 2): 4 columns"});
  f.db.Execute("UPDATE matches SET rows = 3, cols = 2");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadAllMatches(); },
                     {"matches (pair_id 2147483649"});
  f.db.Execute("UPDATE two_view_geometries SET F = zeroblob(71)");
  ExpectInputErrorAt(
      f.path, [&] { f.db.ReadTwoViewGeometry(f.a, f.b); },
      {"two_view_geometries (pair_id 2147483649, images 1 and 2) "
       "F: blob of 71 bytes, expected 72"});
  f.db.Execute("UPDATE two_view_geometries SET F = NULL, tvec = zeroblob(16)");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadAllTwoViewGeometries(); },
                     {"tvec: blob of 16 bytes, expected 24"});
  f.db.Execute("UPDATE cameras SET params = zeroblob(24)");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadAllCameras(); },
                     {"cameras (camera_id 1): params blob of 24 bytes, "
                      "expected 32 for PINHOLE"});
  f.db.Execute("UPDATE cameras SET model = 99");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadCamera(1); },
                     {"cameras (camera_id 1): unknown camera model id 99"});
  f.db.Execute("UPDATE keypoints SET rows = -1");
  ExpectInputErrorAt(f.path, [&] { f.db.ReadKeypoints(f.a); },
                     {"invalid blob shape -1 x 3"});
  // Error paths finalised their statements.
  EXPECT_EQ(f.db.NumLiveStatements(), 0);
}

TEST(Database, TransactionsCommitOrRollBack) {
  Fixture f;
  {
    Transaction t(f.db);
    f.AddImage("rolled_back.png");
  }  // no Commit: rolled back
  EXPECT_FALSE(f.db.ReadImageWithName("rolled_back.png"));
  EXPECT_THROW(f.db.InTransaction([&] {
    f.AddImage("also_rolled_back.png");
    throw std::runtime_error("boom");
  }),
               std::runtime_error);
  EXPECT_FALSE(f.db.ReadImageWithName("also_rolled_back.png"));
  f.db.InTransaction([&] { f.AddImage("kept.png"); });
  EXPECT_TRUE(f.db.ReadImageWithName("kept.png"));
  {
    Transaction outer(f.db);
    f.AddImage("outer.png");
    {
      Transaction inner(f.db);
      f.AddImage("inner.png");
    }  // inner rolled back to its savepoint only
    outer.Commit();
  }
  EXPECT_TRUE(f.db.ReadImageWithName("outer.png"));
  EXPECT_FALSE(f.db.ReadImageWithName("inner.png"));
  // A failing write inside WriteKeypoints (unknown image) leaves no trace and
  // the connection usable.
  EXPECT_THROW(f.db.WriteKeypoints(1234, Keypoints()), InputError);
  Transaction t(f.db);
  f.AddImage("after.png");
  t.Commit();
  EXPECT_TRUE(f.db.ReadImageWithName("after.png"));
}

TEST(Database, ReadOnlyNeverCreatesNorWrites) {
  TempDir dir;
  const std::string missing = dir / "missing.db";
  ExpectInputErrorAt(missing,
                     [&] { Database db(missing, DatabaseMode::kReadOnly); },
                     {"database does not exist"});
  EXPECT_FALSE(fs::exists(missing));
  ExpectInputErrorAt(missing,
                     [&] { Database db(missing, DatabaseMode::kReadWrite); },
                     {"database does not exist"});
  EXPECT_FALSE(fs::exists(missing));

  const std::string path = dir / "db.db";
  {
    Database db(path, DatabaseMode::kCreate);
    db.WriteCamera(Pinhole());
    db.Checkpoint();
  }
  const auto size_before = fs::file_size(path);
  const auto time_before = fs::last_write_time(path);
  {
    Database db(path, DatabaseMode::kReadOnly);
    EXPECT_TRUE(db.read_only());
    EXPECT_EQ(db.NumCameras(), 1);
    ExpectInputErrorAt(path, [&] { db.WriteCamera(Pinhole()); },
                       {"database is opened read-only"});
    DatabaseImage image;
    image.name = "x.png";
    image.camera_id = 1;
    ExpectInputErrorAt(path, [&] { db.WriteImage(image); }, {"read-only"});
    ExpectInputErrorAt(path, [&] { db.WriteKeypoints(1, Keypoints()); },
                       {"read-only"});
    EXPECT_THROW(db.Execute("DELETE FROM cameras"), InputError);
  }
  EXPECT_EQ(fs::file_size(path), size_before);
  EXPECT_EQ(fs::last_write_time(path), time_before);
  Database db(path, DatabaseMode::kReadOnly);
  EXPECT_EQ(db.NumCameras(), 1);
}

TEST(Database, RejectsFilesThatAreNotColmapDatabases) {
  TempDir dir;
  const std::string text = dir / "notes.db";
  {
    std::ofstream out(text);
    out << "this is a text file, not a database\n";
    for (int i = 0; i < 100; ++i) out << "line " << i << "\n";
  }
  const std::string noise = dir / "noise.db";
  {
    std::mt19937 rng(7);
    std::ofstream out(noise, std::ios::binary);
    for (int i = 0; i < 8192; ++i) out.put(static_cast<char>(rng() % 256));
  }
  for (const std::string& path : {text, noise}) {
    for (DatabaseMode mode : {DatabaseMode::kReadOnly, DatabaseMode::kReadWrite,
                              DatabaseMode::kCreate}) {
      ExpectInputErrorAt(path, [&] { Database db(path, mode); },
                         {"not a COLMAP database: not an SQLite file"});
    }
  }
  // An SQLite file with other tables.
  const std::string other = dir / "other.sqlite";
  RawSql(other, "CREATE TABLE fruit(name TEXT); INSERT INTO fruit VALUES('a')");
  for (DatabaseMode mode :
       {DatabaseMode::kReadOnly, DatabaseMode::kReadWrite}) {
    ExpectInputErrorAt(
        other, [&] { Database db(other, mode); },
        {"not a COLMAP database: missing tables cameras, images, "
         "keypoints, descriptors, matches, two_view_geometries"});
  }
  ExpectInputErrorAt(
      other, [&] { Database db(other, DatabaseMode::kCreate); },
      {"not a COLMAP database: an SQLite file with other tables (fruit)"});
  // Only some COLMAP tables.
  const std::string partial = dir / "partial.db";
  { Database db(partial, DatabaseMode::kCreate); }
  RawSql(partial, "DROP TABLE matches");
  ExpectInputErrorAt(partial,
                     [&] { Database db(partial, DatabaseMode::kReadOnly); },
                     {"not a COLMAP database: missing table matches"});
  ExpectInputErrorAt(partial,
                     [&] { Database db(partial, DatabaseMode::kCreate); },
                     {"missing table matches"});
  // A newer COLMAP's images table (no prior columns) is not misread.
  const std::string newer = dir / "newer.db";
  { Database db(newer, DatabaseMode::kCreate); }
  RawSql(newer,
         "DROP TABLE images; CREATE TABLE images (image_id INTEGER PRIMARY "
         "KEY, name TEXT, camera_id INTEGER)");
  ExpectInputErrorAt(newer,
                     [&] { Database db(newer, DatabaseMode::kReadOnly); },
                     {"not a COLMAP database: table images has columns "
                      "(image_id, name, camera_id), COLMAP 3.8 has"});
  // A folder.
  ExpectInputErrorAt(dir.path(),
                     [&] { Database db(dir.path(), DatabaseMode::kReadOnly); },
                     {"is a folder"});
  // An empty file is a fine start for kCreate, but not a database to read.
  const std::string empty = dir / "empty.db";
  { std::ofstream out(empty); }
  ExpectInputErrorAt(empty,
                     [&] { Database db(empty, DatabaseMode::kReadOnly); },
                     {"not a COLMAP database: missing tables"});
  {
    Database db(empty, DatabaseMode::kCreate);
    EXPECT_EQ(db.UserVersion(), 3800);
  }
  // A folder that does not exist.
  ExpectInputErrorAt(
      dir / "no/such/db.db",
      [&] { Database db(dir / "no/such/db.db", DatabaseMode::kCreate); },
      {"cannot open database"});
}

TEST(Database, MovesKeepOneOwner) {
  TempDir dir;
  const std::string path = dir / "db.db";
  Database a = Database::Open(path, DatabaseMode::kCreate);
  Database b = std::move(a);
  EXPECT_FALSE(a.is_open());
  EXPECT_TRUE(b.is_open());
  EXPECT_EQ(b.NumCameras(), 0);
  Database c(path, DatabaseMode::kReadOnly);
  c = std::move(b);
  EXPECT_TRUE(c.is_open());
  EXPECT_FALSE(c.read_only());
  c.WriteCamera(Pinhole());
  c.Close();
  c.Close();
  EXPECT_FALSE(c.is_open());
  ExpectInputErrorAt(path, [&] { c.NumCameras(); }, {"database is closed"});
}

}  // namespace
}  // namespace treemorph
