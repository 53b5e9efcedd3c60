#include "colmap_ext/database.h"

#include <sqlite3.h>

#include <Eigen/LU>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <set>
#include <stdexcept>
#include <tuple>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/error.h"
#include "colmap_ext/geometry.h"
#include "colmap_ext/pixel_convention.h"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "COLMAP database blobs are little-endian; this reader copies "
              "them as they are");

namespace treemorph {
namespace {

// COLMAP 3.8's CREATE statements, byte for byte (SQLite keeps the text in
// sqlite_master, so the schema of a database created here is identical to
// one created by `colmap database_creator`).
const char* const kStockSchema[] = {
    "CREATE TABLE IF NOT EXISTS cameras   (camera_id            INTEGER  "
    "PRIMARY KEY AUTOINCREMENT  NOT NULL,"
    "    model                INTEGER                             NOT NULL,"
    "    width                INTEGER                             NOT NULL,"
    "    height               INTEGER                             NOT NULL,"
    "    params               BLOB,"
    "    prior_focal_length   INTEGER                             NOT NULL)",
    "CREATE TABLE IF NOT EXISTS images   (image_id   INTEGER  PRIMARY KEY "
    "AUTOINCREMENT  NOT NULL,"
    "    name       TEXT                                NOT NULL UNIQUE,"
    "    camera_id  INTEGER                             NOT NULL,"
    "    prior_qw   REAL,"
    "    prior_qx   REAL,"
    "    prior_qy   REAL,"
    "    prior_qz   REAL,"
    "    prior_tx   REAL,"
    "    prior_ty   REAL,"
    "    prior_tz   REAL,"
    "CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < "
    "2147483647),"
    "FOREIGN KEY(camera_id) REFERENCES cameras(camera_id))",
    "CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name)",
    "CREATE TABLE IF NOT EXISTS keypoints   (image_id  INTEGER  PRIMARY KEY  "
    "NOT NULL,"
    "    rows      INTEGER               NOT NULL,"
    "    cols      INTEGER               NOT NULL,"
    "    data      BLOB,"
    "FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE)",
    "CREATE TABLE IF NOT EXISTS descriptors   (image_id  INTEGER  PRIMARY KEY "
    " NOT NULL,"
    "    rows      INTEGER               NOT NULL,"
    "    cols      INTEGER               NOT NULL,"
    "    data      BLOB,"
    "FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE)",
    "CREATE TABLE IF NOT EXISTS matches   (pair_id  INTEGER  PRIMARY KEY  NOT "
    "NULL,"
    "    rows     INTEGER               NOT NULL,"
    "    cols     INTEGER               NOT NULL,"
    "    data     BLOB)",
    "CREATE TABLE IF NOT EXISTS two_view_geometries   (pair_id  INTEGER  "
    "PRIMARY KEY  NOT NULL,"
    "    rows     INTEGER               NOT NULL,"
    "    cols     INTEGER               NOT NULL,"
    "    data     BLOB,"
    "    config   INTEGER               NOT NULL,"
    "    F        BLOB,"
    "    E        BLOB,"
    "    H        BLOB,"
    "    qvec     BLOB,"
    "    tvec     BLOB)",
};

struct StockTable {
  const char* name;
  std::vector<std::string> columns;
};

const std::vector<StockTable>& StockTables() {
  static const std::vector<StockTable> tables = {
      {"cameras",
       {"camera_id", "model", "width", "height", "params",
        "prior_focal_length"}},
      {"images",
       {"image_id", "name", "camera_id", "prior_qw", "prior_qx", "prior_qy",
        "prior_qz", "prior_tx", "prior_ty", "prior_tz"}},
      {"keypoints", {"image_id", "rows", "cols", "data"}},
      {"descriptors", {"image_id", "rows", "cols", "data"}},
      {"matches", {"pair_id", "rows", "cols", "data"}},
      {"two_view_geometries",
       {"pair_id", "rows", "cols", "data", "config", "F", "E", "H", "qvec",
        "tvec"}},
  };
  return tables;
}

std::string Join(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& item : items) {
    if (!out.empty()) out += ", ";
    out += item;
  }
  return out;
}

// Reads a rows x cols blob into `out` (rows x cols), checking the byte size.
template <typename Matrix>
void ReadMatrixBlob(const Database& db, const Statement& stmt, int rows_col,
                    const std::string& where, Matrix* out) {
  using Scalar = typename Matrix::Scalar;
  const int64_t rows = stmt.ColumnInt64(rows_col);
  const int64_t cols = stmt.ColumnInt64(rows_col + 1);
  if (rows < 0 || cols < 0 || rows > (int64_t{1} << 31) ||
      cols > (int64_t{1} << 16)) {
    throw InputError(db.path(), where + ": invalid blob shape " +
                                    std::to_string(rows) + " x " +
                                    std::to_string(cols));
  }
  size_t num_bytes = 0;
  const void* data = stmt.ColumnBlob(rows_col + 2, &num_bytes);
  const size_t expected =
      static_cast<size_t>(rows) * static_cast<size_t>(cols) * sizeof(Scalar);
  if (num_bytes != expected) {
    throw InputError(db.path(),
                     where + ": blob of " + std::to_string(num_bytes) +
                         " bytes, expected " + std::to_string(expected) +
                         " for " + std::to_string(rows) + " x " +
                         std::to_string(cols) + " values of " +
                         std::to_string(sizeof(Scalar)) + " bytes");
  }
  if (Matrix::ColsAtCompileTime != Eigen::Dynamic && rows > 0 &&
      cols != Matrix::ColsAtCompileTime) {
    throw InputError(db.path(), where + ": " + std::to_string(cols) +
                                    " columns, expected " +
                                    std::to_string(Matrix::ColsAtCompileTime));
  }
  const Eigen::Index out_cols = Matrix::ColsAtCompileTime != Eigen::Dynamic
                                    ? Eigen::Index(Matrix::ColsAtCompileTime)
                                    : Eigen::Index(cols);
  out->resize(rows, out_cols);
  if (expected > 0) std::memcpy(out->data(), data, expected);
}

// Binds rows, cols, blob of a row-major matrix at indices first..first+2.
template <typename Matrix>
void BindMatrixBlob(Statement* stmt, int first, const Matrix& m) {
  stmt->BindInt64(first, m.rows());
  stmt->BindInt64(first + 1, m.cols());
  stmt->BindBlob(
      first + 2, m.data(),
      static_cast<size_t>(m.size()) * sizeof(typename Matrix::Scalar));
}

// A fixed-size float64 blob (F, E, H row-major; qvec; tvec): NULL or empty
// -> nullopt.
template <int N>
std::optional<Eigen::Matrix<double, N, 1>> ReadFixedBlob(
    const Database& db, const Statement& stmt, int col,
    const std::string& where) {
  size_t num_bytes = 0;
  const void* data = stmt.ColumnBlob(col, &num_bytes);
  if (num_bytes == 0) return std::nullopt;
  if (num_bytes != N * sizeof(double)) {
    throw InputError(db.path(), where + ": blob of " +
                                    std::to_string(num_bytes) +
                                    " bytes, expected " +
                                    std::to_string(N * sizeof(double)));
  }
  Eigen::Matrix<double, N, 1> v;
  std::memcpy(v.data(), data, num_bytes);
  return v;
}

std::optional<Eigen::Matrix3d> RowMajor3x3(
    const std::optional<Eigen::Matrix<double, 9, 1>>& v) {
  if (!v) return std::nullopt;
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m(r, c) = (*v)(3 * r + c);
  }
  return m;
}

