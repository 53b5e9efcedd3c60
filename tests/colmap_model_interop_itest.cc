// Interoperability of treemorph's COLMAP model I/O with stock COLMAP 3.8
// (model_converter, model_analyzer), and the `treemorph model_info` and
// `treemorph model_convert` commands.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/model_io.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;
using test::ColmapExecutable;
using test::RunCommand;
using test::ShellQuote;
using test::TempDir;
using test::TreemorphExecutable;

#define SKIP_WITHOUT_COLMAP()                                           \
  if (ColmapExecutable().empty()) {                                     \
    GTEST_SKIP() << "no colmap binary found by CMake "                  \
                    "(COLMAP_EXECUTABLE is empty); install colmap 3.8"; \
  }

std::vector<double> ParamsFor(CameraModelId model) {
  switch (model) {
    case CameraModelId::kSimplePinhole:
      return {520, 320.5, 240.5};
    case CameraModelId::kPinhole:
      return {510, 515, 319.5, 241};
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kSimpleRadialFisheye:
      return {500, 320, 240, 0.01};
    case CameraModelId::kRadial:
    case CameraModelId::kRadialFisheye:
      return {505, 321, 239, 0.01, -0.002};
    case CameraModelId::kFov:
      return {500, 502, 320, 240, 0.85};
    case CameraModelId::kOpenCv:
    case CameraModelId::kOpenCvFisheye:
      return {500, 501, 320, 240, 0.01, -0.003, 0.001, -0.0005};
    default:  // FULL_OPENCV, THIN_PRISM_FISHEYE (12 params)
      return {500,   501,     320,    240,   0.01,    -0.003,
              0.001, -0.0005, 0.0002, 0.001, -0.0001, 0.00005};
  }
}

// A consistent model: cameras of every model, images (two per camera, plus
// one without 2D points) whose 2D points reference 3D points whose tracks
// reference them back; noisy observations; the error field is each point's
// mean reprojection error. One 3D point has an empty track.
Reconstruction ConsistentModel(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.7);
  Reconstruction rec;
  for (int m = 0; m < kNumCameraModels; ++m) {
    rec.cameras.push_back({static_cast<camera_t>(m + 1), m, 640, 480,
                           ParamsFor(static_cast<CameraModelId>(m))});
  }
  for (int i = 0; i < 2 * kNumCameraModels; ++i) {
    ModelImage image;
    image.image_id = static_cast<image_t>(3 * i + 2);
    image.camera_id = static_cast<camera_t>(i % kNumCameraModels + 1);
    image.name =
        (i % 2 ? "back/" : "front/") + std::to_string(1000 + i) + ".png";
    const Eigen::Vector3d axis =
        Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    // COLMAP normalises quaternions on reading: store one that
    // normalisation leaves unchanged, so that values compare bitwise.
    Eigen::Quaterniond q(Eigen::AngleAxisd(0.3 * unit(rng), axis));
    for (int k = 0; k < 10 && !q.coeffs().isApprox(q.normalized().coeffs(), 0);
         ++k) {
      q = q.normalized();
    }
    image.cam_from_world.rotation = q;
    image.cam_from_world.translation =
        Eigen::Vector3d(unit(rng), unit(rng), 5.0 + unit(rng));
    rec.images.push_back(image);
  }
  ModelImage bare;
  bare.image_id = 1;
  bare.camera_id = 2;
  bare.name = "front/no_points.png";
  bare.cam_from_world.translation = Eigen::Vector3d(0, 0, 4);
  rec.images.push_back(bare);
  rec.Reindex();
  for (int j = 0; j < 60; ++j) {
    ModelPoint3D point;
    point.point3D_id = static_cast<point3D_t>(2 * j + 10);
    point.xyz = Eigen::Vector3d(unit(rng), unit(rng), unit(rng));
    point.rgb[0] = static_cast<uint8_t>(j);
    point.rgb[1] = 255;
    point.rgb[2] = static_cast<uint8_t>(3 * j);
    double error_sum = 0.0;
    for (size_t i = 0; i + 1 < rec.images.size(); ++i) {
      if (rng() % 3 == 0) continue;
      ModelImage& image = rec.images[i];
      const ModelCamera* camera = rec.FindCamera(image.camera_id);
      const Eigen::Vector3d x = image.cam_from_world * point.xyz;
      Eigen::Vector2d uv;
      ImageFromNormalized(static_cast<CameraModelId>(camera->model_id),
                          camera->params.data(), x.x() / x.z(), x.y() / x.z(),
                          &uv.x(), &uv.y());
      ModelPoint2D p;
      p.xy = uv + Eigen::Vector2d(noise(rng), noise(rng));
      p.point3D_id = point.point3D_id;
      error_sum += (p.xy - uv).norm();
      point.track.push_back(
          {image.image_id, static_cast<point2D_t>(image.points2D.size())});
      image.points2D.push_back(p);
      if (rng() % 5 == 0) {
        image.points2D.push_back(
            {Eigen::Vector2d(12.5, 30.25), kInvalidPoint3DId});
      }
    }
    point.error = point.track.empty() ? -1.0 : error_sum / point.track.size();
    rec.points3D.push_back(point);
  }
  ModelPoint3D alone;
  alone.point3D_id = 5;
  alone.xyz = Eigen::Vector3d(0.5, -0.5, 2);
  rec.points3D.push_back(alone);
  rec.Reindex();
  return rec;
}

