#pragma once

// The COLMAP 3.8 database (one SQLite file): cameras, images, keypoints,
// descriptors, matches and two_view_geometries, read and written by the
// toolkit itself over the sqlite3 C API (COLMAP 3.8 ships no library).
//
// Layout facts (checked against the 3.8 sources and `colmap database_creator`,
// COLMAP's src/base/database.cc and https://colmap.github.io/database.html):
//  * Blobs are little-endian, row-major: cameras.params float64 x the model's
//    parameter count; keypoints float32 rows x {2, 4, 6}; descriptors uint8
//    rows x 128 (SIFT); matches uint32 rows x 2; two_view_geometries F, E, H
//    9 float64 each (row-major), qvec 4 float64 (w, x, y, z), tvec 3 float64.
//  * pair_id = kMaxNumImages * min(id1, id2) + max(id1, id2). A pair's matches
//    are stored with the keypoint index of the SMALLER image id in column 0:
//    writing (id1, id2) with id1 > id2 swaps the columns, and reading (id1,
//    id2) swaps them back, so callers always see columns in the order they
//    asked for. The same holds for two-view geometries, which are inverted
//    (F, E transposed, H inverted, relative pose inverted, inlier columns
//    swapped) when stored for a swapped pair.
//  * Keypoints and camera principal points are in COLMAP's pixel convention
//    (centre of the top-left pixel at 0.5, 0.5). Keypoints::OpenCvPixel()
//    converts through colmap_ext/pixel_convention.h.
//  * Images are identified by `name` (path relative to the image folder,
//    '/'-separated). Ids do not follow name order: map by name.
//
// Errors: a file that is not a COLMAP 3.8 database, a blob whose size does
// not match its rows x cols, or any SQLite failure raise InputError naming
// the database file and the table / row.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

struct sqlite3;
struct sqlite3_stmt;

namespace treemorph {

using camera_t = uint32_t;
using image_t = uint32_t;
using image_pair_t = uint64_t;

// COLMAP's kMaxNumImages (std::numeric_limits<int32_t>::max()): image ids are
// in [0, kMaxNumImages) and pair ids are built from it.
inline constexpr uint64_t kMaxNumImages = 2147483647;

// The value of `PRAGMA user_version` that COLMAP 3.8 writes.
inline constexpr int kColmapDatabaseUserVersion = 3800;

// pair_id of two image ids, symmetric: PairId(a, b) == PairId(b, a).
image_pair_t PairIdFromImageIds(image_t image_id1, image_t image_id2);
// Inverse of PairIdFromImageIds: image_id1 < image_id2 for a valid pair id.
std::pair<image_t, image_t> ImageIdsFromPairId(image_pair_t pair_id);
// True when a pair (id1, id2) is stored with swapped match columns.
inline bool ShouldSwapImagePair(image_t image_id1, image_t image_id2) {
  return image_id1 > image_id2;
}

// Row-major matrices with the blob layouts of the database.
using KeypointMatrix =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using DescriptorMatrix =
    Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// Row i: (keypoint index in image 1, keypoint index in image 2).
using MatchMatrix = Eigen::Matrix<uint32_t, Eigen::Dynamic, 2, Eigen::RowMajor>;

struct DatabaseCamera {
  camera_t camera_id = 0;  // 0 on write: let SQLite choose the id
  int model_id = 1;        // COLMAP camera model id, see camera_models.h
  uint64_t width = 0;
  uint64_t height = 0;
  std::vector<double> params;  // COLMAP order; principal point COLMAP pixels
  bool prior_focal_length = false;
};

struct DatabaseImage {
  image_t image_id = 0;  // 0 on write: let SQLite choose the id
  std::string name;
  camera_t camera_id = 0;
  // Pose prior (cam_from_world quaternion w, x, y, z and translation; COLMAP's
  // spatial_matcher / model_aligner read prior_t* as GPS). NaN = SQL NULL.
  Eigen::Vector4d prior_qvec =
      Eigen::Vector4d::Constant(std::numeric_limits<double>::quiet_NaN());
  Eigen::Vector3d prior_tvec =
      Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
};

// Keypoints of one image: rows x cols float32, cols 2 (x, y), 4 (x, y, scale,
// orientation) or 6 (x, y, a11, a12, a21, a22; SIFT writes 6). x, y in
// COLMAP's pixel convention, as stored.
struct Keypoints {
  KeypointMatrix data = KeypointMatrix(0, 6);

  int size() const { return static_cast<int>(data.rows()); }
  int cols() const { return static_cast<int>(data.cols()); }
  // Keypoint i in COLMAP pixels (top-left pixel centre at 0.5, 0.5).
  Eigen::Vector2d ColmapPixel(int i) const;
  // Keypoint i in OpenCV pixels (top-left pixel centre at 0, 0).
  Eigen::Vector2d OpenCvPixel(int i) const;
  std::vector<Eigen::Vector2d> OpenCvPixels() const;