void BindOptionalMatrix3(Statement* stmt, int index,
                         const std::optional<Eigen::Matrix3d>& m) {
  if (!m) {
    stmt->BindNull(index);
    return;
  }
  const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> row_major = *m;
  stmt->BindBlob(index, row_major.data(), 9 * sizeof(double));
}

template <int N>
void BindOptionalVector(Statement* stmt, int index,
                        const std::optional<Eigen::Matrix<double, N, 1>>& v) {
  if (!v) {
    stmt->BindNull(index);
  } else {
    stmt->BindBlob(index, v->data(), N * sizeof(double));
  }
}

std::string ImageWhere(const char* table, image_t image_id) {
  return std::string(table) + " (image_id " + std::to_string(image_id) + ")";
}

std::string PairWhere(const char* table, image_pair_t pair_id) {
  const auto [id1, id2] = ImageIdsFromPairId(pair_id);
  return std::string(table) + " (pair_id " + std::to_string(pair_id) +
         ", images " + std::to_string(id1) + " and " + std::to_string(id2) +
         ")";
}

void CheckCameraParams(const Database& db, const DatabaseCamera& camera,
                       const std::string& where) {
  const CameraModelInfo* info = FindCameraModel(camera.model_id);
  if (!info) {
    throw InputError(db.path(), where + ": unknown camera model id " +
                                    std::to_string(camera.model_id));
  }
  if (static_cast<int>(camera.params.size()) != info->num_params) {
    throw InputError(db.path(), where + ": " + info->name + " needs " +
                                    std::to_string(info->num_params) +
                                    " parameters, got " +
                                    std::to_string(camera.params.size()));
  }
}

DatabaseCamera CameraFromRow(const Database& db, const Statement& stmt) {
  DatabaseCamera camera;
  camera.camera_id = static_cast<camera_t>(stmt.ColumnInt64(0));
  camera.model_id = static_cast<int>(stmt.ColumnInt64(1));
  camera.width = static_cast<uint64_t>(stmt.ColumnInt64(2));
  camera.height = static_cast<uint64_t>(stmt.ColumnInt64(3));
  const std::string where =
      "cameras (camera_id " + std::to_string(camera.camera_id) + ")";
  const CameraModelInfo* info = FindCameraModel(camera.model_id);
  if (!info) {
    throw InputError(db.path(), where + ": unknown camera model id " +
                                    std::to_string(camera.model_id));
  }
  size_t num_bytes = 0;
  const void* data = stmt.ColumnBlob(4, &num_bytes);
  const size_t expected = info->num_params * sizeof(double);
  if (num_bytes != expected) {
    throw InputError(db.path(),
                     where + ": params blob of " + std::to_string(num_bytes) +
                         " bytes, expected " + std::to_string(expected) +
                         " for " + info->name);
  }
  camera.params.resize(info->num_params);
  std::memcpy(camera.params.data(), data, expected);
  camera.prior_focal_length = stmt.ColumnInt64(5) != 0;
  return camera;
}

DatabaseImage ImageFromRow(const Statement& stmt) {
  DatabaseImage image;
  image.image_id = static_cast<image_t>(stmt.ColumnInt64(0));
  image.name = stmt.ColumnText(1);
  image.camera_id = static_cast<camera_t>(stmt.ColumnInt64(2));
  for (int i = 0; i < 4; ++i) image.prior_qvec(i) = stmt.ColumnDouble(3 + i);
  for (int i = 0; i < 3; ++i) image.prior_tvec(i) = stmt.ColumnDouble(7 + i);
  return image;
}

