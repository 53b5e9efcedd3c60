#include "colmap_ext/model_io.h"

#include <unistd.h>

#include <charconv>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string_view>
#include <unordered_set>
#include <utility>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"

namespace treemorph {
namespace fs = std::filesystem;

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "COLMAP's binary models are little-endian; this reader copies "
              "bytes as they are");

namespace {

const char* const kBinaryNames[3] = {"cameras.bin", "images.bin",
                                     "points3D.bin"};
const char* const kTextNames[3] = {"cameras.txt", "images.txt", "points3D.txt"};

std::string Join(const std::string& folder, const char* name) {
  return (fs::path(folder) / name).string();
}

// Minimum encoded sizes, used to reject counts the file cannot hold before
// allocating anything.
constexpr size_t kMinCameraBytes = 4 + 4 + 8 + 8;
constexpr size_t kMinImageBytes = 4 + 7 * 8 + 4 + 1 + 8;
constexpr size_t kPoint2DBytes = 8 + 8 + 8;
constexpr size_t kMinPoint3DBytes = 8 + 3 * 8 + 3 + 8 + 8;
constexpr size_t kTrackElementBytes = 4 + 4;

// ---------------------------------------------------------------------------
// Binary reading.

class BinaryReader {
 public:
  BinaryReader(std::string path)
      : path_(std::move(path)), data_(ReadFileToString(path_)) {}

  const std::string& path() const { return path_; }
  size_t remaining() const { return data_.size() - pos_; }

