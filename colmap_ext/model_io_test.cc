#include "colmap_ext/model_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;
using test::ExpectInputError;
using test::TempDir;

// Bitwise equality, so that -0.0 vs 0.0 or a changed last bit is caught.
bool SameBits(double a, double b) { return std::memcmp(&a, &b, 8) == 0; }

void ExpectSameModel(const Reconstruction& a, const Reconstruction& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    const ModelCamera &ca = a.cameras[i], &cb = b.cameras[i];
    EXPECT_EQ(ca.camera_id, cb.camera_id);
    EXPECT_EQ(ca.model_id, cb.model_id);
    EXPECT_EQ(ca.width, cb.width);
    EXPECT_EQ(ca.height, cb.height);
    ASSERT_EQ(ca.params.size(), cb.params.size());
    for (size_t k = 0; k < ca.params.size(); ++k) {
      EXPECT_TRUE(SameBits(ca.params[k], cb.params[k]))
          << "camera " << ca.camera_id << " param " << k;
    }
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (size_t i = 0; i < a.images.size(); ++i) {
    const ModelImage &ia = a.images[i], &ib = b.images[i];
    EXPECT_EQ(ia.image_id, ib.image_id);
    EXPECT_EQ(ia.camera_id, ib.camera_id);
    EXPECT_EQ(ia.name, ib.name);
    EXPECT_TRUE(SameBits(ia.cam_from_world.rotation.w(),
                         ib.cam_from_world.rotation.w()));
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(SameBits(ia.cam_from_world.rotation.vec()[k],
                           ib.cam_from_world.rotation.vec()[k]));
      EXPECT_TRUE(SameBits(ia.cam_from_world.translation[k],
                           ib.cam_from_world.translation[k]));
    }
    ASSERT_EQ(ia.points2D.size(), ib.points2D.size());
    for (size_t k = 0; k < ia.points2D.size(); ++k) {
      EXPECT_TRUE(SameBits(ia.points2D[k].xy.x(), ib.points2D[k].xy.x()));
      EXPECT_TRUE(SameBits(ia.points2D[k].xy.y(), ib.points2D[k].xy.y()));
      EXPECT_EQ(ia.points2D[k].point3D_id, ib.points2D[k].point3D_id);
    }
  }
  ASSERT_EQ(a.points3D.size(), b.points3D.size());
  for (size_t i = 0; i < a.points3D.size(); ++i) {
    const ModelPoint3D &pa = a.points3D[i], &pb = b.points3D[i];
    EXPECT_EQ(pa.point3D_id, pb.point3D_id);
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(SameBits(pa.xyz[k], pb.xyz[k]));
      EXPECT_EQ(pa.rgb[k], pb.rgb[k]);
    }
    EXPECT_TRUE(SameBits(pa.error, pb.error));
    ASSERT_EQ(pa.track.size(), pb.track.size());
    for (size_t k = 0; k < pa.track.size(); ++k) {
      EXPECT_EQ(pa.track[k].image_id, pb.track[k].image_id);
      EXPECT_EQ(pa.track[k].point2D_idx, pb.track[k].point2D_idx);
    }
  }
}

// Typical parameters of each model, in COLMAP's order.
std::vector<double> ParamsFor(int model_id, std::mt19937* rng) {
  std::uniform_real_distribution<double> small(-0.02, 0.02);
  std::uniform_real_distribution<double> focal(400.0, 600.0);
  const double f = focal(*rng), f2 = focal(*rng), cx = 320.5, cy = 240.25;
  switch (static_cast<CameraModelId>(model_id)) {
    case CameraModelId::kSimplePinhole:
      return {f, cx, cy};
    case CameraModelId::kPinhole:
      return {f, f2, cx, cy};
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kSimpleRadialFisheye:
      return {f, cx, cy, small(*rng)};
    case CameraModelId::kRadial:
    case CameraModelId::kRadialFisheye:
      return {f, cx, cy, small(*rng), small(*rng)};
    case CameraModelId::kFov:
      return {f, f2, cx, cy, 0.9 + small(*rng)};
    default: {
      std::vector<double> p = {f, f2, cx, cy};
      const int n = FindCameraModel(model_id)->num_params;
      while (static_cast<int>(p.size()) < n) p.push_back(small(*rng));
      return p;
    }
  }
}