const char kSelectImage[] =
    "SELECT image_id, name, camera_id, prior_qw, prior_qx, prior_qy, "
    "prior_qz, prior_tx, prior_ty, prior_tz FROM images";

TwoViewGeometry GeometryFromRow(const Database& db, const Statement& stmt,
                                image_pair_t pair_id) {
  // Columns: pair_id, rows, cols, data, config, F, E, H, qvec, tvec.
  const std::string where = PairWhere("two_view_geometries", pair_id);
  TwoViewGeometry g;
  ReadMatrixBlob(db, stmt, 1, where, &g.inlier_matches);
  g.config = static_cast<int>(stmt.ColumnInt64(4));
  g.F = RowMajor3x3(ReadFixedBlob<9>(db, stmt, 5, where + " F"));
  g.E = RowMajor3x3(ReadFixedBlob<9>(db, stmt, 6, where + " E"));
  g.H = RowMajor3x3(ReadFixedBlob<9>(db, stmt, 7, where + " H"));
  g.qvec = ReadFixedBlob<4>(db, stmt, 8, where + " qvec");
  g.tvec = ReadFixedBlob<3>(db, stmt, 9, where + " tvec");
  return g;
}

}  // namespace

// ---------------------------------------------------------------- pair ids

image_pair_t PairIdFromImageIds(image_t image_id1, image_t image_id2) {
  if (ShouldSwapImagePair(image_id1, image_id2))
    std::swap(image_id1, image_id2);
  return kMaxNumImages * static_cast<uint64_t>(image_id1) + image_id2;
}

std::pair<image_t, image_t> ImageIdsFromPairId(image_pair_t pair_id) {
  const image_t image_id2 = static_cast<image_t>(pair_id % kMaxNumImages);
  const image_t image_id1 =
      static_cast<image_t>((pair_id - image_id2) / kMaxNumImages);
  return {image_id1, image_id2};
}

// --------------------------------------------------------------- keypoints

Eigen::Vector2d Keypoints::ColmapPixel(int i) const {
  return Eigen::Vector2d(data(i, 0), data(i, 1));
}

Eigen::Vector2d Keypoints::OpenCvPixel(int i) const {
  return OpenCvFromColmapPixel(ColmapPixel(i));
}

std::vector<Eigen::Vector2d> Keypoints::OpenCvPixels() const {
  std::vector<Eigen::Vector2d> out;
  out.reserve(size());
  for (int i = 0; i < size(); ++i) out.push_back(OpenCvPixel(i));
  return out;
}

Keypoints Keypoints::FromOpenCvPixels(const std::vector<Eigen::Vector2d>& xy,
                                      int cols) {
  if (cols != 2 && cols != 4 && cols != 6) {
    throw std::invalid_argument("Keypoints: cols must be 2, 4 or 6, got " +
                                std::to_string(cols));
  }
  Keypoints kp;
  kp.data = KeypointMatrix::Zero(static_cast<Eigen::Index>(xy.size()), cols);
  for (size_t i = 0; i < xy.size(); ++i) {
    const Eigen::Vector2d c = ColmapFromOpenCvPixel(xy[i]);
    kp.data(i, 0) = static_cast<float>(c.x());
    kp.data(i, 1) = static_cast<float>(c.y());
    if (cols == 4) kp.data(i, 2) = 1.0f;  // scale; orientation 0
    if (cols == 6) kp.data(i, 2) = kp.data(i, 5) = 1.0f;  // identity affine
  }
  return kp;
}

// ------------------------------------------------------- two-view geometry

bool IsValidTwoViewConfig(int config) { return config >= 0 && config <= 8; }

TwoViewGeometry InvertTwoViewGeometry(const TwoViewGeometry& g) {
  TwoViewGeometry inv = g;
  if (g.F) inv.F = g.F->transpose();
  if (g.E) inv.E = g.E->transpose();
  if (g.H) {
    Eigen::FullPivLU<Eigen::Matrix3d> lu(*g.H);
    if (lu.isInvertible()) inv.H = lu.inverse();
  }
  if (g.qvec && g.tvec) {
    const double q[4] = {(*g.qvec)(0), (*g.qvec)(1), (*g.qvec)(2),
                         (*g.qvec)(3)};
    const Rigid3d cam2_from_cam1(QuaternionFromColmap(q), *g.tvec);
    const Rigid3d cam1_from_cam2 = cam2_from_cam1.Inverse();
    double q_inv[4];
    QuaternionToColmap(cam1_from_cam2.rotation, q_inv);
    inv.qvec = Eigen::Vector4d(q_inv[0], q_inv[1], q_inv[2], q_inv[3]);
    inv.tvec = cam1_from_cam2.translation;
  }
  // An empty matrix has a null data pointer: Eigen's col(1) of it would
  // offset a null pointer (undefined; UBSan reports it).
  if (g.inlier_matches.rows() > 0) {
    inv.inlier_matches.col(0) = g.inlier_matches.col(1);
    inv.inlier_matches.col(1) = g.inlier_matches.col(0);
  }
  return inv;
}

// --------------------------------------------------------------- Statement

Statement::Statement(const Database& db, const std::string& sql)
    : db_(&db), sql_(sql) {
  if (!db.db_) throw InputError(db.path(), "database is closed");
  if (sqlite3_prepare_v2(db.db_, sql.c_str(), -1, &stmt_, nullptr) !=
      SQLITE_OK) {
    stmt_ = nullptr;
    db.ThrowSqliteError("cannot prepare '" + sql + "'");
  }
}