  // Keypoints from OpenCV-convention pixels, with an identity affine shape
  // (cols 6: a11 = a22 = 1, a12 = a21 = 0; cols 4: scale 1, orientation 0).
  static Keypoints FromOpenCvPixels(const std::vector<Eigen::Vector2d>& xy,
                                    int cols = 6);
};

// two_view_geometries.config values of COLMAP 3.8.
enum class TwoViewConfig : int {
  kUndefined = 0,
  kDegenerate = 1,
  kCalibrated = 2,
  kUncalibrated = 3,
  kPlanar = 4,
  kPanoramic = 5,
  kPlanarOrPanoramic = 6,
  kWatermark = 7,
  kMultiple = 8,
};
bool IsValidTwoViewConfig(int config);

// A verified image pair, expressed for (image 1, image 2) in the order the
// caller asked for: x2^T F x1 = 0 (pixels), x2 ~ H x1, E in normalised
// coordinates, and the relative pose cam2_from_cam1 (qvec w-first). A NULL or
// empty blob reads as nullopt and nullopt writes NULL.
struct TwoViewGeometry {
  int config = static_cast<int>(TwoViewConfig::kUndefined);
  MatchMatrix inlier_matches;
  std::optional<Eigen::Matrix3d> F;
  std::optional<Eigen::Matrix3d> E;
  std::optional<Eigen::Matrix3d> H;
  std::optional<Eigen::Vector4d> qvec;
  std::optional<Eigen::Vector3d> tvec;
};

// The same geometry with the images swapped (COLMAP's TwoViewGeometry::
// Invert): F and E transposed, H inverted (left as is when singular, e.g. a
// zero matrix), pose inverted, inlier match columns swapped.
TwoViewGeometry InvertTwoViewGeometry(const TwoViewGeometry& geometry);

// One row of `matches` or `two_view_geometries`, with image_id1 < image_id2
// and column 0 belonging to image_id1 (as stored).
struct ImagePairMatches {
  image_t image_id1 = 0;
  image_t image_id2 = 0;
  MatchMatrix matches;
};
struct ImagePairGeometry {
  image_t image_id1 = 0;
  image_t image_id2 = 0;
  TwoViewGeometry geometry;
};

enum class DatabaseMode {
  kReadOnly,   // the file must exist; never created, never written (SQLite
               // may leave the empty -wal / -shm side files of a WAL database)
  kReadWrite,  // the file must exist and be a COLMAP database
  kCreate,     // create the file (or fill an empty one) with the six stock
               // tables, exactly as COLMAP 3.8 does; an existing COLMAP
               // database is opened as kReadWrite
};

class Database;

// A prepared statement on a Database's connection; finalised on destruction.
// Indices: Bind* 1-based (SQLite), Column* 0-based. Errors throw InputError
// naming the database.
class Statement {
 public:
  Statement(const Database& db, const std::string& sql);
  ~Statement();
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&&) = delete;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& BindInt64(int index, int64_t value);
  Statement& BindDouble(int index, double value);  // NaN binds NULL
  Statement& BindText(int index, const std::string& value);
  Statement& BindBlob(int index, const void* data, size_t num_bytes);
  Statement& BindNull(int index);

  // Advances; true when a row is available, false when done.
  bool Step();
  // Steps once and expects no row (INSERT / UPDATE / DELETE).
  void Run();
  void Reset();

  bool ColumnIsNull(int col) const;
  int64_t ColumnInt64(int col) const;
  double ColumnDouble(int col) const;  // NULL reads as NaN
  std::string ColumnText(int col) const;
  // Blob bytes (empty for NULL); valid until the next Step/Reset.
  const void* ColumnBlob(int col, size_t* num_bytes) const;

 private:
  const Database* db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

// An open COLMAP 3.8 database. Movable, not copyable; the SQLite connection
// is closed on destruction. Every connection runs with foreign_keys=ON;
// writable ones with journal_mode=WAL (as COLMAP). Close it (or let it go out
// of scope) before running a colmap command on the same file.
class Database {
 public:
  // Opens `path`. Throws InputError(path, ...) when the file is missing
  // (kReadOnly / kReadWrite), not an SQLite file, or lacks COLMAP 3.8's six
  // stock tables with their exact columns ("not a COLMAP database: ...").
  explicit Database(const std::string& path,
                    DatabaseMode mode = DatabaseMode::kReadOnly);
  static Database Open(const std::string& path,
                       DatabaseMode mode = DatabaseMode::kReadOnly);
  ~Database();
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  const std::string& path() const { return path_; }
  bool read_only() const { return mode_ == DatabaseMode::kReadOnly; }
  bool is_open() const { return db_ != nullptr; }
  // Closes the connection now (idempotent).
  void Close();
  // Prepared statements not yet finalised on this connection (0 unless a
  // Statement object is alive); for tests of handle hygiene.
  int NumLiveStatements() const;