// A model with one camera of every model (ids not in order), images in a
// shuffled id order, random poses and points, and consistent tracks (the
// observations are exact projections plus noise). Image `empty.jpg` has no
// 2D points; the last 3D point has an empty track.
Reconstruction RandomModel(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.5);
  Reconstruction rec;
  for (int m = 0; m < kNumCameraModels; ++m) {
    ModelCamera camera;
    camera.camera_id = static_cast<camera_t>(100 - 7 * m);
    camera.model_id = m;
    camera.width = 640 + m;
    camera.height = 480;
    camera.params = ParamsFor(m, &rng);
    rec.cameras.push_back(camera);
  }
  for (int i = 0; i < 2 * kNumCameraModels; ++i) {
    ModelImage image;
    image.image_id = static_cast<image_t>((i * 7) % 23 + 1);
    image.camera_id = rec.cameras[i % kNumCameraModels].camera_id;
    image.name = "side/frame_" + std::to_string(image.image_id) + ".png";
    const Eigen::Vector3d axis =
        Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    image.cam_from_world.rotation =
        Eigen::Quaterniond(Eigen::AngleAxisd(0.2 * unit(rng), axis));
    image.cam_from_world.translation =
        Eigen::Vector3d(unit(rng), unit(rng), 6.0 + unit(rng));
    rec.images.push_back(image);
  }
  ModelImage empty;
  empty.image_id = 500;
  empty.camera_id = rec.cameras[3].camera_id;
  empty.name = "empty.jpg";
  empty.cam_from_world.translation = Eigen::Vector3d(0, 0, 3);
  rec.images.push_back(empty);
  rec.Reindex();

  for (int j = 0; j < 80; ++j) {
    ModelPoint3D point;
    point.point3D_id = 1000 + 3 * static_cast<point3D_t>(j);
    point.xyz = Eigen::Vector3d(unit(rng), unit(rng), unit(rng));
    for (uint8_t& c : point.rgb) c = static_cast<uint8_t>(rng() % 256);
    double error_sum = 0.0;
    for (size_t i = 0; i + 1 < rec.images.size(); ++i) {
      if (rng() % 2 == 0) continue;
      ModelImage& image = rec.images[i];
      CameraIntrinsics intrinsics;
      const ModelCamera* camera = rec.FindCamera(image.camera_id);
      intrinsics.model = static_cast<CameraModelId>(camera->model_id);
      intrinsics.params = camera->params;
      Eigen::Vector2d uv;
      EXPECT_TRUE(
          intrinsics.ImageFromCamera(image.cam_from_world * point.xyz, &uv));
      ModelPoint2D p2;
      p2.xy = uv + Eigen::Vector2d(noise(rng), noise(rng));
      error_sum += (p2.xy - uv).norm();
      p2.point3D_id = point.point3D_id;
      point.track.push_back(
          {image.image_id, static_cast<point2D_t>(image.points2D.size())});
      image.points2D.push_back(p2);
      if (rng() % 4 == 0) {  // an unmatched keypoint
        ModelPoint2D lone;
        lone.xy = Eigen::Vector2d(10.0 * (1 + unit(rng)), 7.25);
        image.points2D.push_back(lone);
      }
    }
    point.error = point.track.empty() ? -1.0 : error_sum / point.track.size();
    rec.points3D.push_back(point);
  }
  ModelPoint3D lonely;
  lonely.point3D_id = 7;
  lonely.xyz = Eigen::Vector3d(-0.0, 1e-300, 1.0 / 3.0);
  rec.points3D.push_back(lonely);
  rec.Reindex();
  return rec;
}

std::string Bytes(const std::string& path) { return ReadFileToString(path); }

void WriteText(const std::string& path, const std::string& contents) {
  std::ofstream out(path, std::ios::binary);
  out << contents;
}

TEST(ModelIo, BinaryRoundTripIsByteIdentical) {
  TempDir dir;
  Reconstruction rec = RandomModel(1);
  // A quaternion that is not unit length must survive unchanged.
  rec.images[0].cam_from_world.rotation.coeffs() *= 1.000001;
  WriteBinaryModel(dir / "a", rec);
  const Reconstruction read = ReadBinaryModel(dir / "a");
  ExpectSameModel(rec, read);
  WriteBinaryModel(dir / "b", read);
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string a = Bytes(dir / "a/" + name);
    EXPECT_GT(a.size(), 8u);
    EXPECT_EQ(a, Bytes(dir / "b/" + name)) << name;
  }
  // Known sizes: 11 cameras of 24 bytes + params.
  size_t num_params = 0;
  for (const ModelCamera& c : rec.cameras) num_params += c.params.size();
  EXPECT_EQ(Bytes(dir / "a/cameras.bin").size(), 8 + 11 * 24 + 8 * num_params);
}

