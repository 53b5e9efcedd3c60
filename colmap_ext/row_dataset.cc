#include "colmap_ext/row_dataset.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <stdexcept>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"

namespace treemorph {
namespace fs = std::filesystem;

namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string SizeText(const cv::Size& s) {
  return std::to_string(s.width) + "x" + std::to_string(s.height);
}

bool IsHidden(const fs::path& p) {
  const std::string name = p.filename().string();
  return !name.empty() && name[0] == '.';
}

// Regular, non-hidden files of `dir` keyed by stem, sorted by name. Throws
// for an extension not in `extensions` or two files with the same stem.
std::map<std::string, std::string> ListFiles(
    const fs::path& dir, const std::set<std::string>& extensions,
    const std::string& what) {
  std::map<std::string, std::string> files;
  std::error_code ec;
  fs::directory_iterator it(dir, ec);
  if (ec) throw InputError(dir.string(), "cannot list folder: " + ec.message());
  for (const auto& entry : it) {
    if (IsHidden(entry.path())) continue;
    const std::string path = entry.path().string();
    if (!entry.is_regular_file()) {
      throw InputError(path, "unexpected entry in " + what + " folder");
    }
    const std::string ext = Lower(entry.path().extension().string());
    if (!extensions.count(ext)) {
      std::string list;
      for (const auto& e : extensions) list += (list.empty() ? "" : ", ") + e;
      throw InputError(path, "not a " + what + " file (expected " + list + ")");
    }
    const std::string stem = entry.path().stem().string();
    const auto [pos, inserted] = files.emplace(stem, path);
    if (!inserted) {
      throw InputError(path, "two " + what + " files with stem \"" + stem +
                                 "\" (also " + pos->second + ")");
    }
  }
  return files;
}

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) |
         (uint32_t(p[2]) << 8) | uint32_t(p[3]);
}

std::string ReadPrefix(const std::string& path, size_t max_bytes) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw InputError(
        path, fs::exists(path) ? "cannot be read" : "file does not exist");
  }
  std::string data(max_bytes, '\0');
  in.read(&data[0], static_cast<std::streamsize>(max_bytes));
  data.resize(static_cast<size_t>(in.gcount()));
  return data;
}

ImageHeader JpegHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot be read");
  auto byte = [&]() {
    const int c = in.get();
    if (c == EOF) throw InputError(path, "truncated JPEG");
    return c;
  };
  byte();
  byte();  // SOI
  while (true) {
    int marker = byte();
    if (marker != 0xFF) throw InputError(path, "malformed JPEG");
    while (marker == 0xFF) marker = byte();
    if (marker == 0xD8 || (marker >= 0xD0 && marker <= 0xD7) ||
        marker == 0x01) {
      continue;  // markers without a length
    }
    const int length_hi = byte();
    const int length = (length_hi << 8) | byte();
    if (length < 2) throw InputError(path, "malformed JPEG");
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 &&
                     marker != 0xC8 && marker != 0xCC;
    if (sof) {
      ImageHeader h;
      h.bit_depth = byte();
      // One call per statement: the operands of | are unsequenced, so
      // (byte() << 8) | byte() may read the two bytes in either order.
      const int height_hi = byte();
      const int height = (height_hi << 8) | byte();
      const int width_hi = byte();
      const int width = (width_hi << 8) | byte();
      h.channels = byte();
      h.size = cv::Size(width, height);
      return h;
    }
    in.seekg(length - 2, std::ios::cur);
    if (!in) throw InputError(path, "truncated JPEG");
  }
}