Statement::~Statement() {
  if (stmt_) sqlite3_finalize(stmt_);
}

Statement::Statement(Statement&& other) noexcept
    : db_(other.db_), stmt_(other.stmt_), sql_(std::move(other.sql_)) {
  other.stmt_ = nullptr;
}

Statement& Statement::BindInt64(int index, int64_t value) {
  if (sqlite3_bind_int64(stmt_, index, value) != SQLITE_OK) {
    db_->ThrowSqliteError("bind in '" + sql_ + "'");
  }
  return *this;
}

Statement& Statement::BindDouble(int index, double value) {
  if (sqlite3_bind_double(stmt_, index, value) != SQLITE_OK) {
    db_->ThrowSqliteError("bind in '" + sql_ + "'");
  }
  return *this;
}

Statement& Statement::BindText(int index, const std::string& value) {
  if (sqlite3_bind_text(stmt_, index, value.data(),
                        static_cast<int>(value.size()),
                        SQLITE_TRANSIENT) != SQLITE_OK) {
    db_->ThrowSqliteError("bind in '" + sql_ + "'");
  }
  return *this;
}

Statement& Statement::BindBlob(int index, const void* data, size_t num_bytes) {
  // A zero-length blob (not NULL), as COLMAP writes for empty matrices.
  const int rc = num_bytes == 0
                     ? sqlite3_bind_zeroblob(stmt_, index, 0)
                     : sqlite3_bind_blob64(stmt_, index, data, num_bytes,
                                           SQLITE_TRANSIENT);
  if (rc != SQLITE_OK) db_->ThrowSqliteError("bind in '" + sql_ + "'");
  return *this;
}

Statement& Statement::BindNull(int index) {
  if (sqlite3_bind_null(stmt_, index) != SQLITE_OK) {
    db_->ThrowSqliteError("bind in '" + sql_ + "'");
  }
  return *this;
}

bool Statement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  db_->ThrowSqliteError("'" + sql_ + "'");
}

void Statement::Run() {
  if (Step()) {
    throw InputError(db_->path(), "'" + sql_ + "' returned rows");
  }
}

void Statement::Reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

bool Statement::ColumnIsNull(int col) const {
  return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
}

int64_t Statement::ColumnInt64(int col) const {
  return sqlite3_column_int64(stmt_, col);
}

double Statement::ColumnDouble(int col) const {
  if (ColumnIsNull(col)) return std::numeric_limits<double>::quiet_NaN();
  return sqlite3_column_double(stmt_, col);
}

std::string Statement::ColumnText(int col) const {
  const unsigned char* text = sqlite3_column_text(stmt_, col);
  if (!text) return std::string();
  return std::string(reinterpret_cast<const char*>(text),
                     static_cast<size_t>(sqlite3_column_bytes(stmt_, col)));
}

const void* Statement::ColumnBlob(int col, size_t* num_bytes) const {
  const void* data = sqlite3_column_blob(stmt_, col);
  *num_bytes = static_cast<size_t>(sqlite3_column_bytes(stmt_, col));
  if (!data) *num_bytes = 0;
  return data;
}

// ---------------------------------------------------------------- Database

Database::Database(const std::string& path, DatabaseMode mode)
    : path_(path), mode_(mode) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const bool exists = fs::exists(path, ec);
  if (exists && fs::is_directory(path, ec)) {
    throw InputError(path, "not a COLMAP database: is a folder");
  }
  if (!exists && mode != DatabaseMode::kCreate) {
    throw InputError(path, "database does not exist");
  }
  int flags = SQLITE_OPEN_NOMUTEX;
  switch (mode) {
    case DatabaseMode::kReadOnly:
      flags |= SQLITE_OPEN_READONLY;
      break;
    case DatabaseMode::kReadWrite:
      flags |= SQLITE_OPEN_READWRITE;
      break;
    case DatabaseMode::kCreate:
      flags |= SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
      break;
  }
  if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
    const std::string message = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw InputError(path, "cannot open database: " + message);
  }
  try {
    sqlite3_extended_result_codes(db_, 1);
    sqlite3_busy_timeout(db_, 10000);
    // The first read tells whether this is an SQLite file at all.
    std::set<std::string> tables;
    {
      Statement stmt(*this,
                     "SELECT name FROM sqlite_master WHERE type='table'");
      while (stmt.Step()) tables.insert(stmt.ColumnText(0));
    }
    Execute("PRAGMA foreign_keys=ON");
    if (mode == DatabaseMode::kCreate) {
      // Only a new or empty file gets the schema: tables are never added to
      // some other SQLite database.
      const bool has_stock_table = [&] {
        for (const auto& t : StockTables()) {
          if (tables.count(t.name)) return true;
        }
        return false;
      }();
      if (!tables.empty() && !has_stock_table) {
        throw InputError(path,
                         "not a COLMAP database: an SQLite file with other "
                         "tables (" +
                             Join({tables.begin(), tables.end()}) + ")");
      }
      if (!has_stock_table) CreateStockTables();
    }
    ValidateStockTables();
    if (mode != DatabaseMode::kReadOnly) Execute("PRAGMA journal_mode=WAL");
  } catch (...) {
    Close();
    throw;
  }
}

Database Database::Open(const std::string& path, DatabaseMode mode) {
  return Database(path, mode);
}

Database::~Database() { Close(); }

Database::Database(Database&& other) noexcept
    : path_(std::move(other.path_)),
      mode_(other.mode_),
      db_(other.db_),
      transaction_depth_(other.transaction_depth_) {
  other.db_ = nullptr;
  other.transaction_depth_ = 0;
}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    Close();
    path_ = std::move(other.path_);
    mode_ = other.mode_;
    db_ = other.db_;
    transaction_depth_ = other.transaction_depth_;
    other.db_ = nullptr;
    other.transaction_depth_ = 0;
  }
  return *this;
}