TEST(ModelIo, TextRoundTripIsValueIdentical) {
  TempDir dir;
  const Reconstruction rec = RandomModel(2);
  WriteTextModel(dir / "a", rec);
  const Reconstruction read = ReadTextModel(dir / "a");
  ExpectSameModel(rec, read);
  WriteTextModel(dir / "b", read);
  for (const char* name : {"cameras.txt", "images.txt", "points3D.txt"}) {
    EXPECT_EQ(Bytes(dir / "a/" + name), Bytes(dir / "b/" + name)) << name;
  }
}

TEST(ModelIo, TextAndBinaryHoldTheSameValues) {
  TempDir dir;
  const Reconstruction rec = RandomModel(3);
  WriteBinaryModel(dir / "m", rec);
  WriteTextModel(dir / "m", rec);
  ExpectSameModel(ReadBinaryModel(dir / "m"), ReadTextModel(dir / "m"));
  // Text written from the binary read equals text written from memory.
  WriteTextModel(dir / "t", ReadBinaryModel(dir / "m"));
  EXPECT_EQ(Bytes(dir / "m/images.txt"), Bytes(dir / "t/images.txt"));
  EXPECT_EQ(Bytes(dir / "m/points3D.txt"), Bytes(dir / "t/points3D.txt"));
}

TEST(ModelIo, TextLayoutMatchesColmap) {
  Reconstruction rec;
  rec.cameras.push_back({3, 1, 640, 480, {500.0, 510.5, 320.5, 0.1}});
  ModelImage image;
  image.image_id = 9;
  image.camera_id = 3;
  image.name = "a/b.jpg";
  image.cam_from_world.translation = Eigen::Vector3d(1, -2, 0.5);
  image.points2D.push_back({Eigen::Vector2d(1.5, 2.5), 4});
  image.points2D.push_back({Eigen::Vector2d(0.1, 3), kInvalidPoint3DId});
  rec.images.push_back(image);
  ModelImage bare;
  bare.image_id = 10;
  bare.camera_id = 3;
  bare.name = "c.jpg";
  rec.images.push_back(bare);
  ModelPoint3D point;
  point.point3D_id = 4;
  point.xyz = Eigen::Vector3d(0.25, 1, -3);
  point.rgb[0] = 255;
  point.error = 0.5;
  point.track.push_back({9, 0});
  rec.points3D.push_back(point);
  rec.Reindex();
  EXPECT_EQ(SerializeCamerasText(rec),
            "# Camera list with one line of data per camera:\n"
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
            "# Number of cameras: 1\n"
            "3 PINHOLE 640 480 500 510.5 320.5 0.10000000000000001\n");
  EXPECT_EQ(SerializeImagesText(rec),
            "# Image list with two lines of data per image:\n"
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
            "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
            "# Number of images: 2, mean observations per image: 0.5\n"
            "9 1 0 0 0 1 -2 0.5 3 a/b.jpg\n"
            "1.5 2.5 4 0.10000000000000001 3 -1\n"
            "10 1 0 0 0 0 0 0 3 c.jpg\n"
            "\n");
  EXPECT_EQ(SerializePoints3DText(rec),
            "# 3D point list with one line of data per point:\n"
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, "
            "POINT2D_IDX)\n"
            "# Number of points: 1, mean track length: 1\n"
            "4 0.25 1 -3 255 0 0 0.5 9 0\n");
}

TEST(ModelIo, ReadsOtherwiseFormattedTextByValue) {
  TempDir dir;
  fs::create_directories(dir / "m");
  WriteText(
      dir / "m/cameras.txt",
      "# hand written\n\n1 SIMPLE_RADIAL 100 80 1.0e2 5E1 40.000 -0.01\r\n");
  WriteText(dir / "m/images.txt",
            "1 1.0 0 0 0 0.0 0 1e0 1 x.png\n"
            "3.0 4.0 2 5 6 -1\n");  // no trailing blank line
  // COLMAP writes a trailing space after an empty track; lines are trimmed.
  WriteText(dir / "m/points3D.txt",
            "2 1 2 3 1 2 3 -1 1 0\n 3 0 0 1 9 9 9 -1 \n");
  const Reconstruction rec = ReadModel(dir / "m");
  ASSERT_EQ(rec.cameras.size(), 1u);
  EXPECT_EQ(rec.cameras[0].model_id, 2);
  EXPECT_EQ(rec.cameras[0].params, std::vector<double>({100, 50, 40, -0.01}));
  ASSERT_EQ(rec.images.size(), 1u);
  EXPECT_EQ(rec.images[0].cam_from_world.translation.z(), 1.0);
  ASSERT_EQ(rec.images[0].points2D.size(), 2u);
  EXPECT_EQ(rec.images[0].points2D[1].xy, Eigen::Vector2d(5, 6));
  EXPECT_EQ(rec.images[0].points2D[1].point3D_id, kInvalidPoint3DId);
  EXPECT_EQ(rec.points3D[0].error, -1.0);
  ASSERT_EQ(rec.points3D.size(), 2u);
  EXPECT_TRUE(rec.points3D[1].track.empty());
  EXPECT_EQ(rec.points3D[1].rgb[2], 9);
  WriteTextModel(dir / "n", rec);
  ExpectSameModel(rec, ReadTextModel(dir / "n"));
}