// Encodes `image` by the extension of `path` and writes it atomically.
void WriteEncoded(const std::string& path, const cv::Mat& image) {
  std::string ext = Lower(fs::path(path).extension().string());
  if (ext != ".png" && ext != ".jpg" && ext != ".jpeg") {
    throw InputError(path, "image file name must end in .png, .jpg or .jpeg");
  }
  std::vector<uchar> buffer;
  std::vector<int> params;
  if (ext != ".png") params = {cv::IMWRITE_JPEG_QUALITY, 95};
  bool ok = false;
  try {
    ok = cv::imencode(ext, image, buffer, params);
  } catch (const cv::Exception& e) {
    throw InputError(path, std::string("cannot encode image: ") + e.what());
  }
  if (!ok) throw InputError(path, "cannot encode image");
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(buffer.data()),
              static_cast<std::streamsize>(buffer.size()));
  });
}

// Largest image decoded: 2^26 pixels (8192 x 8192; a row's frames are far
// smaller). A PNG or JPEG header declaring more is refused before decoding,
// which would allocate the whole image up front (a 200-byte PNG can declare
// 30000 x 30000 RGBA: 3.6 GB).
constexpr int64_t kMaxImagePixels = int64_t{1} << 26;

cv::Mat DecodeFile(const std::string& path) {
  if (!fs::is_regular_file(path)) {
    throw InputError(path, "file does not exist");
  }
  const std::string data = ReadFileToString(path);
  if (data.empty()) throw InputError(path, "empty image file");
  // Only PNG and JPEG are decoded (the formats of a row; OpenCV's other
  // decoders are not offered to outside files).
  const ImageHeader header = ReadImageHeader(path);
  if (header.size.width <= 0 || header.size.height <= 0 ||
      int64_t{header.size.width} * header.size.height > kMaxImagePixels) {
    throw InputError(path, "image header declares " +
                               std::to_string(header.size.width) + " x " +
                               std::to_string(header.size.height) +
                               " pixels (at most " +
                               std::to_string(kMaxImagePixels) +
                               " pixels are read)");
  }
  cv::Mat image;
  try {
    image = cv::imdecode(cv::Mat(1, static_cast<int>(data.size()), CV_8U,
                                 const_cast<char*>(data.data())),
                         cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError(path, std::string("cannot decode image: ") + e.what());
  }
  if (image.empty()) throw InputError(path, "cannot decode image");
  return image;
}

}  // namespace

const char* SideName(Side side) {
  return side == Side::kFront ? "front" : "back";
}

Side ParseSide(const std::string& name) {
  if (name == "front") return Side::kFront;
  if (name == "back") return Side::kBack;
  throw std::invalid_argument("side must be \"front\" or \"back\", got \"" +
                              name + "\"");
}

ImageHeader ReadImageHeader(const std::string& path) {
  const std::string data = ReadPrefix(path, 33);
  const auto* p = reinterpret_cast<const unsigned char*>(data.data());
  static const unsigned char kPng[8] = {0x89, 'P',  'N',  'G',
                                        '\r', '\n', 0x1A, '\n'};
  if (data.size() >= 8 && std::equal(kPng, kPng + 8, p)) {
    if (data.size() < 33 || data.compare(12, 4, "IHDR") != 0) {
      throw InputError(path, "malformed PNG header");
    }
    ImageHeader h;
    h.is_png = true;
    h.size = cv::Size(static_cast<int>(BigEndian32(p + 16)),
                      static_cast<int>(BigEndian32(p + 20)));
    h.bit_depth = p[24];
    switch (p[25]) {
      case 0:
        h.channels = 1;
        break;  // grey
      case 2:
        h.channels = 3;
        break;  // RGB
      case 3:
        h.channels = 3;
        h.bit_depth = 8;
        break;  // palette -> RGB
      case 4:
        h.channels = 2;
        break;  // grey + alpha
      case 6:
        h.channels = 4;
        break;  // RGBA
      default:
        throw InputError(path, "malformed PNG header (colour type)");
    }
    return h;
  }
  if (data.size() >= 3 && p[0] == 0xFF && p[1] == 0xD8 && p[2] == 0xFF) {
    return JpegHeader(path);
  }
  throw InputError(path, "not a PNG or JPEG image");
}