void Database::Close() {
  if (!db_) return;
  // Every Statement finalises itself, so sqlite3_close succeeds; should one
  // still be alive, sqlite3_close_v2 defers the close until it is finalised
  // instead of leaking the connection.
  if (sqlite3_close(db_) != SQLITE_OK) sqlite3_close_v2(db_);
  db_ = nullptr;
}

int Database::NumLiveStatements() const {
  int n = 0;
  for (sqlite3_stmt* s = db_ ? sqlite3_next_stmt(db_, nullptr) : nullptr; s;
       s = sqlite3_next_stmt(db_, s)) {
    ++n;
  }
  return n;
}

void Database::ThrowSqliteError(const std::string& context) const {
  const int code = db_ ? sqlite3_extended_errcode(db_) : SQLITE_MISUSE;
  const std::string message = db_ ? sqlite3_errmsg(db_) : "database is closed";
  if ((code & 0xff) == SQLITE_NOTADB) {
    throw InputError(
        path_, "not a COLMAP database: not an SQLite file (" + message + ")");
  }
  if ((code & 0xff) == SQLITE_CORRUPT) {
    throw InputError(path_, "corrupt database (" + message + ")");
  }
  throw InputError(path_, context + ": " + message);
}

void Database::RequireWritable(const std::string& what) const {
  if (!db_) throw InputError(path_, "database is closed");
  if (read_only()) {
    throw InputError(path_,
                     "cannot write " + what + ": database is opened read-only");
  }
}

void Database::Execute(const std::string& sql) {
  if (!db_) throw InputError(path_, "database is closed");
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    sqlite3_free(error);
    ThrowSqliteError("'" + sql + "'");
  }
}

Statement Database::Prepare(const std::string& sql) const {
  return Statement(*this, sql);
}

bool Database::HasTable(const std::string& table) const {
  Statement stmt(*this,
                 "SELECT 1 FROM sqlite_master WHERE type='table' AND name=?");
  stmt.BindText(1, table);
  return stmt.Step();
}

std::vector<std::string> Database::TableColumns(
    const std::string& table) const {
  Statement stmt(*this, "SELECT name FROM pragma_table_info(?) ORDER BY cid");
  stmt.BindText(1, table);
  std::vector<std::string> columns;
  while (stmt.Step()) columns.push_back(stmt.ColumnText(0));
  return columns;
}

int64_t Database::UserVersion() const {
  Statement stmt(*this, "PRAGMA user_version");
  return stmt.Step() ? stmt.ColumnInt64(0) : 0;
}

void Database::Checkpoint() {
  RequireWritable("a checkpoint");
  Statement stmt(*this, "PRAGMA wal_checkpoint(TRUNCATE)");
  while (stmt.Step()) {
  }
}

void Database::CreateStockTables() {
  Transaction transaction(*this);
  for (const char* sql : kStockSchema) Execute(sql);
  Execute("PRAGMA user_version=" + std::to_string(kColmapDatabaseUserVersion));
  transaction.Commit();
}

void Database::ValidateStockTables() {
  std::vector<std::string> missing;
  for (const auto& table : StockTables()) {
    const std::vector<std::string> columns = TableColumns(table.name);
    if (columns.empty()) {
      missing.push_back(table.name);
    } else if (columns != table.columns) {
      throw InputError(path_, std::string("not a COLMAP database: table ") +
                                  table.name + " has columns (" +
                                  Join(columns) + "), COLMAP 3.8 has (" +
                                  Join(table.columns) + ")");
    }
  }
  if (!missing.empty()) {
    throw InputError(path_, "not a COLMAP database: missing table" +
                                std::string(missing.size() > 1 ? "s " : " ") +
                                Join(missing));
  }
}

void Database::InTransaction(const std::function<void()>& body) {
  Transaction transaction(*this);
  body();
  transaction.Commit();
}

int64_t Database::CountQuery(const std::string& sql) const {
  Statement stmt(*this, sql);
  return stmt.Step() ? stmt.ColumnInt64(0) : 0;
}

int64_t Database::NumCameras() const {
  return CountQuery("SELECT COUNT(*) FROM cameras");
}
int64_t Database::NumImages() const {
  return CountQuery("SELECT COUNT(*) FROM images");
}
int64_t Database::NumKeypoints() const {
  return CountQuery("SELECT COALESCE(SUM(rows), 0) FROM keypoints");
}
int64_t Database::NumMatchedPairs() const {
  return CountQuery("SELECT COUNT(*) FROM matches WHERE rows > 0");
}
int64_t Database::NumVerifiedPairs() const {
  return CountQuery("SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0");
}

// ----------------------------------------------------------------- cameras

std::vector<DatabaseCamera> Database::ReadAllCameras() const {
  Statement stmt(*this,
                 "SELECT camera_id, model, width, height, params, "
                 "prior_focal_length FROM cameras ORDER BY camera_id");
  std::vector<DatabaseCamera> cameras;
  while (stmt.Step()) cameras.push_back(CameraFromRow(*this, stmt));
  return cameras;
}

std::optional<DatabaseCamera> Database::ReadCamera(camera_t camera_id) const {
  Statement stmt(*this,
                 "SELECT camera_id, model, width, height, params, "
                 "prior_focal_length FROM cameras WHERE camera_id = ?");
  stmt.BindInt64(1, camera_id);
  if (!stmt.Step()) return std::nullopt;
  return CameraFromRow(*this, stmt);
}