TEST(ModelIo, EmptyModelRoundTrips) {
  TempDir dir;
  const Reconstruction empty;
  WriteBinaryModel(dir / "b", empty);
  WriteTextModel(dir / "t", empty);
  EXPECT_EQ(Bytes(dir / "b/images.bin"), std::string(8, '\0'));
  const Reconstruction b = ReadModel(dir / "b"), t = ReadModel(dir / "t");
  EXPECT_TRUE(b.cameras.empty() && b.images.empty() && b.points3D.empty());
  EXPECT_TRUE(t.cameras.empty() && t.images.empty() && t.points3D.empty());
  const ModelStats stats = ComputeModelStats(t);
  EXPECT_EQ(stats.num_observations, 0u);
  EXPECT_EQ(stats.mean_track_length, 0.0);
  EXPECT_EQ(stats.mean_reprojection_error_px, 0.0);
  // Zero-byte text files are an empty model too (COLMAP reads them).
  fs::create_directories(dir / "z");
  for (const char* n : {"cameras.txt", "images.txt", "points3D.txt"}) {
    WriteText(dir / "z/" + n, "");
  }
  EXPECT_TRUE(ReadModel(dir / "z").images.empty());
}

TEST(ModelIo, ReadModelPrefersTheCompleteBinarySet) {
  TempDir dir;
  Reconstruction rec = RandomModel(4);
  WriteTextModel(dir / "m", rec);
  rec.cameras.resize(2);
  WriteBinaryModel(dir / "m", rec);
  EXPECT_EQ(DetectModelFormat(dir / "m"), ModelFormat::kBinary);
  EXPECT_EQ(ReadModel(dir / "m").cameras.size(), 2u);
  fs::remove(dir / "m/points3D.bin");
  EXPECT_EQ(DetectModelFormat(dir / "m"), ModelFormat::kText);
  EXPECT_EQ(ReadModel(dir / "m").cameras.size(), 11u);
}

TEST(ModelIo, RejectsMissingFoldersAndFiles) {
  TempDir dir;
  ExpectInputError([&] { ReadModel(dir / "nope"); },
                   {dir / "nope", "does not exist"});
  fs::create_directories(dir / "empty");
  ExpectInputError([&] { ReadModel(dir / "empty"); },
                   {dir / "empty", "no COLMAP model"});
  WriteText(dir / "file", "x");
  ExpectInputError([&] { ReadModel(dir / "file"); },
                   {dir / "file", "not a folder"});
  WriteTextModel(dir / "m", RandomModel(5));
  fs::remove(dir / "m/images.txt");
  ExpectInputError([&] { ReadModel(dir / "m"); },
                   {dir / "m/images.txt", "does not exist"});
  WriteBinaryModel(dir / "b", RandomModel(5));
  fs::remove(dir / "b/images.bin");
  ExpectInputError([&] { ReadBinaryModel(dir / "b"); },
                   {dir / "b/images.bin", "does not exist"});
}

// A valid small text model, one line per entry of the vectors below.
const std::vector<std::string> kCamerasTxt = {
    "# Camera list", "1 PINHOLE 100 100 100 100 50 50",
    "2 SIMPLE_RADIAL 200 100 120 100 50 0.01"};
const std::vector<std::string> kImagesTxt = {
    "# Image list", "1 1 0 0 0 0 0 0 1 a.jpg", "63 74 1 50 50 2 10 10 -1",
    "2 1 0 0 0 0 0 1 2 b.jpg", "55 60 1"};
const std::vector<std::string> kPointsTxt = {"1 0.1 0.2 1 255 0 0 3 1 0 2 0",
                                             "2 0 0 1 0 255 0 0.5 1 1"};