cv::Mat ReadColorImage(const std::string& path, cv::Size expected_size) {
  cv::Mat image = DecodeFile(path);
  if (image.depth() != CV_8U) {
    throw InputError(path, "colour image must be 8-bit per channel");
  }
  cv::Mat bgr;
  switch (image.channels()) {
    case 1:
      cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
      break;
    case 3:
      bgr = image;
      break;
    case 4:
      cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
      break;
    default:
      throw InputError(path, "colour image has " +
                                 std::to_string(image.channels()) +
                                 " channels (expected 1, 3 or 4)");
  }
  if (!expected_size.empty() && bgr.size() != expected_size) {
    throw InputError(path, "colour image is " + SizeText(bgr.size()) +
                               " but rig.json says " + SizeText(expected_size));
  }
  return bgr;
}

cv::Mat ReadDepthPng(const std::string& path, double depth_scale,
                     cv::Size expected_size) {
  const ImageHeader header = ReadImageHeader(path);
  if (!header.is_png) throw InputError(path, "depth frame must be a PNG");
  cv::Mat raw = DecodeFile(path);
  if (raw.depth() != CV_16U || raw.channels() != 1) {
    throw InputError(path,
                     "depth frame must be a 16-bit single-channel PNG, "
                     "got " +
                         std::to_string(header.bit_depth) + "-bit with " +
                         std::to_string(raw.channels()) + " channel(s)");
  }
  if (!expected_size.empty() && raw.size() != expected_size) {
    throw InputError(path, "depth frame is " + SizeText(raw.size()) +
                               " but its colour frame is " +
                               SizeText(expected_size));
  }
  cv::Mat metres;
  raw.convertTo(metres, CV_32F, depth_scale);
  return metres;
}

void WriteDepthPng(const std::string& path, const cv::Mat& depth_m,
                   double depth_scale) {
  if (!(depth_scale > 0)) {
    throw std::invalid_argument("WriteDepthPng: depth_scale must be positive");
  }
  if (depth_m.channels() != 1 ||
      (depth_m.depth() != CV_32F && depth_m.depth() != CV_64F)) {
    throw std::invalid_argument(
        "WriteDepthPng: depth must be a single-channel CV_32F or CV_64F image");
  }
  cv::Mat d;
  depth_m.convertTo(d, CV_64F);
  cv::Mat units(d.size(), CV_16U);
  for (int r = 0; r < d.rows; ++r) {
    const double* in = d.ptr<double>(r);
    uint16_t* out = units.ptr<uint16_t>(r);
    for (int c = 0; c < d.cols; ++c) {
      const double u = std::isfinite(in[c]) && in[c] > 0
                           ? std::round(in[c] / depth_scale)
                           : 0.0;
      out[c] = u > 65535.0 ? 0 : static_cast<uint16_t>(u);
    }
  }
  if (Lower(fs::path(path).extension().string()) != ".png") {
    throw InputError(path, "depth frame file name must end in .png");
  }
  WriteEncoded(path, units);
}

void WriteColorImage(const std::string& path, const cv::Mat& bgr) {
  if (bgr.depth() != CV_8U || (bgr.channels() != 3 && bgr.channels() != 1)) {
    throw std::invalid_argument(
        "WriteColorImage: image must be CV_8UC3 (BGR) or CV_8UC1");
  }
  WriteEncoded(path, bgr);
}

LabelMeFile ReadAnnotationForImage(const std::string& path, int width,
                                   int height) {
  LabelMeFile file = ReadLabelMe(path);
  if (file.image_width != width || file.image_height != height) {
    throw InputError(path, "annotation is for a " +
                               SizeText({file.image_width, file.image_height}) +
                               " image but the colour frames are " +
                               SizeText({width, height}));
  }
  return file;
}