camera_t Database::WriteCamera(const DatabaseCamera& camera) {
  RequireWritable("cameras");
  CheckCameraParams(*this, camera, "cameras (new camera)");
  Statement stmt(*this,
                 "INSERT INTO cameras(camera_id, model, width, height, params, "
                 "prior_focal_length) VALUES(?, ?, ?, ?, ?, ?)");
  if (camera.camera_id == 0) {
    stmt.BindNull(1);
  } else {
    stmt.BindInt64(1, camera.camera_id);
  }
  stmt.BindInt64(2, camera.model_id);
  stmt.BindInt64(3, static_cast<int64_t>(camera.width));
  stmt.BindInt64(4, static_cast<int64_t>(camera.height));
  stmt.BindBlob(5, camera.params.data(), camera.params.size() * sizeof(double));
  stmt.BindInt64(6, camera.prior_focal_length ? 1 : 0);
  stmt.Run();
  return static_cast<camera_t>(sqlite3_last_insert_rowid(db_));
}

void Database::UpdateCamera(const DatabaseCamera& camera) {
  RequireWritable("cameras");
  CheckCameraParams(
      *this, camera,
      "cameras (camera_id " + std::to_string(camera.camera_id) + ")");
  Statement stmt(*this,
                 "UPDATE cameras SET model = ?, width = ?, height = ?, "
                 "params = ?, prior_focal_length = ? WHERE camera_id = ?");
  stmt.BindInt64(1, camera.model_id);
  stmt.BindInt64(2, static_cast<int64_t>(camera.width));
  stmt.BindInt64(3, static_cast<int64_t>(camera.height));
  stmt.BindBlob(4, camera.params.data(), camera.params.size() * sizeof(double));
  stmt.BindInt64(5, camera.prior_focal_length ? 1 : 0);
  stmt.BindInt64(6, camera.camera_id);
  stmt.Run();
  if (sqlite3_changes(db_) != 1) {
    throw InputError(path_, "cameras: no camera with camera_id " +
                                std::to_string(camera.camera_id));
  }
}

// ------------------------------------------------------------------ images

std::vector<DatabaseImage> Database::ReadAllImages() const {
  Statement stmt(*this, std::string(kSelectImage) + " ORDER BY name");
  std::vector<DatabaseImage> images;
  while (stmt.Step()) images.push_back(ImageFromRow(stmt));
  return images;
}

std::optional<DatabaseImage> Database::ReadImage(image_t image_id) const {
  Statement stmt(*this, std::string(kSelectImage) + " WHERE image_id = ?");
  stmt.BindInt64(1, image_id);
  if (!stmt.Step()) return std::nullopt;
  return ImageFromRow(stmt);
}

std::optional<DatabaseImage> Database::ReadImageWithName(
    const std::string& name) const {
  Statement stmt(*this, std::string(kSelectImage) + " WHERE name = ?");
  stmt.BindText(1, name);
  if (!stmt.Step()) return std::nullopt;
  return ImageFromRow(stmt);
}

std::map<std::string, image_t> Database::ImageIdsByName() const {
  Statement stmt(*this, "SELECT name, image_id FROM images");
  std::map<std::string, image_t> ids;
  while (stmt.Step()) {
    ids[stmt.ColumnText(0)] = static_cast<image_t>(stmt.ColumnInt64(1));
  }
  return ids;
}