std::string JoinLines(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

void WriteSmallTextModel(const std::string& folder) {
  fs::create_directories(folder);
  WriteText(folder + "/cameras.txt", JoinLines(kCamerasTxt));
  WriteText(folder + "/images.txt", JoinLines(kImagesTxt));
  WriteText(folder + "/points3D.txt", JoinLines(kPointsTxt));
}

TEST(ModelIo, SmallTextModelIsValid) {
  TempDir dir;
  WriteSmallTextModel(dir / "m");
  const Reconstruction rec = ReadModel(dir / "m");
  EXPECT_EQ(rec.cameras.size(), 2u);
  EXPECT_EQ(rec.images.size(), 2u);
  EXPECT_EQ(rec.points3D.size(), 2u);
  EXPECT_EQ(rec.images[0].points2D.size(), 3u);
}

TEST(ModelIo, RejectsMalformedText) {
  struct Case {
    std::string file;
    size_t line_index;  // 0-based index into the file's lines
    std::string replacement;
    std::string problem;  // expected in the message
  };
  const std::vector<Case> cases = {
      {"cameras.txt", 1, "1 PINHOLE 100 100 100  100 50 50", "double space"},
      {"cameras.txt", 1, "1 PINHOLE 100 100 100 1O0 50 50", "bad number"},
      {"cameras.txt", 1, "1 PINHOLE 100 100 100 100 50 50x", "bad number"},
      {"cameras.txt", 1, "1 PINHOLE 100 100 100 100 50 50 7", "needs 4"},
      {"cameras.txt", 1, "1 PINHOLE 100 100 100 100 50", "needs 4"},
      {"cameras.txt", 1, "1 PINHOLE 100", "got 3 fields"},
      {"cameras.txt", 1, "1 PINHOL 100 100 100 100 50 50", "unknown camera"},
      {"cameras.txt", 1, "1 4 100 100 100 100 50 50", "unknown camera"},
      {"cameras.txt", 1, "-1 PINHOLE 100 100 100 100 50 50", "camera id"},
      {"cameras.txt", 1, "4294967296 PINHOLE 100 100 1 1 5 5", "camera id"},
      {"cameras.txt", 2, "1 SIMPLE_RADIAL 200 100 120 100 50 0.01",
       "duplicate"},
      {"cameras.txt", 1, "1\tPINHOLE 100 100 100 100 50 50", "tab"},
      {"images.txt", 1, "1 1 0 0 0 0 0 0 1", "got 9 fields"},
      {"images.txt", 1, "1 1 0 0 0 0 0 0 1 a.jpg extra", "got 11 fields"},
      {"images.txt", 1, "1 1 0 0 0 0 0 nan? 1 a.jpg", "bad number"},
      {"images.txt", 1, "1 1 0 0 0 0 0 0 1  a.jpg", "double space"},
      {"images.txt", 3, "1 1 0 0 0 0 0 1 2 b.jpg", "duplicate image id"},
      {"images.txt", 3, "2 1 0 0 0 0 0 1 2 a.jpg", "duplicate image name"},
      {"images.txt", 2, "63 74 1 50 50 2 10 10", "triples"},
      {"images.txt", 2, "63 74 1 50 50 2 10 10 -2", "bad 3D point id"},
      {"images.txt", 2, "63 74 1 50  50 2 10 10 -1", "double space"},
      {"points3D.txt", 0, "1 0.1 0.2 1 255 0 0 3 1 0 2", "got 11 fields"},
      {"points3D.txt", 0, "1 0.1 0.2 1 255 0 0", "got 7 fields"},
      {"points3D.txt", 0, "1 0.1 0.2 1 256 0 0 3 1 0 2 0", "colour"},
      {"points3D.txt", 0, "1 0.1 0.2 1 255 0 0 3e 1 0 2 0", "bad number"},
      {"points3D.txt", 1, "1 0 0 1 0 255 0 0.5 1 1", "duplicate"},
      {"points3D.txt", 0, "1 0.1 0.2 1 255 0 0 3 1 0 2 -1", "track"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file + ": " + c.replacement);
    TempDir dir;
    WriteSmallTextModel(dir / "m");
    std::vector<std::string> lines = c.file == "cameras.txt"  ? kCamerasTxt
                                     : c.file == "images.txt" ? kImagesTxt
                                                              : kPointsTxt;
    lines.at(c.line_index) = c.replacement;
    const std::string path = dir / ("m/" + c.file);
    WriteText(path, JoinLines(lines));
    ExpectInputError([&] { ReadModel(dir / "m"); }, {path, c.problem});
    ExpectInputError([&] { ReadModel(dir / "m"); },
                     {path, "line " + std::to_string(c.line_index + 1) + ":"});
  }
}

TEST(ModelIo, RejectsTruncatedBinaryAtEveryByte) {
  TempDir dir;
  const Reconstruction rec = RandomModel(6);
  Reconstruction small;  // keep the loop short: 2 cameras, 3 images
  small.cameras = {rec.cameras[0], rec.cameras[6]};
  small.images = {rec.images[0], rec.images[1], rec.images.back()};
  small.points3D = {rec.points3D[0], rec.points3D.back()};
  WriteBinaryModel(dir / "m", small);
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string path = dir / (std::string("m/") + name);
    const std::string good = Bytes(path);
    for (size_t n = 0; n < good.size(); ++n) {
      WriteText(path, good.substr(0, n));
      ExpectInputError([&] { ReadModel(dir / "m"); },
                       {path, n == 0 ? "truncated" : ""});
    }
    WriteText(path, good + std::string(1, '\0'));
    ExpectInputError([&] { ReadModel(dir / "m"); }, {path, "trailing bytes"});
    WriteText(path, good);
    EXPECT_NO_THROW(ReadModel(dir / "m"));
  }
}