std::vector<Frame> ListFrames(const std::string& dir_in, const Rig& rig,
                              const RowLoadOptions& options) {
  options.Check();
  const fs::path dir = fs::absolute(dir_in).lexically_normal();
  const fs::path color_dir = dir / "color";
  const fs::path depth_dir = dir / "depth";
  const fs::path annotation_dir =
      options.annotation_dir.empty()
          ? dir / "annotations"
          : fs::absolute(options.annotation_dir).lexically_normal();
  if (!options.annotation_dir.empty() && !fs::is_directory(annotation_dir)) {
    throw InputError(annotation_dir.string(), "annotation folder does not exist");
  }
  if (!fs::is_directory(dir)) {
    throw InputError(dir.string(), "folder does not exist");
  }
  if (!fs::is_directory(color_dir)) {
    throw InputError(color_dir.string(), "folder does not exist");
  }
  const auto colors = ListFiles(color_dir, {".png", ".jpg", ".jpeg"},
                                "colour frame (PNG or JPEG)");
  if (colors.empty()) {
    throw InputError(color_dir.string(), "no colour frames");
  }
  std::map<std::string, std::string> depths;
  if (fs::is_directory(depth_dir)) {
    depths = ListFiles(depth_dir, {".png"}, "depth frame (16-bit PNG)");
  }
  std::map<std::string, std::string> annotations;
  if (fs::is_directory(annotation_dir)) {
    annotations = ListFiles(annotation_dir, {".json"}, "LabelMe annotation");
  }
  for (const auto& [stem, path] : depths) {
    if (!colors.count(stem)) {
      throw InputError(path,
                       "depth frame has no colour frame of the same "
                       "stem in " +
                           color_dir.string());
    }
  }
  for (const auto& [stem, path] : annotations) {
    if (!colors.count(stem)) {
      throw InputError(path,
                       "annotation has no colour frame of the same "
                       "stem in " +
                           color_dir.string());
    }
  }
  const cv::Size rig_size(rig.color.width, rig.color.height);
  std::vector<Frame> frames;
  for (const auto& [stem, path] : colors) {
    Frame frame;
    frame.stem = stem;
    frame.color_path = path;
    const ImageHeader ch = ReadImageHeader(path);
    if (ch.bit_depth != 8) {
      throw InputError(path, "colour frame must be 8-bit per channel, got " +
                                 std::to_string(ch.bit_depth) + "-bit");
    }
    if (ch.size != rig_size) {
      throw InputError(path, "colour frame is " + SizeText(ch.size) +
                                 " but rig.json says " + SizeText(rig_size));
    }
    const auto d = depths.find(stem);
    if (d != depths.end()) {
      frame.depth_path = d->second;
      const ImageHeader dh = ReadImageHeader(frame.depth_path);
      if (!dh.is_png || dh.bit_depth != 16 || dh.channels != 1) {
        throw InputError(frame.depth_path,
                         "depth frame must be a 16-bit single-channel PNG, "
                         "got " +
                             std::to_string(dh.bit_depth) + "-bit with " +
                             std::to_string(dh.channels) + " channel(s)");
      }
      if (dh.size != ch.size) {
        throw InputError(frame.depth_path, "depth frame is " +
                                               SizeText(dh.size) +
                                               " but its colour frame " + path +
                                               " is " + SizeText(ch.size));
      }
    } else if (!options.allow_missing_depth) {
      throw InputError(path, "colour frame has no depth frame (expected " +
                                 (depth_dir / (stem + ".png")).string() +
                                 "; use --allow_missing_depth 1 to use it "
                                 "for SfM only)");
    }
    const auto a = annotations.find(stem);
    if (a != annotations.end()) {
      frame.annotation_path = a->second;
      ReadAnnotationForImage(frame.annotation_path, rig_size.width,
                             rig_size.height);
    }
    frames.push_back(std::move(frame));
  }
  return frames;
}