  template <typename T>
  T Read(const char* what) {
    Need(sizeof(T), what);
    T value;
    std::memcpy(&value, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }

  std::string ReadCString(const char* what) {
    const size_t end = data_.find('\0', pos_);
    if (end == std::string::npos) {
      Fail(std::string("truncated: ") + what + " at byte " +
           std::to_string(pos_) + " has no terminating NUL");
    }
    std::string s = data_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return s;
  }

  // Throws unless `count` items of at least `min_bytes` each fit in the
  // rest of the file.
  void CheckCount(uint64_t count, size_t min_bytes, const std::string& what) {
    if (count > remaining() / min_bytes) {
      Fail(what + " count " + std::to_string(count) + " needs at least " +
           std::to_string(min_bytes) + " bytes each but only " +
           std::to_string(remaining()) +
           " bytes remain (truncated or corrupt)");
    }
  }

  void ExpectEnd(const char* what) {
    if (remaining() != 0) {
      Fail(std::to_string(remaining()) + " unexpected trailing bytes after " +
           what);
    }
  }

  [[noreturn]] void Fail(const std::string& problem) const {
    throw InputError(path_, problem);
  }

 private:
  void Need(size_t n, const char* what) {
    if (remaining() < n) {
      Fail(std::string("truncated: file ends at byte ") +
           std::to_string(data_.size()) + " while reading " + what);
    }
  }

  std::string path_;
  std::string data_;
  size_t pos_ = 0;
};

std::vector<ModelCamera> ReadCamerasBinary(const std::string& path) {
  BinaryReader in(path);
  const uint64_t n = in.Read<uint64_t>("the number of cameras");
  in.CheckCount(n, kMinCameraBytes, "camera");
  std::vector<ModelCamera> cameras(n);
  std::unordered_set<camera_t> ids;
  for (ModelCamera& camera : cameras) {
    camera.camera_id = in.Read<camera_t>("a camera id");
    camera.model_id = in.Read<int32_t>("a camera model id");
    const CameraModelInfo* info = FindCameraModel(camera.model_id);
    if (info == nullptr) {
      in.Fail("camera " + std::to_string(camera.camera_id) +
              ": unknown camera model id " + std::to_string(camera.model_id));
    }
    if (!ids.insert(camera.camera_id).second) {
      in.Fail("duplicate camera id " + std::to_string(camera.camera_id));
    }
    camera.width = in.Read<uint64_t>("a camera width");
    camera.height = in.Read<uint64_t>("a camera height");
    camera.params.resize(info->num_params);
    for (double& p : camera.params) p = in.Read<double>("camera parameters");
  }
  in.ExpectEnd("the last camera");
  return cameras;
}

std::vector<ModelImage> ReadImagesBinary(const std::string& path) {
  BinaryReader in(path);
  const uint64_t n = in.Read<uint64_t>("the number of images");
  in.CheckCount(n, kMinImageBytes, "image");
  std::vector<ModelImage> images(n);
  std::unordered_set<image_t> ids;
  std::unordered_set<std::string> names;
  for (ModelImage& image : images) {
    image.image_id = in.Read<image_t>("an image id");
    if (!ids.insert(image.image_id).second) {
      in.Fail("duplicate image id " + std::to_string(image.image_id));
    }
    double qvec[4];
    for (double& q : qvec) q = in.Read<double>("an image quaternion");
    image.cam_from_world.rotation = QuaternionFromColmap(qvec);
    for (int i = 0; i < 3; ++i) {
      image.cam_from_world.translation[i] =
          in.Read<double>("an image translation");
    }
    image.camera_id = in.Read<camera_t>("an image's camera id");
    image.name = in.ReadCString("an image name");
    if (!names.insert(image.name).second) {
      in.Fail("duplicate image name '" + image.name + "'");
    }
    const uint64_t num_points2D =
        in.Read<uint64_t>("an image's number of 2D points");
    in.CheckCount(num_points2D, kPoint2DBytes,
                  "image " + std::to_string(image.image_id) + ": 2D point");
    image.points2D.resize(num_points2D);
    for (ModelPoint2D& p : image.points2D) {
      p.xy.x() = in.Read<double>("a 2D point");
      p.xy.y() = in.Read<double>("a 2D point");
      p.point3D_id = in.Read<point3D_t>("a 2D point's 3D point id");
    }
  }
  in.ExpectEnd("the last image");
  return images;
}

std::vector<ModelPoint3D> ReadPoints3DBinary(const std::string& path) {
  BinaryReader in(path);
  const uint64_t n = in.Read<uint64_t>("the number of 3D points");
  in.CheckCount(n, kMinPoint3DBytes, "3D point");
  std::vector<ModelPoint3D> points(n);
  std::unordered_set<point3D_t> ids;
  for (ModelPoint3D& point : points) {
    point.point3D_id = in.Read<point3D_t>("a 3D point id");
    if (!ids.insert(point.point3D_id).second) {
      in.Fail("duplicate 3D point id " + std::to_string(point.point3D_id));
    }
    for (int i = 0; i < 3; ++i) point.xyz[i] = in.Read<double>("a 3D point");
    for (uint8_t& c : point.rgb) c = in.Read<uint8_t>("a 3D point colour");
    point.error = in.Read<double>("a 3D point error");
    const uint64_t track_length = in.Read<uint64_t>("a track length");
    in.CheckCount(
        track_length, kTrackElementBytes,
        "3D point " + std::to_string(point.point3D_id) + ": track element");
    point.track.resize(track_length);
    for (TrackElement& e : point.track) {
      e.image_id = in.Read<image_t>("a track element");
      e.point2D_idx = in.Read<point2D_t>("a track element");
    }
  }
  in.ExpectEnd("the last 3D point");
  return points;
}

// ---------------------------------------------------------------------------
// Text reading.

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' ||
         c == '\f';
}

// One file's lines; Fail() names the file and the current line.
class TextReader {
 public:
  explicit TextReader(std::string path)
      : path_(std::move(path)), data_(ReadFileToString(path_)) {
    size_t start = 0;
    while (start < data_.size()) {
      size_t end = data_.find('\n', start);
      if (end == std::string::npos) end = data_.size();
      std::string_view line(data_.data() + start, end - start);
      // Like COLMAP (StringTrim), ignore white space at both ends of a line
      // (COLMAP itself writes "... ERROR " for a point with an empty track).
      while (!line.empty() && IsSpace(line.front())) line.remove_prefix(1);
      while (!line.empty() && IsSpace(line.back())) line.remove_suffix(1);
      lines_.push_back(line);
      start = end + 1;
    }
  }

  // Next line that is neither empty nor a comment; false at the end.
  bool NextRecord(std::string_view* line) {
    while (next_ < lines_.size()) {
      const std::string_view l = lines_[next_++];
      if (l.empty() || l.front() == '#') continue;
      *line = l;
      return true;
    }
    return false;
  }

  // The very next line, whatever it holds; false at the end.
  bool NextLine(std::string_view* line) {
    if (next_ >= lines_.size()) return false;
    *line = lines_[next_++];
    return true;
  }