// Values equal by id (COLMAP writes items in its own order). COLMAP
// normalises quaternions on reading, and reads text through long double, so
// values may differ from ours by rounding: `rel` is the relative tolerance
// (0 = bitwise equal).
void ExpectSameValues(const Reconstruction& ours, const Reconstruction& theirs,
                      double rel) {
  auto near = [rel](double a, double b) {
    return rel == 0 ? a == b : std::abs(a - b) <= rel * (1 + std::abs(a));
  };
  ASSERT_EQ(ours.cameras.size(), theirs.cameras.size());
  for (const ModelCamera& a : ours.cameras) {
    const ModelCamera* b = theirs.FindCamera(a.camera_id);
    ASSERT_NE(b, nullptr) << "camera " << a.camera_id;
    EXPECT_EQ(a.model_id, b->model_id);
    EXPECT_EQ(a.width, b->width);
    EXPECT_EQ(a.height, b->height);
    ASSERT_EQ(a.params.size(), b->params.size());
    for (size_t k = 0; k < a.params.size(); ++k) {
      EXPECT_TRUE(near(a.params[k], b->params[k]))
          << "camera " << a.camera_id << " param " << k << ": " << a.params[k]
          << " vs " << b->params[k];
    }
  }
  ASSERT_EQ(ours.images.size(), theirs.images.size());
  for (const ModelImage& a : ours.images) {
    const ModelImage* b = theirs.FindImage(a.image_id);
    ASSERT_NE(b, nullptr) << "image " << a.image_id;
    EXPECT_EQ(a.name, b->name);
    EXPECT_EQ(a.camera_id, b->camera_id);
    const Eigen::Vector4d qa = a.cam_from_world.rotation.normalized().coeffs();
    const Eigen::Vector4d qb = b->cam_from_world.rotation.coeffs();
    for (int k = 0; k < 4; ++k) {
      EXPECT_TRUE(near(qa[k], qb[k])) << "image " << a.image_id;
    }
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(near(a.cam_from_world.translation[k],
                       b->cam_from_world.translation[k]));
    }
    ASSERT_EQ(a.points2D.size(), b->points2D.size());
    for (size_t k = 0; k < a.points2D.size(); ++k) {
      EXPECT_TRUE(near(a.points2D[k].xy.x(), b->points2D[k].xy.x()));
      EXPECT_TRUE(near(a.points2D[k].xy.y(), b->points2D[k].xy.y()));
      EXPECT_EQ(a.points2D[k].point3D_id, b->points2D[k].point3D_id);
    }
  }
  ASSERT_EQ(ours.points3D.size(), theirs.points3D.size());
  for (const ModelPoint3D& a : ours.points3D) {
    const ModelPoint3D* b = theirs.FindPoint3D(a.point3D_id);
    ASSERT_NE(b, nullptr) << "point " << a.point3D_id;
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(near(a.xyz[k], b->xyz[k]));
      EXPECT_EQ(a.rgb[k], b->rgb[k]);
    }
    EXPECT_TRUE(near(a.error, b->error));
    ASSERT_EQ(a.track.size(), b->track.size()) << "point " << a.point3D_id;
    for (size_t k = 0; k < a.track.size(); ++k) {
      EXPECT_EQ(a.track[k].image_id, b->track[k].image_id);
      EXPECT_EQ(a.track[k].point2D_idx, b->track[k].point2D_idx);
    }
  }
}