image_t Database::WriteImage(const DatabaseImage& image) {
  RequireWritable("images");
  if (image.name.empty()) {
    throw InputError(path_, "images: an image needs a name");
  }
  if (ReadImageWithName(image.name)) {
    throw InputError(
        path_, "images: an image named '" + image.name + "' exists already");
  }
  if (!ReadCamera(image.camera_id)) {
    throw InputError(
        path_, "images: image '" + image.name + "' refers to camera_id " +
                   std::to_string(image.camera_id) + ", which does not exist");
  }
  Statement stmt(*this,
                 "INSERT INTO images(image_id, name, camera_id, prior_qw, "
                 "prior_qx, prior_qy, prior_qz, prior_tx, prior_ty, prior_tz) "
                 "VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
  if (image.image_id == 0) {
    stmt.BindNull(1);
  } else {
    stmt.BindInt64(1, image.image_id);
  }
  stmt.BindText(2, image.name);
  stmt.BindInt64(3, image.camera_id);
  for (int i = 0; i < 4; ++i) stmt.BindDouble(4 + i, image.prior_qvec(i));
  for (int i = 0; i < 3; ++i) stmt.BindDouble(8 + i, image.prior_tvec(i));
  stmt.Run();
  return static_cast<image_t>(sqlite3_last_insert_rowid(db_));
}

void Database::UpdateImage(const DatabaseImage& image) {
  RequireWritable("images");
  Statement stmt(*this,
                 "UPDATE images SET name = ?, camera_id = ?, prior_qw = ?, "
                 "prior_qx = ?, prior_qy = ?, prior_qz = ?, prior_tx = ?, "
                 "prior_ty = ?, prior_tz = ? WHERE image_id = ?");
  stmt.BindText(1, image.name);
  stmt.BindInt64(2, image.camera_id);
  for (int i = 0; i < 4; ++i) stmt.BindDouble(3 + i, image.prior_qvec(i));
  for (int i = 0; i < 3; ++i) stmt.BindDouble(7 + i, image.prior_tvec(i));
  stmt.BindInt64(10, image.image_id);
  stmt.Run();
  if (sqlite3_changes(db_) != 1) {
    throw InputError(path_, "images: no image with image_id " +
                                std::to_string(image.image_id));
  }
}

// -------------------------------------------------- keypoints, descriptors

bool Database::ExistsKeypoints(image_t image_id) const {
  Statement stmt(*this, "SELECT 1 FROM keypoints WHERE image_id = ?");
  stmt.BindInt64(1, image_id);
  return stmt.Step();
}

Keypoints Database::ReadKeypoints(image_t image_id) const {
  Statement stmt(*this,
                 "SELECT rows, cols, data FROM keypoints WHERE image_id = ?");
  stmt.BindInt64(1, image_id);
  Keypoints kp;
  if (!stmt.Step()) return kp;
  const std::string where = ImageWhere("keypoints", image_id);
  ReadMatrixBlob(*this, stmt, 0, where, &kp.data);
  const int cols = kp.cols();
  if (kp.size() > 0 && cols != 2 && cols != 4 && cols != 6) {
    throw InputError(path_, where + ": " + std::to_string(cols) +
                                " columns, expected 2, 4 or 6");
  }
  return kp;
}

void Database::WriteKeypoints(image_t image_id, const Keypoints& keypoints) {
  RequireWritable("keypoints");
  const int cols = keypoints.cols();
  if (cols != 2 && cols != 4 && cols != 6) {
    throw std::invalid_argument("WriteKeypoints: cols must be 2, 4 or 6, got " +
                                std::to_string(cols));
  }
  if (!ReadImage(image_id)) {
    throw InputError(path_,
                     ImageWhere("keypoints", image_id) + ": no such image");
  }
  Transaction transaction(*this);
  Statement del(*this, "DELETE FROM keypoints WHERE image_id = ?");
  del.BindInt64(1, image_id).Run();
  Statement stmt(*this,
                 "INSERT INTO keypoints(image_id, rows, cols, data) "
                 "VALUES(?, ?, ?, ?)");
  stmt.BindInt64(1, image_id);
  BindMatrixBlob(&stmt, 2, keypoints.data);
  stmt.Run();
  transaction.Commit();
}

bool Database::ExistsDescriptors(image_t image_id) const {
  Statement stmt(*this, "SELECT 1 FROM descriptors WHERE image_id = ?");
  stmt.BindInt64(1, image_id);
  return stmt.Step();
}

DescriptorMatrix Database::ReadDescriptors(image_t image_id) const {
  Statement stmt(*this,
                 "SELECT rows, cols, data FROM descriptors WHERE image_id = ?");
  stmt.BindInt64(1, image_id);
  DescriptorMatrix d(0, 128);
  if (!stmt.Step()) return d;
  ReadMatrixBlob(*this, stmt, 0, ImageWhere("descriptors", image_id), &d);
  return d;
}

void Database::WriteDescriptors(image_t image_id,
                                const DescriptorMatrix& descriptors) {
  RequireWritable("descriptors");
  if (!ReadImage(image_id)) {
    throw InputError(path_,
                     ImageWhere("descriptors", image_id) + ": no such image");
  }
  Transaction transaction(*this);
  Statement del(*this, "DELETE FROM descriptors WHERE image_id = ?");
  del.BindInt64(1, image_id).Run();
  Statement stmt(*this,
                 "INSERT INTO descriptors(image_id, rows, cols, data) "
                 "VALUES(?, ?, ?, ?)");
  stmt.BindInt64(1, image_id);
  BindMatrixBlob(&stmt, 2, descriptors);
  stmt.Run();
  transaction.Commit();
}

// ----------------------------------------------------------------- matches

bool Database::ExistsMatches(image_t image_id1, image_t image_id2) const {
  Statement stmt(*this, "SELECT 1 FROM matches WHERE pair_id = ?");
  stmt.BindInt64(
      1, static_cast<int64_t>(PairIdFromImageIds(image_id1, image_id2)));
  return stmt.Step();
}

MatchMatrix Database::ReadMatches(image_t image_id1, image_t image_id2) const {
  const image_pair_t pair_id = PairIdFromImageIds(image_id1, image_id2);
  Statement stmt(*this,
                 "SELECT rows, cols, data FROM matches WHERE pair_id = ?");
  stmt.BindInt64(1, static_cast<int64_t>(pair_id));
  MatchMatrix m(0, 2);
  if (!stmt.Step()) return m;
  ReadMatrixBlob(*this, stmt, 0, PairWhere("matches", pair_id), &m);
  // (Not on an empty matrix: col(1) of a null data pointer is undefined.)
  if (ShouldSwapImagePair(image_id1, image_id2) && m.rows() > 0) {
    m.col(0).swap(m.col(1));
  }
  return m;
}

std::vector<ImagePairMatches> Database::ReadAllMatches() const {
  Statement stmt(*this,
                 "SELECT pair_id, rows, cols, data FROM matches ORDER BY "
                 "pair_id");
  std::vector<ImagePairMatches> all;
  while (stmt.Step()) {
    const auto pair_id = static_cast<image_pair_t>(stmt.ColumnInt64(0));
    ImagePairMatches pair;
    std::tie(pair.image_id1, pair.image_id2) = ImageIdsFromPairId(pair_id);
    ReadMatrixBlob(*this, stmt, 1, PairWhere("matches", pair_id),
                   &pair.matches);
    all.push_back(std::move(pair));
  }
  return all;
}

void Database::WriteMatches(image_t image_id1, image_t image_id2,
                            const MatchMatrix& matches) {
  RequireWritable("matches");
  if (image_id1 == image_id2) {
    throw std::invalid_argument("WriteMatches: an image cannot match itself (" +
                                std::to_string(image_id1) + ")");
  }
  const image_pair_t pair_id = PairIdFromImageIds(image_id1, image_id2);
  MatchMatrix stored = matches;
  if (ShouldSwapImagePair(image_id1, image_id2) && stored.rows() > 0) {
    stored.col(0).swap(stored.col(1));
  }
  Transaction transaction(*this);
  Statement del(*this, "DELETE FROM matches WHERE pair_id = ?");
  del.BindInt64(1, static_cast<int64_t>(pair_id)).Run();
  Statement stmt(*this,
                 "INSERT INTO matches(pair_id, rows, cols, data) "
                 "VALUES(?, ?, ?, ?)");
  stmt.BindInt64(1, static_cast<int64_t>(pair_id));
  BindMatrixBlob(&stmt, 2, stored);
  stmt.Run();
  transaction.Commit();
}

// ----------------------------------------------------- two_view_geometries

std::optional<TwoViewGeometry> Database::ReadTwoViewGeometry(
    image_t image_id1, image_t image_id2) const {
  const image_pair_t pair_id = PairIdFromImageIds(image_id1, image_id2);
  Statement stmt(*this,
                 "SELECT pair_id, rows, cols, data, config, F, E, H, qvec, "
                 "tvec FROM two_view_geometries WHERE pair_id = ?");
  stmt.BindInt64(1, static_cast<int64_t>(pair_id));
  if (!stmt.Step()) return std::nullopt;
  TwoViewGeometry g = GeometryFromRow(*this, stmt, pair_id);
  if (ShouldSwapImagePair(image_id1, image_id2)) g = InvertTwoViewGeometry(g);
  return g;
}

std::vector<ImagePairGeometry> Database::ReadAllTwoViewGeometries() const {
  Statement stmt(*this,
                 "SELECT pair_id, rows, cols, data, config, F, E, H, qvec, "
                 "tvec FROM two_view_geometries ORDER BY pair_id");
  std::vector<ImagePairGeometry> all;
  while (stmt.Step()) {
    const auto pair_id = static_cast<image_pair_t>(stmt.ColumnInt64(0));
    ImagePairGeometry pair;
    std::tie(pair.image_id1, pair.image_id2) = ImageIdsFromPairId(pair_id);
    pair.geometry = GeometryFromRow(*this, stmt, pair_id);
    all.push_back(std::move(pair));
  }
  return all;
}

void Database::WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                                    const TwoViewGeometry& geometry) {
  RequireWritable("two_view_geometries");
  if (image_id1 == image_id2) {
    throw std::invalid_argument(
        "WriteTwoViewGeometry: an image cannot match itself (" +
        std::to_string(image_id1) + ")");
  }
  const image_pair_t pair_id = PairIdFromImageIds(image_id1, image_id2);
  const TwoViewGeometry stored = ShouldSwapImagePair(image_id1, image_id2)
                                     ? InvertTwoViewGeometry(geometry)
                                     : geometry;
  Transaction transaction(*this);
  Statement del(*this, "DELETE FROM two_view_geometries WHERE pair_id = ?");
  del.BindInt64(1, static_cast<int64_t>(pair_id)).Run();
  Statement stmt(*this,
                 "INSERT INTO two_view_geometries(pair_id, rows, cols, data, "
                 "config, F, E, H, qvec, tvec) "
                 "VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
  stmt.BindInt64(1, static_cast<int64_t>(pair_id));
  BindMatrixBlob(&stmt, 2, stored.inlier_matches);
  stmt.BindInt64(5, stored.config);
  BindOptionalMatrix3(&stmt, 6, stored.F);
  BindOptionalMatrix3(&stmt, 7, stored.E);
  BindOptionalMatrix3(&stmt, 8, stored.H);
  BindOptionalVector<4>(&stmt, 9, stored.qvec);
  BindOptionalVector<3>(&stmt, 10, stored.tvec);
  stmt.Run();
  transaction.Commit();
}

// ------------------------------------------------------------- Transaction

Transaction::Transaction(Database& db) : db_(db) {
  if (!db_.db_) throw InputError(db_.path(), "database is closed");
  depth_ = db_.transaction_depth_ + 1;
  if (depth_ == 1) {
    db_.Execute(db_.read_only() ? "BEGIN" : "BEGIN IMMEDIATE");
  } else {
    db_.Execute("SAVEPOINT treemorph_" + std::to_string(depth_));
  }
  db_.transaction_depth_ = depth_;
}

Transaction::~Transaction() {
  if (!done_) Rollback();
}

void Transaction::Commit() {
  if (done_) return;
  if (db_.transaction_depth_ != depth_) {
    throw std::logic_error("Transaction::Commit: nested guard still open");
  }
  if (depth_ == 1) {
    db_.Execute("COMMIT");
  } else {
    db_.Execute("RELEASE SAVEPOINT treemorph_" + std::to_string(depth_));
  }
  done_ = true;
  db_.transaction_depth_ = depth_ - 1;
}

void Transaction::Rollback() noexcept {
  done_ = true;
  db_.transaction_depth_ = depth_ - 1;
  if (!db_.db_) return;
  const std::string sql =
      depth_ == 1
          ? "ROLLBACK"
          : "ROLLBACK TO SAVEPOINT treemorph_" + std::to_string(depth_) +
                "; RELEASE SAVEPOINT treemorph_" + std::to_string(depth_);
  sqlite3_exec(db_.db_, sql.c_str(), nullptr, nullptr, nullptr);
}

}  // namespace treemorph