  // Fields split on single spaces; an empty line has none.
  std::vector<std::string_view> Fields(std::string_view line) const {
    std::vector<std::string_view> fields;
    if (line.empty()) return fields;
    size_t start = 0;
    while (true) {
      const size_t end = line.find(' ', start);
      const std::string_view f =
          line.substr(start, end == std::string_view::npos ? end : end - start);
      if (f.empty()) {
        Fail("empty field (a double space)");
      }
      if (f.find('\t') != std::string_view::npos) {
        Fail("tab in field '" + std::string(f) +
             "' (fields are split on "
             "single spaces)");
      }
      fields.push_back(f);
      if (end == std::string_view::npos) break;
      start = end + 1;
    }
    return fields;
  }

  double ParseDouble(std::string_view f, const char* what) const {
    double value = 0.0;
    const auto [ptr, ec] =
        std::from_chars(f.data(), f.data() + f.size(), value);
    if (ec != std::errc() || ptr != f.data() + f.size()) {
      Fail(std::string("bad number '") + std::string(f) + "' for " + what);
    }
    return value;
  }

  uint64_t ParseUnsigned(std::string_view f, uint64_t max,
                         const char* what) const {
    uint64_t value = 0;
    const auto [ptr, ec] =
        std::from_chars(f.data(), f.data() + f.size(), value);
    if (ec != std::errc() || ptr != f.data() + f.size() || value > max) {
      Fail(std::string("bad ") + what + " '" + std::string(f) + "'");
    }
    return value;
  }

  [[noreturn]] void Fail(const std::string& problem) const {
    throw InputError(path_, "line " + std::to_string(next_) + ": " + problem);
  }