std::string Colmap(const std::string& args) {
  return ShellQuote(ColmapExecutable()) + " " + args;
}

void ColmapConvert(const std::string& in, const std::string& out,
                   const std::string& type) {
  fs::create_directories(out);
  const auto r = RunCommand(Colmap("model_converter --input_path " +
                                   ShellQuote(in) + " --output_path " +
                                   ShellQuote(out) + " --output_type " + type));
  ASSERT_EQ(r.exit_code, 0) << r.output;
}

// The value after "Name: " on the line that starts with it (after any glog
// prefix); NaN when absent.
double Field(const std::string& output, const std::string& name) {
  std::istringstream lines(output);
  std::string line;
  while (std::getline(lines, line)) {
    const size_t glog = line.find("] ");
    for (size_t start :
         {size_t{0}, glog == std::string::npos ? glog : glog + 2}) {
      if (start == std::string::npos) continue;
      if (line.compare(start, name.size() + 2, name + ": ") == 0) {
        return std::stod(line.substr(start + name.size() + 2));
      }
    }
  }
  ADD_FAILURE() << "no '" << name << ":' in\n" << output;
  return std::nan("");
}

// Stats as printed with 6 decimals by both tools.
void ExpectPrintedStats(const std::string& output, const ModelStats& s) {
  EXPECT_EQ(Field(output, "Cameras"), s.num_cameras);
  EXPECT_EQ(Field(output, "Images"), s.num_images);
  EXPECT_EQ(Field(output, "Registered images"), s.num_registered_images);
  EXPECT_EQ(Field(output, "Points"), s.num_points3D);
  EXPECT_EQ(Field(output, "Observations"), s.num_observations);
  EXPECT_NEAR(Field(output, "Mean track length"), s.mean_track_length, 5.1e-7);
  EXPECT_NEAR(Field(output, "Mean observations per image"),
              s.mean_observations_per_image, 5.1e-7);
  EXPECT_NEAR(Field(output, "Mean reprojection error"),
              s.mean_reprojection_error_px, 5.1e-7);
}

TEST(ColmapModelInterop, ColmapConvertsOurBinaryModelExactly) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir;
  const Reconstruction rec = ConsistentModel(1);
  WriteBinaryModel(dir / "ours", rec);
  ColmapConvert(dir / "ours", dir / "txt", "TXT");
  ColmapConvert(dir / "ours", dir / "bin", "BIN");
  // bin -> colmap -> txt (17 digits) -> our reader: exact but for COLMAP's
  // quaternion normalisation.
  const Reconstruction txt = ReadTextModel(dir / "txt");
  const Reconstruction bin = ReadBinaryModel(dir / "bin");
  EXPECT_EQ(txt.images.size(), 2u * kNumCameraModels + 1);
  ExpectSameValues(rec, txt, 0.0);
  ExpectSameValues(rec, bin, 0.0);
}

// A text file as a header (the comment lines) and a sorted list of records
// (one line, or two for images.txt), trailing spaces removed.
struct TextFile {
  std::vector<std::string> header;
  std::vector<std::string> records;
};
TextFile SplitTextFile(const std::string& path, int lines_per_record) {
  std::istringstream in(ReadFileToString(path));
  TextFile file;
  std::string line, record;
  int n = 0;
  while (std::getline(in, line)) {
    while (!line.empty() && line.back() == ' ') line.pop_back();
    if (n == 0 && !line.empty() && line[0] == '#') {
      file.header.push_back(line);
      continue;
    }
    record += line + "\n";
    if (++n == lines_per_record) {
      file.records.push_back(record);
      record.clear();
      n = 0;
    }
  }
  std::sort(file.records.begin(), file.records.end());
  return file;
}