  // Low level, for the toolkit's own tables (annotation_store.h).
  void Execute(const std::string& sql);  // one or more statements
  Statement Prepare(const std::string& sql) const;
  bool HasTable(const std::string& table) const;
  std::vector<std::string> TableColumns(const std::string& table) const;
  int64_t UserVersion() const;
  // PRAGMA wal_checkpoint(TRUNCATE): folds the WAL into the main file, e.g.
  // before copying the database.
  void Checkpoint();

  // Runs `body` in a transaction: committed when it returns, rolled back
  // when it throws (the exception propagates).
  void InTransaction(const std::function<void()>& body);

  // Counts.
  int64_t NumCameras() const;
  int64_t NumImages() const;
  int64_t NumKeypoints() const;      // sum of keypoint rows over all images
  int64_t NumMatchedPairs() const;   // matches rows with at least one match
  int64_t NumVerifiedPairs() const;  // two_view_geometries with inliers

  // cameras.
  std::vector<DatabaseCamera> ReadAllCameras() const;  // by camera_id
  std::optional<DatabaseCamera> ReadCamera(camera_t camera_id) const;
  // Inserts a camera; returns its id (camera.camera_id, or a new one when 0).
  // Throws InputError for an unknown model id or a wrong parameter count.
  camera_t WriteCamera(const DatabaseCamera& camera);
  void UpdateCamera(const DatabaseCamera& camera);

  // images.
  std::vector<DatabaseImage> ReadAllImages() const;  // by name
  std::optional<DatabaseImage> ReadImage(image_t image_id) const;
  std::optional<DatabaseImage> ReadImageWithName(const std::string& name) const;
  std::map<std::string, image_t> ImageIdsByName() const;
  // Inserts an image; returns its id. A duplicate name or an unknown camera
  // throws InputError.
  image_t WriteImage(const DatabaseImage& image);
  void UpdateImage(const DatabaseImage& image);

  // keypoints / descriptors: Read* of an image without a row returns an empty
  // matrix; Write* replaces the image's row (delete, then insert).
  bool ExistsKeypoints(image_t image_id) const;
  Keypoints ReadKeypoints(image_t image_id) const;
  void WriteKeypoints(image_t image_id, const Keypoints& keypoints);
  bool ExistsDescriptors(image_t image_id) const;
  DescriptorMatrix ReadDescriptors(image_t image_id) const;
  void WriteDescriptors(image_t image_id, const DescriptorMatrix& descriptors);

  // matches: columns in the (image_id1, image_id2) order of the call; empty
  // when the pair has no row. Write replaces the pair's row.
  bool ExistsMatches(image_t image_id1, image_t image_id2) const;
  MatchMatrix ReadMatches(image_t image_id1, image_t image_id2) const;
  std::vector<ImagePairMatches> ReadAllMatches() const;  // by pair_id
  void WriteMatches(image_t image_id1, image_t image_id2,
                    const MatchMatrix& matches);

  // two_view_geometries, for (image_id1, image_id2) in the order of the call.
  std::optional<TwoViewGeometry> ReadTwoViewGeometry(image_t image_id1,
                                                     image_t image_id2) const;
  std::vector<ImagePairGeometry> ReadAllTwoViewGeometries() const;
  void WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                            const TwoViewGeometry& geometry);

 private:
  friend class Statement;
  friend class Transaction;
  [[noreturn]] void ThrowSqliteError(const std::string& context) const;
  void RequireWritable(const std::string& what) const;
  void CreateStockTables();
  void ValidateStockTables();
  int64_t CountQuery(const std::string& sql) const;

  std::string path_;
  DatabaseMode mode_ = DatabaseMode::kReadOnly;
  sqlite3* db_ = nullptr;
  int transaction_depth_ = 0;
};

// RAII transaction guard. The outermost guard runs BEGIN IMMEDIATE, nested
// guards a SAVEPOINT. Commit() makes the changes permanent; a guard that is
// destroyed without Commit() (an exception left the scope) rolls back.
class Transaction {
 public:
  explicit Transaction(Database& db);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void Commit();

 private:
  void Rollback() noexcept;
  Database& db_;
  int depth_ = 0;  // 1 = outermost
  bool done_ = false;
};

}  // namespace treemorph