TEST(ModelIo, RejectsCorruptBinary) {
  TempDir dir;
  Reconstruction rec = RandomModel(7);
  WriteBinaryModel(dir / "m", rec);
  const std::string cams = dir / "m/cameras.bin";
  const std::string imgs = dir / "m/images.bin";
  const std::string pts = dir / "m/points3D.bin";
  const std::string good_cams = Bytes(cams), good_imgs = Bytes(imgs),
                    good_pts = Bytes(pts);
  auto patch = [](std::string s, size_t at, const void* v, size_t n) {
    std::memcpy(&s[at], v, n);
    return s;
  };
  // A count far larger than the file (no huge allocation must happen).
  const uint64_t huge = uint64_t{1} << 60;
  WriteText(cams, patch(good_cams, 0, &huge, 8));
  ExpectInputError([&] { ReadModel(dir / "m"); }, {cams, "count"});
  WriteText(cams, good_cams);
  WriteText(imgs, patch(good_imgs, 0, &huge, 8));
  ExpectInputError([&] { ReadModel(dir / "m"); }, {imgs, "count"});
  WriteText(imgs, good_imgs);
  WriteText(pts, patch(good_pts, 0, &huge, 8));
  ExpectInputError([&] { ReadModel(dir / "m"); }, {pts, "count"});
  WriteText(pts, good_pts);
  // Unknown camera model id (the first camera's model field).
  for (int32_t bad : {11, -1, 1000}) {
    WriteText(cams, patch(good_cams, 8 + 4, &bad, 4));
    ExpectInputError([&] { ReadModel(dir / "m"); },
                     {cams, "unknown camera model id " + std::to_string(bad)});
  }
  WriteText(cams, good_cams);
  // Huge number of 2D points in the first image.
  const size_t name_end = good_imgs.find('\0', 8 + 4 + 56 + 4);
  WriteText(imgs, patch(good_imgs, name_end + 1, &huge, 8));
  ExpectInputError([&] { ReadModel(dir / "m"); }, {imgs, "2D point count"});
  // Huge track length of the first point.
  WriteText(imgs, good_imgs);
  WriteText(pts, patch(good_pts, 8 + 8 + 24 + 3 + 8, &huge, 8));
  ExpectInputError([&] { ReadModel(dir / "m"); }, {pts, "track element count"});
  // Duplicate ids.
  WriteText(pts, good_pts);
  rec.cameras[1].camera_id = rec.cameras[0].camera_id;
  WriteBinaryModel(dir / "d", rec);
  ExpectInputError([&] { ReadModel(dir / "d"); },
                   {dir / "d/cameras.bin", "duplicate camera id"});
  EXPECT_NO_THROW(ReadModel(dir / "m"));
}

TEST(ModelIo, QuaternionIsStoredWFirst) {
  TempDir dir;
  Reconstruction rec;
  rec.cameras.push_back({1, 0, 10, 10, {5, 5, 5}});
  ModelImage image;
  image.image_id = 1;
  image.camera_id = 1;
  image.name = "z90.png";
  // 90 degrees about z.
  image.cam_from_world.rotation =
      Eigen::Quaterniond(std::sqrt(0.5), 0, 0, std::sqrt(0.5));
  rec.images.push_back(image);
  WriteBinaryModel(dir / "m", rec);
  WriteTextModel(dir / "m", rec);
  const std::string bytes = Bytes(dir / "m/images.bin");
  double q[4];
  std::memcpy(q, bytes.data() + 8 + 4, sizeof(q));
  EXPECT_NEAR(q[0], std::sqrt(0.5), 1e-15);  // w
  EXPECT_EQ(q[1], 0.0);
  EXPECT_EQ(q[2], 0.0);
  EXPECT_NEAR(q[3], std::sqrt(0.5), 1e-15);  // z
  EXPECT_NE(Bytes(dir / "m/images.txt")
                .find("\n1 0.70710678118654757 0 0 0.70710678118654757 0 0 0 "
                      "1 z90.png\n"),
            std::string::npos);
  for (const Reconstruction& read :
       {ReadBinaryModel(dir / "m"), ReadTextModel(dir / "m")}) {
    // R_z(90 deg) maps x to y.
    const Eigen::Vector3d y =
        read.images[0].cam_from_world * Eigen::Vector3d::UnitX();
    EXPECT_NEAR((y - Eigen::Vector3d::UnitY()).norm(), 0.0, 1e-15);
  }
}