 private:
  std::string path_;
  std::string data_;
  std::vector<std::string_view> lines_;
  size_t next_ = 0;  // index of the next line; == 1-based number of current
};

constexpr uint64_t kMaxU32 = std::numeric_limits<uint32_t>::max();
constexpr uint64_t kMaxU64 = std::numeric_limits<uint64_t>::max();

std::vector<ModelCamera> ReadCamerasText(const std::string& path) {
  TextReader in(path);
  std::vector<ModelCamera> cameras;
  std::unordered_set<camera_t> ids;
  std::string_view line;
  while (in.NextRecord(&line)) {
    const auto f = in.Fields(line);
    if (f.size() < 4) {
      in.Fail("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], got " +
              std::to_string(f.size()) + " fields");
    }
    ModelCamera camera;
    camera.camera_id =
        static_cast<camera_t>(in.ParseUnsigned(f[0], kMaxU32, "camera id"));
    const CameraModelInfo* info = FindCameraModel(std::string(f[1]));
    if (info == nullptr) {
      in.Fail("unknown camera model '" + std::string(f[1]) + "'");
    }
    camera.model_id = static_cast<int>(info->id);
    camera.width = in.ParseUnsigned(f[2], kMaxU64, "camera width");
    camera.height = in.ParseUnsigned(f[3], kMaxU64, "camera height");
    if (static_cast<int>(f.size()) - 4 != info->num_params) {
      in.Fail(std::string(info->name) + " needs " +
              std::to_string(info->num_params) + " parameters, got " +
              std::to_string(f.size() - 4));
    }
    for (size_t i = 4; i < f.size(); ++i) {
      camera.params.push_back(in.ParseDouble(f[i], "a camera parameter"));
    }
    if (!ids.insert(camera.camera_id).second) {
      in.Fail("duplicate camera id " + std::to_string(camera.camera_id));
    }
    cameras.push_back(std::move(camera));
  }
  return cameras;
}

std::vector<ModelImage> ReadImagesText(const std::string& path) {
  TextReader in(path);
  std::vector<ModelImage> images;
  std::unordered_set<image_t> ids;
  std::unordered_set<std::string> names;
  std::string_view line;
  while (in.NextRecord(&line)) {
    const auto f = in.Fields(line);
    if (f.size() != 10) {
      in.Fail("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, got " +
              std::to_string(f.size()) + " fields");
    }
    ModelImage image;
    image.image_id =
        static_cast<image_t>(in.ParseUnsigned(f[0], kMaxU32, "image id"));
    double qvec[4];
    for (int i = 0; i < 4; ++i) {
      qvec[i] = in.ParseDouble(f[1 + i], "a quaternion component");
    }
    image.cam_from_world.rotation = QuaternionFromColmap(qvec);
    for (int i = 0; i < 3; ++i) {
      image.cam_from_world.translation[i] =
          in.ParseDouble(f[5 + i], "a translation component");
    }
    image.camera_id =
        static_cast<camera_t>(in.ParseUnsigned(f[8], kMaxU32, "camera id"));
    image.name = std::string(f[9]);
    if (!ids.insert(image.image_id).second) {
      in.Fail("duplicate image id " + std::to_string(image.image_id));
    }
    if (!names.insert(image.name).second) {
      in.Fail("duplicate image name '" + image.name + "'");
    }
    // The POINTS2D line (may be empty; may be missing at the very end).
    std::string_view points_line;
    if (in.NextLine(&points_line)) {
      const auto p = in.Fields(points_line);
      if (p.size() % 3 != 0) {
        in.Fail("POINTS2D of image " + std::to_string(image.image_id) +
                " must be triples X Y POINT3D_ID, got " +
                std::to_string(p.size()) + " values");
      }
      image.points2D.resize(p.size() / 3);
      for (size_t i = 0; i < image.points2D.size(); ++i) {
        ModelPoint2D& point = image.points2D[i];
        point.xy.x() = in.ParseDouble(p[3 * i], "a 2D point x");
        point.xy.y() = in.ParseDouble(p[3 * i + 1], "a 2D point y");
        point.point3D_id =
            p[3 * i + 2] == "-1"
                ? kInvalidPoint3DId
                : in.ParseUnsigned(p[3 * i + 2], kMaxU64, "3D point id");
      }
    }
    images.push_back(std::move(image));
  }
  return images;
}

std::vector<ModelPoint3D> ReadPoints3DText(const std::string& path) {
  TextReader in(path);
  std::vector<ModelPoint3D> points;
  std::unordered_set<point3D_t> ids;
  std::string_view line;
  while (in.NextRecord(&line)) {
    const auto f = in.Fields(line);
    if (f.size() < 8 || (f.size() - 8) % 2 != 0) {
      in.Fail(
          "expected POINT3D_ID X Y Z R G B ERROR TRACK[] (pairs "
          "IMAGE_ID POINT2D_IDX), got " +
          std::to_string(f.size()) + " fields");
    }
    ModelPoint3D point;
    point.point3D_id = in.ParseUnsigned(f[0], kMaxU64, "3D point id");
    for (int i = 0; i < 3; ++i) {
      point.xyz[i] = in.ParseDouble(f[1 + i], "a 3D point coordinate");
    }
    for (int i = 0; i < 3; ++i) {
      point.rgb[i] =
          static_cast<uint8_t>(in.ParseUnsigned(f[4 + i], 255, "colour"));
    }
    point.error = in.ParseDouble(f[7], "the error");
    point.track.resize((f.size() - 8) / 2);
    for (size_t i = 0; i < point.track.size(); ++i) {
      point.track[i].image_id = static_cast<image_t>(
          in.ParseUnsigned(f[8 + 2 * i], kMaxU32, "track image id"));
      point.track[i].point2D_idx = static_cast<point2D_t>(
          in.ParseUnsigned(f[9 + 2 * i], kMaxU32, "track 2D point index"));
    }
    if (!ids.insert(point.point3D_id).second) {
      in.Fail("duplicate 3D point id " + std::to_string(point.point3D_id));
    }
    points.push_back(std::move(point));
  }
  return points;
}

// ---------------------------------------------------------------------------
// Writing.

template <typename T>
void Append(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

// 17 significant digits round-trip every double exactly and match COLMAP's
// own text writer (precision 17).
void AppendDouble(std::string* out, double value) {
  char buffer[40];
  const int n = std::snprintf(buffer, sizeof(buffer), "%.17g", value);
  out->append(buffer, n);
}

// The header means, formatted as COLMAP 3.8 does (precision 17).
std::string HeaderFormat(double value) {
  std::string s;
  AppendDouble(&s, value);
  return s;
}

// COLMAP's observation count: 2D points that reference a 3D point.
size_t CountObservations(const Reconstruction& rec) {
  size_t n = 0;
  for (const ModelImage& image : rec.images) {
    for (const ModelPoint2D& p : image.points2D) {
      if (p.point3D_id != kInvalidPoint3DId) ++n;
    }
  }
  return n;
}

void CheckFolderForReading(const std::string& path) {
  if (!fs::is_directory(path)) {
    throw InputError(path, fs::exists(path) ? "is not a folder"
                                            : "model folder does not exist");
  }
}

void WriteModelFiles(
    const std::string& folder,
    const std::vector<std::pair<std::string, std::string>>& files) {
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (!fs::is_directory(folder)) {
    throw InputError(folder, "cannot create the model folder" +
                                 (ec ? ": " + ec.message() : std::string()));
  }
  // Stage all files completely, then rename them into place, so that an
  // error while writing leaves the previous model as it was.
  std::vector<std::pair<std::string, std::string>> staged;  // tmp, final
  auto remove_staged = [&staged](size_t from) {
    for (size_t i = from; i < staged.size(); ++i) {
      std::error_code ignored;
      fs::remove(staged[i].first, ignored);
    }
  };
  try {
    // (Not a structured binding: clang 14 cannot capture one in a lambda.)
    for (const auto& file : files) {
      const std::string& name = file.first;
      const std::string& contents = file.second;
      const std::string final_path = Join(folder, name.c_str());
      const std::string tmp =
          Join(folder,
               ("." + name + ".staged." + std::to_string(::getpid())).c_str());
      staged.emplace_back(tmp, final_path);
      WriteFileAtomically(tmp, [&contents, &final_path](std::ostream& out) {
        out.write(contents.data(),
                  static_cast<std::streamsize>(contents.size()));
        if (!out) throw InputError(final_path, "write failed");
      });
    }
  } catch (...) {
    remove_staged(0);
    throw;
  }
  for (size_t i = 0; i < staged.size(); ++i) {
    fs::rename(staged[i].first, staged[i].second, ec);
    if (ec) {
      remove_staged(i);
      throw InputError(staged[i].second,
                       "cannot replace file: " + ec.message());
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------

ModelFormat DetectModelFormat(const std::string& path) {
  for (const char* name : kBinaryNames) {
    if (!fs::is_regular_file(Join(path, name))) return ModelFormat::kText;
  }
  return ModelFormat::kBinary;
}

Reconstruction ReadBinaryModel(const std::string& path) {
  CheckFolderForReading(path);
  Reconstruction rec;
  rec.cameras = ReadCamerasBinary(Join(path, kBinaryNames[0]));
  rec.images = ReadImagesBinary(Join(path, kBinaryNames[1]));
  rec.points3D = ReadPoints3DBinary(Join(path, kBinaryNames[2]));
  rec.Reindex();
  return rec;
}

Reconstruction ReadTextModel(const std::string& path) {
  CheckFolderForReading(path);
  Reconstruction rec;
  rec.cameras = ReadCamerasText(Join(path, kTextNames[0]));
  rec.images = ReadImagesText(Join(path, kTextNames[1]));
  rec.points3D = ReadPoints3DText(Join(path, kTextNames[2]));
  rec.Reindex();
  return rec;
}

Reconstruction ReadModel(const std::string& path) {
  CheckFolderForReading(path);
  if (DetectModelFormat(path) == ModelFormat::kBinary) {
    return ReadBinaryModel(path);
  }
  bool any_text = false;
  for (const char* name : kTextNames) {
    any_text = any_text || fs::exists(Join(path, name));
  }
  if (!any_text) {
    throw InputError(path,
                     "no COLMAP model: needs cameras, images and points3D as "
                     ".bin or .txt");
  }
  return ReadTextModel(path);
}

std::string SerializeCamerasBinary(const Reconstruction& rec) {
  std::string out;
  Append<uint64_t>(&out, rec.cameras.size());
  for (const ModelCamera& camera : rec.cameras) {
    Append<camera_t>(&out, camera.camera_id);
    Append<int32_t>(&out, camera.model_id);
    Append<uint64_t>(&out, camera.width);
    Append<uint64_t>(&out, camera.height);
    for (double p : camera.params) Append<double>(&out, p);
  }
  return out;
}

std::string SerializeImagesBinary(const Reconstruction& rec) {
  std::string out;
  Append<uint64_t>(&out, rec.images.size());
  for (const ModelImage& image : rec.images) {
    Append<image_t>(&out, image.image_id);
    double qvec[4];
    QuaternionToColmap(image.cam_from_world.rotation, qvec);
    for (double q : qvec) Append<double>(&out, q);
    for (int i = 0; i < 3; ++i) {
      Append<double>(&out, image.cam_from_world.translation[i]);
    }
    Append<camera_t>(&out, image.camera_id);
    out.append(image.name.c_str(), image.name.size() + 1);
    Append<uint64_t>(&out, image.points2D.size());
    for (const ModelPoint2D& p : image.points2D) {
      Append<double>(&out, p.xy.x());
      Append<double>(&out, p.xy.y());
      Append<point3D_t>(&out, p.point3D_id);
    }
  }
  return out;
}

std::string SerializePoints3DBinary(const Reconstruction& rec) {
  std::string out;
  Append<uint64_t>(&out, rec.points3D.size());
  for (const ModelPoint3D& point : rec.points3D) {
    Append<point3D_t>(&out, point.point3D_id);
    for (int i = 0; i < 3; ++i) Append<double>(&out, point.xyz[i]);
    for (uint8_t c : point.rgb) Append<uint8_t>(&out, c);
    Append<double>(&out, point.error);
    Append<uint64_t>(&out, point.track.size());
    for (const TrackElement& e : point.track) {
      Append<image_t>(&out, e.image_id);
      Append<point2D_t>(&out, e.point2D_idx);
    }
  }
  return out;
}

std::string SerializeCamerasText(const Reconstruction& rec) {
  std::string out =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: " +
      std::to_string(rec.cameras.size()) + "\n";
  for (const ModelCamera& camera : rec.cameras) {
    const CameraModelInfo* info = FindCameraModel(camera.model_id);
    if (info == nullptr) {
      throw std::invalid_argument("camera " + std::to_string(camera.camera_id) +
                                  ": unknown camera model id " +
                                  std::to_string(camera.model_id));
    }
    out += std::to_string(camera.camera_id) + " " + info->name + " " +
           std::to_string(camera.width) + " " + std::to_string(camera.height);
    for (double p : camera.params) {
      out += ' ';
      AppendDouble(&out, p);
    }
    out += '\n';
  }
  return out;
}

std::string SerializeImagesText(const Reconstruction& rec) {
  const double mean_observations =
      rec.images.empty()
          ? 0.0
          : static_cast<double>(CountObservations(rec)) / rec.images.size();
  std::string out =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      "# Number of images: " +
      std::to_string(rec.images.size()) +
      ", mean observations per image: " + HeaderFormat(mean_observations) +
      "\n";
  for (const ModelImage& image : rec.images) {
    if (image.name.empty() ||
        image.name.find_first_of(" \t\r\n\v\f") != std::string::npos) {
      throw std::invalid_argument(
          "image " + std::to_string(image.image_id) + ": name '" + image.name +
          "' cannot be stored in images.txt (empty or contains whitespace)");
    }
    out += std::to_string(image.image_id);
    double qvec[4];
    QuaternionToColmap(image.cam_from_world.rotation, qvec);
    for (double q : qvec) {
      out += ' ';
      AppendDouble(&out, q);
    }
    for (int i = 0; i < 3; ++i) {
      out += ' ';
      AppendDouble(&out, image.cam_from_world.translation[i]);
    }
    out += " " + std::to_string(image.camera_id) + " " + image.name + "\n";
    for (size_t i = 0; i < image.points2D.size(); ++i) {
      const ModelPoint2D& p = image.points2D[i];
      if (i > 0) out += ' ';
      AppendDouble(&out, p.xy.x());
      out += ' ';
      AppendDouble(&out, p.xy.y());
      out += ' ';
      out += p.point3D_id == kInvalidPoint3DId ? std::string("-1")
                                               : std::to_string(p.point3D_id);
    }
    out += '\n';
  }
  return out;
}

std::string SerializePoints3DText(const Reconstruction& rec) {
  const double mean_track_length =
      rec.points3D.empty()
          ? 0.0
          : static_cast<double>(CountObservations(rec)) / rec.points3D.size();
  std::string out =
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, "
      "POINT2D_IDX)\n"
      "# Number of points: " +
      std::to_string(rec.points3D.size()) +
      ", mean track length: " + HeaderFormat(mean_track_length) + "\n";
  for (const ModelPoint3D& point : rec.points3D) {
    out += std::to_string(point.point3D_id);
    for (int i = 0; i < 3; ++i) {
      out += ' ';
      AppendDouble(&out, point.xyz[i]);
    }
    for (uint8_t c : point.rgb) out += " " + std::to_string(c);
    out += ' ';
    AppendDouble(&out, point.error);
    for (const TrackElement& e : point.track) {
      out += " " + std::to_string(e.image_id) + " " +
             std::to_string(e.point2D_idx);
    }
    out += '\n';
  }
  return out;
}

void WriteBinaryModel(const std::string& path, const Reconstruction& rec) {
  for (const ModelCamera& camera : rec.cameras) {
    const CameraModelInfo* info = FindCameraModel(camera.model_id);
    if (info == nullptr ||
        static_cast<int>(camera.params.size()) != info->num_params) {
      throw InputError(Join(path, kBinaryNames[0]),
                       "camera " + std::to_string(camera.camera_id) +
                           ": unknown camera model or wrong parameter count");
    }
  }
  WriteModelFiles(path, {{kBinaryNames[0], SerializeCamerasBinary(rec)},
                         {kBinaryNames[1], SerializeImagesBinary(rec)},
                         {kBinaryNames[2], SerializePoints3DBinary(rec)}});
}

void WriteTextModel(const std::string& path, const Reconstruction& rec) {
  std::vector<std::pair<std::string, std::string>> files;
  const std::pair<const char*, std::string (*)(const Reconstruction&)>
      serializers[3] = {{kTextNames[0], &SerializeCamerasText},
                        {kTextNames[1], &SerializeImagesText},
                        {kTextNames[2], &SerializePoints3DText}};
  for (const auto& [name, serialize] : serializers) {
    try {
      files.emplace_back(name, serialize(rec));
    } catch (const std::invalid_argument& e) {
      throw InputError(Join(path, name), e.what());
    }
  }
  WriteModelFiles(path, files);
}

void WriteModel(const std::string& path, const Reconstruction& rec,
                ModelFormat format) {
  if (format == ModelFormat::kBinary) {
    WriteBinaryModel(path, rec);
  } else {
    WriteTextModel(path, rec);
  }
}

ModelStats ComputeModelStats(const Reconstruction& rec) {
  ModelStats s;
  s.num_cameras = rec.cameras.size();
  s.num_images = rec.images.size();
  s.num_registered_images = rec.images.size();
  s.num_points3D = rec.points3D.size();
  s.num_observations = CountObservations(rec);
  if (s.num_points3D > 0) {
    s.mean_track_length =
        static_cast<double>(s.num_observations) / s.num_points3D;
  }
  if (s.num_registered_images > 0) {
    s.mean_observations_per_image =
        static_cast<double>(s.num_observations) / s.num_registered_images;
  }

  double error_sum = 0.0;
  double recomputed_sum = 0.0;
  size_t num_recomputed_points = 0;
  for (const ModelPoint3D& point : rec.points3D) {
    if (point.error != -1.0) {
      error_sum += point.error;
      ++s.num_points_with_error;
    }
    double point_sum = 0.0;
    size_t point_count = 0;
    for (const TrackElement& e : point.track) {
      const ModelImage* image = rec.FindImage(e.image_id);
      const ModelCamera* camera =
          image ? rec.FindCamera(image->camera_id) : nullptr;
      const CameraModelInfo* info =
          camera ? FindCameraModel(camera->model_id) : nullptr;
      if (info == nullptr ||
          static_cast<int>(camera->params.size()) != info->num_params ||
          e.point2D_idx >= image->points2D.size()) {
        ++s.num_unprojectable_observations;
        continue;
      }
      const Eigen::Vector3d x_cam = image->cam_from_world * point.xyz;
      if (!(x_cam.z() > std::numeric_limits<double>::epsilon())) {
        ++s.num_unprojectable_observations;
        continue;
      }
      Eigen::Vector2d uv;
      ImageFromNormalized(info->id, camera->params.data(),
                          x_cam.x() / x_cam.z(), x_cam.y() / x_cam.z(), &uv.x(),
                          &uv.y());
      point_sum += (uv - image->points2D[e.point2D_idx].xy).norm();
      ++point_count;
      ++s.num_reprojected_observations;
    }
    if (point_count > 0) {
      recomputed_sum += point_sum / point_count;
      ++num_recomputed_points;
    }
  }
  if (s.num_points_with_error > 0) {
    s.mean_reprojection_error_px = error_sum / s.num_points_with_error;
  }
  if (num_recomputed_points > 0) {
    s.recomputed_mean_reprojection_error_px =
        recomputed_sum / num_recomputed_points;
  }
  return s;
}

}  // namespace treemorph