TEST(ColmapModelInterop, OurTextEqualsColmapTextUpToOrder) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir;
  const Reconstruction rec = ConsistentModel(5);
  WriteTextModel(dir / "ours", rec);
  WriteBinaryModel(dir / "bin", rec);
  ColmapConvert(dir / "bin", dir / "colmap", "TXT");
  for (const auto& [name, lines] : std::vector<std::pair<std::string, int>>{
           {"cameras.txt", 1}, {"images.txt", 2}, {"points3D.txt", 1}}) {
    SCOPED_TRACE(name);
    const TextFile ours = SplitTextFile(dir / ("ours/" + name), lines);
    const TextFile theirs = SplitTextFile(dir / ("colmap/" + name), lines);
    EXPECT_EQ(ours.header, theirs.header);
    EXPECT_EQ(ours.records, theirs.records);
    EXPECT_GT(ours.records.size(), 10u);
  }
}

TEST(ColmapModelInterop, ColmapReadsOurTextModel) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir;
  const Reconstruction rec = ConsistentModel(2);
  WriteTextModel(dir / "ours", rec);
  ColmapConvert(dir / "ours", dir / "bin", "BIN");
  ColmapConvert(dir / "ours", dir / "txt", "TXT");
  ExpectSameValues(rec, ReadBinaryModel(dir / "bin"), 1e-16);
  ExpectSameValues(rec, ReadTextModel(dir / "txt"), 1e-16);
}

TEST(ColmapModelInterop, ModelAnalyzerAgreesWithOurStats) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir;
  const Reconstruction rec = ConsistentModel(3);
  const ModelStats stats = ComputeModelStats(rec);
  ASSERT_GT(stats.num_observations, 200u);
  EXPECT_NEAR(stats.recomputed_mean_reprojection_error_px,
              stats.mean_reprojection_error_px, 1e-9);
  WriteBinaryModel(dir / "bin", rec);
  WriteTextModel(dir / "txt", rec);
  for (const char* model : {"bin", "txt"}) {
    SCOPED_TRACE(model);
    const auto r =
        RunCommand(Colmap("model_analyzer --path " + ShellQuote(dir / model)));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    ExpectPrintedStats(r.output, stats);
    // And treemorph model_info prints the same numbers.
    const auto ours =
        RunCommand(ShellQuote(TreemorphExecutable()) +
                   " model_info --input_path " + ShellQuote(dir / model));
    ASSERT_EQ(ours.exit_code, 0) << ours.output;
    ExpectPrintedStats(ours.output, stats);
    EXPECT_NEAR(Field(ours.output, "Recomputed mean reprojection error"),
                stats.mean_reprojection_error_px, 5.1e-7);
  }
}

TEST(ColmapModelInterop, EmptyModel) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir;
  const Reconstruction empty;
  WriteBinaryModel(dir / "bin", empty);
  WriteTextModel(dir / "txt", empty);
  for (const char* model : {"bin", "txt"}) {
    SCOPED_TRACE(model);
    const auto r =
        RunCommand(Colmap("model_analyzer --path " + ShellQuote(dir / model)));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    ExpectPrintedStats(r.output, ComputeModelStats(empty));
    EXPECT_EQ(Field(r.output, "Points"), 0);
    ColmapConvert(dir / model, dir / (std::string(model) + "_out"), "TXT");
    const Reconstruction back =
        ReadTextModel(dir / (std::string(model) + "_out"));
    EXPECT_TRUE(back.cameras.empty() && back.images.empty() &&
                back.points3D.empty());
  }
}