TEST(ModelIo, FailedWriteLeavesTheOldModel) {
  TempDir dir;
  const Reconstruction good = RandomModel(8);
  WriteTextModel(dir / "m", good);
  const std::string before = Bytes(dir / "m/cameras.txt");
  Reconstruction bad = good;
  bad.images.back().name = "has space.jpg";
  ExpectInputError([&] { WriteTextModel(dir / "m", bad); },
                   {dir / "m/images.txt", "cannot be stored"});
  EXPECT_EQ(Bytes(dir / "m/cameras.txt"), before);
  ExpectSameModel(good, ReadTextModel(dir / "m"));
  bad = good;
  bad.cameras[2].params.pop_back();
  ExpectInputError([&] { WriteBinaryModel(dir / "m", bad); },
                   {dir / "m/cameras.bin", "parameter count"});
  EXPECT_FALSE(fs::exists(dir / "m/cameras.bin"));
  // Nothing staged is left behind.
  size_t num_files = 0;
  for (const auto& entry : fs::directory_iterator(dir / "m")) {
    (void)entry;
    ++num_files;
  }
  EXPECT_EQ(num_files, 3u);
  // A folder that cannot be created.
  WriteText(dir / "file", "x");
  ExpectInputError([&] { WriteBinaryModel(dir / "file/m", good); },
                   {dir / "file/m", "cannot create"});
}

TEST(ModelIo, WritingKeepsOtherFiles) {
  TempDir dir;
  fs::create_directories(dir / "m");
  WriteText(dir / "m/project.ini", "keep");
  WriteBinaryModel(dir / "m", RandomModel(9));
  EXPECT_EQ(Bytes(dir / "m/project.ini"), "keep");
}

// Hand-built model with known statistics (see the numbers in the comments).
Reconstruction StatsModel() {
  Reconstruction rec;
  rec.cameras.push_back({1, 1, 100, 100, {100, 100, 50, 50}});
  ModelImage a;  // identity pose
  a.image_id = 1;
  a.camera_id = 1;
  a.name = "a.png";
  // Point 1 (0.1, 0.2, 1) projects to (60, 70): observed 5 px away (3-4-5).
  // Point 2 (0, 0, 1) projects to (50, 50): exact.
  // Point 5 (0, 0, -5) is behind the camera.
  a.points2D = {{Eigen::Vector2d(63, 74), 1},
                {Eigen::Vector2d(50, 50), 2},
                {Eigen::Vector2d(10, 10), 5},
                {Eigen::Vector2d(20, 20), kInvalidPoint3DId}};
  ModelImage b;  // camera 1 unit behind: x_cam = x + (0, 0, 1)
  b.image_id = 2;
  b.camera_id = 1;
  b.name = "b.png";
  b.cam_from_world.translation = Eigen::Vector3d(0, 0, 1);
  // Point 1 -> (55, 60) exact; point 2 -> (50, 50), observed 1 px away.
  b.points2D = {{Eigen::Vector2d(55, 60), 1}, {Eigen::Vector2d(50, 51), 2}};
  ModelImage c;  // no 2D points
  c.image_id = 3;
  c.camera_id = 1;
  c.name = "c.png";
  rec.images = {a, b, c};
  ModelPoint3D p1, p2, p3, p4, p5;
  p1.point3D_id = 1, p1.xyz = {0.1, 0.2, 1}, p1.error = 3.0;
  p1.track = {{1, 0}, {2, 0}};  // recomputed: (5 + 0) / 2 = 2.5
  p2.point3D_id = 2, p2.xyz = {0, 0, 1}, p2.error = 0.5;
  p2.track = {{1, 1}, {2, 1}};            // recomputed: (0 + 1) / 2 = 0.5
  p3.point3D_id = 3, p3.xyz = {5, 5, 5};  // empty track, error -1
  p4.point3D_id = 4, p4.error = -1.0;
  p4.track = {{99, 0}};  // unknown image
  p5.point3D_id = 5, p5.xyz = {0, 0, -5}, p5.error = 7.0;
  p5.track = {{1, 2}};  // behind the camera
  rec.points3D = {p1, p2, p3, p4, p5};
  rec.Reindex();
  return rec;
}