RowDataset RowDataset::Load(const std::string& row_dir,
                            const RowLoadOptions& options) {
  options.Check();
  RowDataset row;
  const fs::path root = fs::absolute(row_dir).lexically_normal();
  row.root_ = root.string();
  if (!fs::is_directory(root)) {
    throw InputError(row.root_, "row folder does not exist");
  }
  const fs::path rig_path = root / "rig.json";
  if (!fs::is_regular_file(rig_path)) {
    throw InputError(rig_path.string(),
                     "file does not exist (every row "
                     "needs rig.json)");
  }
  row.rig_ = ReadRig(rig_path.string());
  for (const Side side : {Side::kFront, Side::kBack}) {
    const fs::path side_dir = root / SideName(side);
    if (!fs::is_directory(side_dir)) {
      throw InputError(side_dir.string(),
                       "folder does not exist (a row needs front/ and back/)");
    }
    RowLoadOptions side_options = options;
    side_options.annotation_dir = side == Side::kFront
                                      ? options.front_annotation_dir
                                      : options.back_annotation_dir;
    (side == Side::kFront ? row.front_ : row.back_) =
        ListFrames(side_dir.string(), row.rig_, side_options);
  }
  const fs::path gt_path = root / "ground_truth.json";
  if (fs::exists(gt_path)) {
    GroundTruth gt = ReadGroundTruth(gt_path.string());
    for (const auto& [side_name, cameras] : gt.cameras) {
      const auto& frames = row.frames(ParseSide(side_name));
      std::set<std::string> stems;
      for (const auto& f : frames) stems.insert(f.stem);
      for (const auto& cam : cameras) {
        if (!stems.count(cam.frame)) {
          throw InputError(gt_path.string(),
                           "cameras." + side_name + ": frame \"" + cam.frame +
                               "\" is not a frame of " + side_name + "/color");
        }
      }
    }
    row.ground_truth_ = std::move(gt);
  }
  return row;
}

const std::vector<Frame>& RowDataset::frames(Side side) const {
  return side == Side::kFront ? front_ : back_;
}

std::string RowDataset::SideDir(Side side) const {
  return (fs::path(root_) / SideName(side)).string();
}

cv::Mat RowDataset::ReadColor(const Frame& frame) const {
  return ReadColorImage(frame.color_path,
                        cv::Size(rig_.color.width, rig_.color.height));
}

cv::Mat RowDataset::ReadDepthMetres(const Frame& frame) const {
  if (frame.depth_path.empty()) {
    throw InputError(frame.color_path, "colour frame has no depth frame");
  }
  return ReadDepthPng(frame.depth_path, rig_.depth_scale,
                      cv::Size(rig_.color.width, rig_.color.height));
}

std::optional<LabelMeFile> RowDataset::ReadAnnotation(
    const Frame& frame) const {
  if (frame.annotation_path.empty()) return std::nullopt;
  return ReadAnnotationForImage(frame.annotation_path, rig_.color.width,
                                rig_.color.height);
}

Eigen::Vector3d BackProjectDepthPixel(const CameraIntrinsics& color,
                                      const Eigen::Vector2d& uv, double z) {
  const Eigen::Vector2d x = color.CameraFromImage(uv);
  return Eigen::Vector3d(x.x() * z, x.y() * z, z);
}

bool ProjectWorldPoint(const CameraIntrinsics& camera,
                       const Rigid3d& world_from_camera,
                       const Eigen::Vector3d& x_world, Eigen::Vector2d* uv) {
  const Eigen::Vector3d x_cam = world_from_camera.Inverse() * x_world;
  Eigen::Vector2d p;
  if (!camera.ImageFromCamera(x_cam, &p)) return false;
  if (!(p.x() >= -0.5 && p.x() <= camera.width - 0.5 && p.y() >= -0.5 &&
        p.y() <= camera.height - 0.5)) {
    return false;
  }
  *uv = p;
  return true;
}

}  // namespace treemorph