TEST(ModelCommands, ModelInfoPrintsKnownNumbers) {
  TempDir dir;
  Reconstruction rec;
  rec.cameras.push_back({1, 1, 100, 100, {100, 100, 50, 50}});
  ModelImage a, b;
  a.image_id = 1, a.camera_id = 1, a.name = "a.png";
  // (0.1, 0.2, 1) projects to (60, 70); observed 5 px away in a, exact in b.
  a.points2D = {{Eigen::Vector2d(63, 74), 1},
                {Eigen::Vector2d(1, 1), kInvalidPoint3DId}};
  b.image_id = 2, b.camera_id = 1, b.name = "b.png";
  b.points2D = {{Eigen::Vector2d(60, 70), 1}};
  rec.images = {a, b};
  ModelPoint3D p;
  p.point3D_id = 1, p.xyz = {0.1, 0.2, 1}, p.error = 2.5;
  p.track = {{1, 0}, {2, 0}};
  ModelPoint3D q;  // empty track, no error
  q.point3D_id = 2;
  rec.points3D = {p, q};
  rec.Reindex();
  WriteTextModel(dir / "m", rec);
  const auto r =
      RunCommand(ShellQuote(TreemorphExecutable()) +
                 " model_info --input_path " + ShellQuote(dir / "m"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("(TXT)"), std::string::npos) << r.output;
  EXPECT_EQ(Field(r.output, "Cameras"), 1);
  EXPECT_EQ(Field(r.output, "Registered images"), 2);
  EXPECT_EQ(Field(r.output, "Points"), 2);
  EXPECT_EQ(Field(r.output, "Observations"), 2);
  EXPECT_EQ(Field(r.output, "Mean track length"), 1.0);
  EXPECT_EQ(Field(r.output, "Mean observations per image"), 1.0);
  EXPECT_EQ(Field(r.output, "Mean reprojection error"), 2.5);
  EXPECT_EQ(Field(r.output, "Recomputed mean reprojection error"), 2.5);
}

TEST(ModelCommands, ModelConvertRoundTripsAndFailsCleanly) {
  TempDir dir;
  const Reconstruction rec = ConsistentModel(4);
  WriteBinaryModel(dir / "bin", rec);
  const std::string exe = ShellQuote(TreemorphExecutable());
  auto convert = [&](const std::string& in, const std::string& out,
                     const std::string& type) {
    return RunCommand(exe + " model_convert --input_path " + ShellQuote(in) +
                      " --output_path " + ShellQuote(out) + " --output_type " +
                      type);
  };
  auto r = convert(dir / "bin", dir / "txt", "TXT");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = convert(dir / "txt", dir / "bin2", "BIN");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    EXPECT_EQ(ReadFileToString(dir / (std::string("bin/") + name)),
              ReadFileToString(dir / (std::string("bin2/") + name)))
        << name;
  }
  r = convert(dir / "bin", dir / "x", "PLY");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--output_type"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "x"));

  // A corrupt model: truncated images.bin.
  fs::copy(dir / "bin", dir / "bad");
  const std::string images = ReadFileToString(dir / "bad/images.bin");
  {
    std::ofstream out(dir / "bad/images.bin", std::ios::binary);
    out << images.substr(0, images.size() / 2);
  }
  for (const std::string& command :
       {exe + " model_info --input_path " + ShellQuote(dir / "bad"),
        exe + " model_convert --input_path " + ShellQuote(dir / "bad") +
            " --output_path " + ShellQuote(dir / "txt") +
            " --output_type TXT"}) {
    SCOPED_TRACE(command);
    r = RunCommand(command);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_EQ(r.output.rfind("error: " + (dir / "bad/images.bin") + ": ", 0),
              0u)
        << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1)
        << r.output;
  }
  // The failed conversion left the earlier output as it was.
  EXPECT_NO_THROW(ReadTextModel(dir / "txt"));

  // A text model with a double space.
  fs::copy(dir / "txt", dir / "badtxt");
  std::string cameras = ReadFileToString(dir / "badtxt/cameras.txt");
  cameras.replace(cameras.find(" 640 "), 5, " 640  ");
  {
    std::ofstream out(dir / "badtxt/cameras.txt", std::ios::binary);
    out << cameras;
  }
  r = RunCommand(exe + " model_info --input_path " +
                 ShellQuote(dir / "badtxt"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("error: " + (dir / "badtxt/cameras.txt") + ": line "),
            std::string::npos)
      << r.output;

  // A missing model folder.
  r = RunCommand(exe + " model_info --input_path " + ShellQuote(dir / "none"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find(dir / "none"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace treemorph