TEST(ModelStats, KnownNumbers) {
  const ModelStats s = ComputeModelStats(StatsModel());
  EXPECT_EQ(s.num_cameras, 1u);
  EXPECT_EQ(s.num_images, 3u);
  EXPECT_EQ(s.num_registered_images, 3u);
  EXPECT_EQ(s.num_points3D, 5u);
  EXPECT_EQ(s.num_observations, 5u);
  EXPECT_DOUBLE_EQ(s.mean_track_length, 1.0);
  EXPECT_DOUBLE_EQ(s.mean_observations_per_image, 5.0 / 3.0);
  EXPECT_EQ(s.num_points_with_error, 3u);
  EXPECT_DOUBLE_EQ(s.mean_reprojection_error_px, (3.0 + 0.5 + 7.0) / 3.0);
  EXPECT_NEAR(s.recomputed_mean_reprojection_error_px, (2.5 + 0.5) / 2.0,
              1e-12);
  EXPECT_EQ(s.num_reprojected_observations, 4u);
  EXPECT_EQ(s.num_unprojectable_observations, 2u);
}

TEST(ModelStats, RecomputedErrorMatchesStoredErrorOnConsistentModel) {
  // RandomModel stores per point the mean distance of its noisy
  // observations from the exact projection: the recomputation must agree
  // for every camera model.
  const ModelStats s = ComputeModelStats(RandomModel(10));
  EXPECT_EQ(s.num_unprojectable_observations, 0u);
  EXPECT_GT(s.num_reprojected_observations, 100u);
  EXPECT_GT(s.mean_reprojection_error_px, 0.3);  // noise sigma 0.5 px
  EXPECT_NEAR(s.recomputed_mean_reprojection_error_px,
              s.mean_reprojection_error_px, 1e-9);
}

TEST(Reconstruction, Helpers) {
  Reconstruction rec = StatsModel();
  EXPECT_EQ(rec.ImageNames(),
            std::vector<std::string>({"a.png", "b.png", "c.png"}));
  ASSERT_NE(rec.FindImageByName("b.png"), nullptr);
  EXPECT_EQ(rec.FindImageByName("b.png")->image_id, 2u);
  EXPECT_EQ(rec.FindImageByName("zzz"), nullptr);
  EXPECT_EQ(rec.FindImage(42), nullptr);
  EXPECT_EQ(rec.FindCamera(1)->width, 100u);
  EXPECT_EQ(rec.FindPoint3D(5)->error, 7.0);
  // cam_from_world = (R_z(90), t): centre = -R^T t.
  rec.images[1].cam_from_world = Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())),
      Eigen::Vector3d(1, 2, 3));
  EXPECT_NEAR((rec.ProjectionCenter(2) - Eigen::Vector3d(-2, 1, -3)).norm(), 0,
              1e-12);
  EXPECT_THROW(rec.ProjectionCenter(42), std::out_of_range);
  const auto world_from_cams = rec.WorldFromCameras();
  ASSERT_EQ(world_from_cams.size(), 3u);
  EXPECT_NEAR(
      (world_from_cams.at(2).translation - rec.ProjectionCenter(2)).norm(), 0,
      1e-12);
  // Camera origin maps to the centre; the centre maps back to the origin.
  EXPECT_NEAR((rec.images[1].cam_from_world * rec.ProjectionCenter(2)).norm(),
              0, 1e-12);
  // Stale index (edited without Reindex) still finds by id.
  rec.images.erase(rec.images.begin());
  EXPECT_EQ(rec.FindImage(2)->name, "b.png");
  EXPECT_EQ(rec.FindImage(1), nullptr);
  EXPECT_EQ(rec.FindImageByName("c.png")->image_id, 3u);
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// The hostile count (fuzz/corpus/images_bin/regress_*): images.bin
// declaring 2^31 images in 72 bytes is refused before anything is
// allocated (the fuzz harness runs it under a 2 GB malloc limit).
TEST(ModelIo, FuzzRegressionHugeImageCountIsRefused) {
  const auto inputs = test::FuzzRegressionInputs("images_bin");
  ASSERT_GE(inputs.size(), 1u);
  for (const std::string& input : inputs) {
    SCOPED_TRACE(input);
    TempDir dir;
    fs::create_directories(dir / "m");
    fs::copy_file(input, dir / "m/images.bin");
    WriteFileAtomically(dir / "m/cameras.bin", [](std::ostream& out) {
      out.write("\0\0\0\0\0\0\0\0", 8);
    });
    WriteFileAtomically(dir / "m/points3D.bin", [](std::ostream& out) {
      out.write("\0\0\0\0\0\0\0\0", 8);
    });
    ExpectInputError([&] { ReadModel(dir / "m"); }, {"images.bin", "count"});
  }
}

}  // namespace
}  // namespace treemorph
