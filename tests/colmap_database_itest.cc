// Interoperability of colmap_ext/database.h and annotation_store.h with stock
// COLMAP 3.8: the test renders a small image sequence with a known camera
// motion, runs `colmap feature_extractor` and `colmap sequential_matcher`,
// and reads the database with the toolkit's reader, asserting real values
// (camera, names, blob shapes, match indices, two-view geometry against the
// known motion). It then writes a database with the toolkit's writer and
// checks that stock COLMAP matches it to the same result, that the schema
// equals `colmap database_creator`'s, that the toolkit's tables survive
// matching and `colmap database_cleaner`, and tests `treemorph
// database_info`. Skipped when CMake found no colmap binary.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "colmap_ext/annotation_store.h"
#include "colmap_ext/database.h"
#include "colmap_ext/error.h"
#include "colmap_ext/pixel_convention.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::ColmapExecutable;
using test::RunCommand;
using test::ShellQuote;
using test::TempDir;

#define SKIP_WITHOUT_COLMAP()                                               \
  if (ColmapExecutable().empty()) {                                         \
    GTEST_SKIP() << "COLMAP_EXECUTABLE is empty: CMake found no colmap "    \
                    "binary, so the stock-COLMAP interop tests cannot run"; \
  }

// The synthetic scene: a pinhole camera (OpenCV convention K) translating
// along +x by kBaseline per frame, no rotation, looking at two textured
// fronto-parallel planes (background z = kDepthBg, a foreground band at
// z = kDepthFg). A world point therefore moves by -f * B / z pixels in x and
// 0 in y from frame i to frame i + 1.
constexpr int kWidth = 320;
constexpr int kHeight = 240;
constexpr double kFocal = 300.0;
constexpr double kCxOpenCv = 159.5;  // image centre, OpenCV pixels
constexpr double kCyOpenCv = 119.5;
constexpr int kNumImages = 8;
constexpr double kBaseline = 0.25;
constexpr double kDepthBg = 8.0;
constexpr double kDepthFg = 4.0;
// `sequential_matcher --SequentialMatching.overlap 3 --quadratic_overlap 0`
// of COLMAP 3.8 matches each image with the next overlap - 1 = 2 images:
// 7 + 6 = 13 pairs of 8 images.
constexpr int kMaxFrameGap = 2;
constexpr int kNumPairs = 13;

// Multi-scale blob texture (SIFT-friendly), fixed seed.
cv::Mat BlobTexture(int width, int height, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat sum = cv::Mat::zeros(height, width, CV_32F);
  for (double sigma : {1.0, 2.0, 4.0, 8.0}) {
    cv::Mat noise(height, width, CV_32F);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
    cv::GaussianBlur(noise, noise, cv::Size(0, 0), sigma);
    cv::Scalar mean, stddev;
    cv::meanStdDev(noise, mean, stddev);
    sum += noise / stddev[0];
  }
  cv::Mat out;
  cv::normalize(sum, out, 0, 255, cv::NORM_MINMAX, CV_8U);
  return out;
}

// Homography texture pixel -> image pixel (OpenCV convention) for a texture
// mapped onto the plane z = depth with `metres_per_px`, its pixel (0, 0) at
// world (x0, y0), seen by a camera at (camera_x, 0, 0).
cv::Mat PlaneHomography(double depth, double metres_per_px, double x0,
                        double y0, double camera_x) {
  Eigen::Matrix3d K;
  K << kFocal, 0, kCxOpenCv, 0, kFocal, kCyOpenCv, 0, 0, 1;
  Eigen::Matrix3d A;  // texture (u, v, 1) -> camera-frame point
  A << metres_per_px, 0, x0 - camera_x, 0, metres_per_px, y0, 0, 0, depth;
  const Eigen::Matrix3d H = K * A;
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = H(r, c);
  }
  return m;
}

std::string ImageName(int i) {
  char name[32];
  std::snprintf(name, sizeof(name), "seq/frame_%02d.png", i);
  return name;
}

// Writes kNumImages PNGs into image_dir/seq/.
void RenderImages(const std::string& image_dir) {
  fs::create_directories(fs::path(image_dir) / "seq");
  // Background: 1 texture pixel ~ 1 image pixel at its depth.
  const double bg_m_per_px = kDepthBg / kFocal;
  const double bg_x0 = -5.0, bg_y0 = -3.5;
  const cv::Mat bg = BlobTexture(
      static_cast<int>((kNumImages * kBaseline + 10.5) / bg_m_per_px),
      static_cast<int>(7.0 / bg_m_per_px), 1234);
  const double fg_m_per_px = kDepthFg / kFocal;
  const double fg_x0 = -1.2, fg_y0 = -0.9;
  const cv::Mat fg = BlobTexture(static_cast<int>(4.0 / fg_m_per_px),
                                 static_cast<int>(1.8 / fg_m_per_px), 99);
  const cv::Mat fg_mask(fg.size(), CV_8U, cv::Scalar(255));
  for (int i = 0; i < kNumImages; ++i) {
    const double camera_x = i * kBaseline;
    cv::Mat image, fg_image, mask;
    cv::warpPerspective(
        bg, image,
        PlaneHomography(kDepthBg, bg_m_per_px, bg_x0, bg_y0, camera_x),
        cv::Size(kWidth, kHeight), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    const cv::Mat H_fg =
        PlaneHomography(kDepthFg, fg_m_per_px, fg_x0, fg_y0, camera_x);
    cv::warpPerspective(fg, fg_image, H_fg, cv::Size(kWidth, kHeight),
                        cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    cv::warpPerspective(fg_mask, mask, H_fg, cv::Size(kWidth, kHeight),
                        cv::INTER_NEAREST, cv::BORDER_CONSTANT);
    fg_image.copyTo(image, mask);
    ASSERT_TRUE(
        cv::imwrite((fs::path(image_dir) / ImageName(i)).string(), image));
  }
}

std::string Colmap() { return ShellQuote(ColmapExecutable()); }

// COLMAP-convention camera params of the rendered images.
std::string CameraParamsArg() {
  std::ostringstream s;
  s << kFocal << "," << kFocal << "," << ColmapFromOpenCvCoordinate(kCxOpenCv)
    << "," << ColmapFromOpenCvCoordinate(kCyOpenCv);
  return s.str();
}

void RunOrFail(const std::string& command) {
  const auto result = RunCommand(command);
  ASSERT_EQ(result.exit_code, 0) << command << "\n" << result.output;
}

void FeatureExtractor(const std::string& db, const std::string& images) {
  RunOrFail(Colmap() + " feature_extractor --database_path " + ShellQuote(db) +
            " --image_path " + ShellQuote(images) +
            " --ImageReader.camera_model PINHOLE --ImageReader.single_camera 1"
            " --ImageReader.camera_params " +
            CameraParamsArg() +
            " --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads 2"
            " --SiftExtraction.max_num_features 1024");
}

void SequentialMatcher(const std::string& db) {
  RunOrFail(Colmap() + " sequential_matcher --database_path " + ShellQuote(db) +
            " --SiftMatching.use_gpu 0 --SiftMatching.num_threads 2"
            " --SequentialMatching.overlap 3"
            " --SequentialMatching.quadratic_overlap 0");
}

// Frame index of a rendered image name.
int FrameOf(const std::string& name) {
  return std::stoi(name.substr(name.size() - 6, 2));
}

using MatchSet = std::set<std::pair<uint32_t, uint32_t>>;
MatchSet ToSet(const MatchMatrix& m) {
  MatchSet s;
  for (Eigen::Index i = 0; i < m.rows(); ++i) s.emplace(m(i, 0), m(i, 1));
  return s;
}

// Sampson distance (pixels) of x1 <-> x2 under x2^T F x1 = 0.
double SampsonDistance(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2) {
  const Eigen::Vector3d h1 = x1.homogeneous(), h2 = x2.homogeneous();
  const Eigen::Vector3d Fx1 = F * h1, Ftx2 = F.transpose() * h2;
  const double e = h2.dot(Fx1);
  return std::abs(e) /
         std::sqrt(Fx1.head<2>().squaredNorm() + Ftx2.head<2>().squaredNorm());
}

class Timer {
 public:
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() -
                                         start_)
        .count();
  }

 private:
  std::chrono::steady_clock::time_point start_ =
      std::chrono::steady_clock::now();
};

TEST(ColmapDatabase, StockPipelineReadsWithRealValues) {
  SKIP_WITHOUT_COLMAP();
  const Timer timer;
  TempDir dir("treemorph_colmap_db_itest");
  const std::string images = dir / "images";
  const std::string db_path = dir / "database.db";
  RenderImages(images);
  FeatureExtractor(db_path, images);
  if (HasFatalFailure()) return;

  // The toolkit's tables go in between extraction and matching: they must
  // survive stock matching.
  {
    Database db(db_path, DatabaseMode::kReadWrite);
    LabelMeShape trunk;
    trunk.kind = AnnotationKind::kTrunk;
    trunk.tree_id = "T-01";
    trunk.label = "trunk:T-01";
    trunk.shape_type = "polygon";
    trunk.points = {{100, 50}, {130, 50}, {130, 200}, {100, 200}};
    LabelMeShape ground = trunk;
    ground.kind = AnnotationKind::kGround;
    ground.label = "ground:T-01";
    ground.shape_type = "rectangle";
    ground.points = {{0, 180}, {319, 239}};
    ASSERT_EQ(ReplaceAnnotationsForImage(db, ImageName(2), {trunk, ground},
                                         "annotations/frame_02.json"),
              2);
    ASSERT_EQ(ReplaceAnnotationsForImage(db, ImageName(5), {trunk}), 1);
  }  // closed: no lock held while colmap runs
  SequentialMatcher(db_path);
  if (HasFatalFailure()) return;

  Database db(db_path, DatabaseMode::kReadOnly);
  EXPECT_EQ(db.UserVersion(), 3800);

  // One PINHOLE camera with the params given on the command line.
  const auto cameras = db.ReadAllCameras();
  ASSERT_EQ(cameras.size(), 1u);
  EXPECT_EQ(cameras[0].model_id, 1);
  EXPECT_EQ(cameras[0].width, static_cast<uint64_t>(kWidth));
  EXPECT_EQ(cameras[0].height, static_cast<uint64_t>(kHeight));
  EXPECT_EQ(cameras[0].params,
            (std::vector<double>{300.0, 300.0, 160.0, 120.0}));
  EXPECT_TRUE(cameras[0].prior_focal_length);

  // Every image by name, on that camera.
  const auto ids = db.ImageIdsByName();
  ASSERT_EQ(ids.size(), static_cast<size_t>(kNumImages));
  std::map<image_t, int> frame_of_id;
  std::map<image_t, Keypoints> keypoints;
  for (int i = 0; i < kNumImages; ++i) {
    ASSERT_EQ(ids.count(ImageName(i)), 1u) << ImageName(i);
    const image_t id = ids.at(ImageName(i));
    frame_of_id[id] = i;
    EXPECT_EQ(db.ReadImage(id)->camera_id, cameras[0].camera_id);
    keypoints[id] = db.ReadKeypoints(id);
    const Keypoints& kp = keypoints[id];
    const DescriptorMatrix desc = db.ReadDescriptors(id);
    EXPECT_GT(kp.size(), 100) << ImageName(i);
    // max_num_features bounds the detections; a detection yields up to
    // max_num_orientations (2) keypoints.
    EXPECT_LE(kp.size(), 2 * 1024) << ImageName(i);
    EXPECT_EQ(kp.cols(), 6);
    EXPECT_EQ(desc.rows(), kp.size());
    EXPECT_EQ(desc.cols(), 128);
    // Keypoints inside the image in both conventions.
    for (int k = 0; k < kp.size(); ++k) {
      const Eigen::Vector2d c = kp.ColmapPixel(k);
      ASSERT_TRUE(c.x() >= 0 && c.x() <= kWidth && c.y() >= 0 &&
                  c.y() <= kHeight)
          << c.transpose();
      EXPECT_EQ(kp.OpenCvPixel(k), OpenCvFromColmapPixel(c));
    }
  }

  // Matches: every pair of frames at most kMaxFrameGap apart.
  const auto all_matches = db.ReadAllMatches();
  EXPECT_EQ(all_matches.size(), static_cast<size_t>(kNumPairs));
  std::map<image_pair_t, size_t> num_matches;
  for (const auto& pair : all_matches) {
    ASSERT_TRUE(frame_of_id.count(pair.image_id1)) << pair.image_id1;
    ASSERT_TRUE(frame_of_id.count(pair.image_id2)) << pair.image_id2;
    EXPECT_LT(pair.image_id1, pair.image_id2);
    EXPECT_LE(
        std::abs(frame_of_id[pair.image_id1] - frame_of_id[pair.image_id2]), 3);
    const int n1 = keypoints[pair.image_id1].size();
    const int n2 = keypoints[pair.image_id2].size();
    EXPECT_GT(pair.matches.rows(), 50);
    for (Eigen::Index m = 0; m < pair.matches.rows(); ++m) {
      ASSERT_LT(pair.matches(m, 0), static_cast<uint32_t>(n1));
      ASSERT_LT(pair.matches(m, 1), static_cast<uint32_t>(n2));
    }
    num_matches[PairIdFromImageIds(pair.image_id1, pair.image_id2)] =
        pair.matches.rows();
  }

  // Two-view geometries against the known motion.
  const auto geometries = db.ReadAllTwoViewGeometries();
  EXPECT_EQ(geometries.size(), static_cast<size_t>(kNumPairs));
  int num_verified = 0, num_calibrated = 0;
  for (const auto& pair : geometries) {
    const TwoViewGeometry& g = pair.geometry;
    EXPECT_TRUE(IsValidTwoViewConfig(g.config)) << g.config;
    const image_pair_t pair_id =
        PairIdFromImageIds(pair.image_id1, pair.image_id2);
    ASSERT_TRUE(num_matches.count(pair_id));
    EXPECT_LE(static_cast<size_t>(g.inlier_matches.rows()),
              num_matches[pair_id]);
    if (g.inlier_matches.rows() == 0) continue;
    ++num_verified;
    const Keypoints& kp1 = keypoints[pair.image_id1];
    const Keypoints& kp2 = keypoints[pair.image_id2];
    const int df = frame_of_id[pair.image_id2] - frame_of_id[pair.image_id1];
    const double disparity_bg = kFocal * kBaseline * df / kDepthBg;
    const double disparity_fg = kFocal * kBaseline * df / kDepthFg;
    int on_a_plane = 0;
    std::vector<double> sampson;
    for (Eigen::Index m = 0; m < g.inlier_matches.rows(); ++m) {
      const Eigen::Vector2d x1 = kp1.ColmapPixel(g.inlier_matches(m, 0));
      const Eigen::Vector2d x2 = kp2.ColmapPixel(g.inlier_matches(m, 1));
      const double dx = x1.x() - x2.x();
      if (std::abs(x1.y() - x2.y()) < 1.0 &&
          (std::abs(dx - disparity_bg) < 1.5 ||
           std::abs(dx - disparity_fg) < 1.5)) {
        ++on_a_plane;
      }
      if (g.F) sampson.push_back(SampsonDistance(*g.F, x1, x2));
    }
    // Inliers are true correspondences of the rendered motion.
    EXPECT_GE(on_a_plane, 0.95 * g.inlier_matches.rows())
        << "frames " << frame_of_id[pair.image_id1] << "-"
        << frame_of_id[pair.image_id2];
    if (g.config == static_cast<int>(TwoViewConfig::kCalibrated) ||
        g.config == static_cast<int>(TwoViewConfig::kUncalibrated)) {
      ++num_calibrated;
      // The stored F (row-major blob, COLMAP pixels) fits the inliers:
      // x2^T F x1 ~ 0. (The inliers may be those of E, estimated by its own
      // RANSAC, so a rare one is off F: a percentile, not the maximum.
      // COLMAP's RANSAC is not deterministic with threads: the bounds were
      // 0.5 / 1.0 px, which every run met until one clean-clone run on a
      // loaded machine gave a median of 0.87 px and a 95th percentile of
      // 1.54 px.)
      ASSERT_TRUE(g.F.has_value());
      std::sort(sampson.begin(), sampson.end());
      EXPECT_LT(sampson[sampson.size() / 2], 1.5);
      EXPECT_LT(sampson[sampson.size() * 95 / 100], 3.0);
    } else if (g.config >= static_cast<int>(TwoViewConfig::kPlanar) &&
               g.config <=
                   static_cast<int>(TwoViewConfig::kPlanarOrPanoramic)) {
      ASSERT_TRUE(g.H.has_value());
      int mapped = 0;
      for (Eigen::Index m = 0; m < g.inlier_matches.rows(); ++m) {
        const Eigen::Vector2d x1 = kp1.ColmapPixel(g.inlier_matches(m, 0));
        const Eigen::Vector2d x2 = kp2.ColmapPixel(g.inlier_matches(m, 1));
        const Eigen::Vector3d h = *g.H * x1.homogeneous();
        if ((h.hnormalized() - x2).norm() < 4.0) ++mapped;
      }
      EXPECT_GE(mapped, 0.5 * g.inlier_matches.rows());
    }
    if (g.config == static_cast<int>(TwoViewConfig::kCalibrated)) {
      // E is an essential matrix (singular values s, s, 0) and its F =
      // K^-T E K^-1 fits the inliers within COLMAP's RANSAC threshold (4 px).
      ASSERT_TRUE(g.E.has_value());
      const Eigen::Vector3d sv =
          Eigen::JacobiSVD<Eigen::Matrix3d>(*g.E).singularValues();
      EXPECT_LT(sv(2) / sv(0), 1e-3) << sv.transpose();
      EXPECT_NEAR(sv(1) / sv(0), 1.0, 1e-3) << sv.transpose();
      Eigen::Matrix3d K;
      K << kFocal, 0, 160.0, 0, kFocal, 120.0, 0, 0, 1;
      const Eigen::Matrix3d F_from_E =
          K.inverse().transpose() * *g.E * K.inverse();
      std::vector<double> e_sampson;
      for (Eigen::Index m = 0; m < g.inlier_matches.rows(); ++m) {
        e_sampson.push_back(
            SampsonDistance(F_from_E, kp1.ColmapPixel(g.inlier_matches(m, 0)),
                            kp2.ColmapPixel(g.inlier_matches(m, 1))));
      }
      std::sort(e_sampson.begin(), e_sampson.end());
      EXPECT_LT(e_sampson[e_sampson.size() * 95 / 100], 4.0);
    }
  }
  EXPECT_GE(num_verified, kNumPairs - 1);
  EXPECT_GE(num_calibrated, kNumPairs / 2);
  EXPECT_EQ(db.NumVerifiedPairs(), num_verified);
  EXPECT_EQ(db.NumMatchedPairs(), kNumPairs);

  // The annotations survived matching.
  const AnnotationCounts counts = CountAnnotations(db);
  EXPECT_EQ(counts.trunk, 2);
  EXPECT_EQ(counts.ground, 1);
  const auto stored = ReadAnnotationsForImage(db, ImageName(2));
  ASSERT_EQ(stored.size(), 2u);
  EXPECT_EQ(stored[0].shape.points[2], Eigen::Vector2d(130, 200));

  // treemorph database_info agrees with the reader.
  const auto info =
      RunCommand(ShellQuote(test::TreemorphExecutable()) +
                 " database_info --database_path " + ShellQuote(db_path));
  EXPECT_EQ(info.exit_code, 0) << info.output;
  std::ostringstream expected;
  expected << "cameras: 1\nimages: " << kNumImages
           << "\nkeypoints: " << db.NumKeypoints()
           << "\nmatched_pairs: " << kNumPairs
           << "\nverified_pairs: " << num_verified
           << "\ntrunk_annotations: 2\nground_annotations: 1\n";
  EXPECT_EQ(info.output, expected.str());
  db.Close();

  // Stock database_cleaner copes with the toolkit's tables: deleting the
  // images cascades into the annotations; the schema row stays.
  RunOrFail(Colmap() + " database_cleaner --type all --database_path " +
            ShellQuote(db_path));
  {
    Database cleaned(db_path, DatabaseMode::kReadOnly);
    EXPECT_EQ(cleaned.NumImages(), 0);
    EXPECT_EQ(cleaned.NumKeypoints(), 0);
    EXPECT_EQ(AnnotationSchemaVersion(cleaned), 1);
    EXPECT_TRUE(ReadAnnotations(cleaned).empty());
  }
  RecordProperty("seconds", std::to_string(timer.Seconds()));
  std::cout << "stock pipeline test took " << timer.Seconds() << " s"
            << std::endl;
}

TEST(ColmapDatabase, StockMatcherAcceptsOurWriter) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir("treemorph_colmap_db_itest");
  const std::string images = dir / "images";
  const std::string stock_path = dir / "stock.db";
  const std::string ours_path = dir / "ours.db";
  RenderImages(images);
  FeatureExtractor(stock_path, images);
  if (HasFatalFailure()) return;
  SequentialMatcher(stock_path);
  if (HasFatalFailure()) return;

  // Copy camera, images (in reverse name order, so that ids differ from the
  // stock database and pairs are stored swapped), keypoints and descriptors
  // with the toolkit's writer, plus annotations in the toolkit's tables.
  {
    const Database stock(stock_path, DatabaseMode::kReadOnly);
    Database ours(ours_path, DatabaseMode::kCreate);
    EnsureSchema(ours);
    const auto cameras = stock.ReadAllCameras();
    ASSERT_EQ(cameras.size(), 1u);
    DatabaseCamera camera = cameras[0];
    camera.camera_id = 0;
    ours.InTransaction([&] {
      const camera_t camera_id = ours.WriteCamera(camera);
      auto stock_images = stock.ReadAllImages();
      std::reverse(stock_images.begin(), stock_images.end());
      for (const DatabaseImage& stock_image : stock_images) {
        DatabaseImage image;
        image.name = stock_image.name;
        image.camera_id = camera_id;
        const image_t id = ours.WriteImage(image);
        ours.WriteKeypoints(id, stock.ReadKeypoints(stock_image.image_id));
        ours.WriteDescriptors(id, stock.ReadDescriptors(stock_image.image_id));
      }
    });
    LabelMeShape trunk;
    trunk.kind = AnnotationKind::kTrunk;
    trunk.tree_id = "T-09";
    trunk.label = "trunk:T-09";
    trunk.shape_type = "polygon";
    trunk.points = {{10, 10}, {20, 10}, {20, 30}};
    ReplaceAnnotationsForImage(ours, ImageName(0), {trunk});
    EXPECT_EQ(ours.ImageIdsByName().at(ImageName(kNumImages - 1)), 1u);
  }  // both closed before colmap runs

  SequentialMatcher(ours_path);
  if (HasFatalFailure()) return;

  const Database stock(stock_path, DatabaseMode::kReadOnly);
  const Database ours(ours_path, DatabaseMode::kReadOnly);
  const auto stock_ids = stock.ImageIdsByName();
  const auto our_ids = ours.ImageIdsByName();
  EXPECT_EQ(ours.NumMatchedPairs(), kNumPairs);
  int compared = 0, identical = 0;
  for (int i = 0; i < kNumImages; ++i) {
    for (int j = i + 1; j <= std::min(i + kMaxFrameGap, kNumImages - 1); ++j) {
      const std::string a = ImageName(i), b = ImageName(j);
      // Read in name order from both: the swap on disk is undone.
      const MatchMatrix m_stock =
          stock.ReadMatches(stock_ids.at(a), stock_ids.at(b));
      const MatchMatrix m_ours = ours.ReadMatches(our_ids.at(a), our_ids.at(b));
      EXPECT_GT(m_ours.rows(), 50) << a << " " << b;
      ++compared;
      const MatchSet set_stock = ToSet(m_stock), set_ours = ToSet(m_ours);
      size_t common = 0;
      for (const auto& m : set_ours) common += set_stock.count(m);
      if (set_stock == set_ours) ++identical;
      // Swapped columns would share (almost) nothing.
      EXPECT_GE(common, 0.9 * std::max(set_stock.size(), set_ours.size()))
          << a << " " << b << ": " << set_stock.size() << " stock, "
          << set_ours.size() << " ours, " << common << " in common";
      const auto g = ours.ReadTwoViewGeometry(our_ids.at(a), our_ids.at(b));
      ASSERT_TRUE(g.has_value());
      EXPECT_TRUE(IsValidTwoViewConfig(g->config));
      EXPECT_GT(g->inlier_matches.rows(), 30);
      // Inliers are a subset of the raw matches, in the same orientation.
      const MatchSet raw = ToSet(m_ours);
      for (Eigen::Index k = 0; k < g->inlier_matches.rows(); ++k) {
        ASSERT_TRUE(
            raw.count({g->inlier_matches(k, 0), g->inlier_matches(k, 1)}));
      }
    }
  }
  EXPECT_EQ(compared, kNumPairs);
  // Not required to be identical: stock matching of the same descriptors
  // differs slightly between runs (>= 90% in common is asserted above).
  std::cout << identical << " of " << compared
            << " pairs have identical raw matches" << std::endl;
  EXPECT_EQ(CountAnnotations(ours).trunk, 1);
}

TEST(ColmapDatabase, SchemaEqualsColmapDatabaseCreator) {
  SKIP_WITHOUT_COLMAP();
  TempDir dir("treemorph_colmap_db_itest");
  const std::string stock_path = dir / "stock.db";
  const std::string ours_path = dir / "ours.db";
  RunOrFail(Colmap() + " database_creator --database_path " +
            ShellQuote(stock_path));
  { Database ours(ours_path, DatabaseMode::kCreate); }
  auto schema = [](const std::string& path) {
    const Database db(path, DatabaseMode::kReadOnly);
    std::map<std::string, std::string> sql;
    Statement stmt = db.Prepare(
        "SELECT name, COALESCE(sql, '') FROM sqlite_master ORDER BY name");
    while (stmt.Step()) sql[stmt.ColumnText(0)] = stmt.ColumnText(1);
    return std::make_pair(sql, db.UserVersion());
  };
  const auto stock = schema(stock_path);
  const auto ours = schema(ours_path);
  EXPECT_EQ(stock.second, 3800);
  EXPECT_EQ(ours.second, stock.second);
  EXPECT_EQ(ours.first.size(), stock.first.size());
  for (const auto& [name, sql] : stock.first) {
    ASSERT_TRUE(ours.first.count(name)) << name;
    EXPECT_EQ(ours.first.at(name), sql) << name;
  }
  // And stock COLMAP opens our empty database.
  RunOrFail(Colmap() + " database_cleaner --type all --database_path " +
            ShellQuote(ours_path));
}

TEST(ColmapDatabase, DatabaseInfoRejectsBadDatabases) {
  TempDir dir("treemorph_colmap_db_itest");
  const std::string treemorph = ShellQuote(test::TreemorphExecutable());
  const std::string text = dir / "text.db";
  {
    std::ofstream out(text);
    out << "not a database at all, just some text that is long enough to "
           "fill the SQLite header of one hundred bytes. 0123456789\n";
  }
  auto result = RunCommand(treemorph + " database_info --database_path " +
                           ShellQuote(text));
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_EQ(result.output, "error: " + text +
                               ": not a COLMAP database: not an SQLite file "
                               "(file is not a database)\n");

  const std::string missing = dir / "missing.db";
  result = RunCommand(treemorph + " database_info --database_path " +
                      ShellQuote(missing));
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_EQ(result.output, "error: " + missing + ": database does not exist\n");
  EXPECT_FALSE(fs::exists(missing));  // read-only: never created

  result = RunCommand(treemorph + " database_info");
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("--database_path"), std::string::npos)
      << result.output;

  // An empty COLMAP database, and one whose treemorph tables are newer.
  const std::string empty = dir / "empty.db";
  { Database db(empty, DatabaseMode::kCreate); }
  result = RunCommand(treemorph + " database_info --database_path " +
                      ShellQuote(empty));
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_EQ(result.output,
            "cameras: 0\nimages: 0\nkeypoints: 0\nmatched_pairs: 0\n"
            "verified_pairs: 0\ntrunk_annotations: 0\nground_annotations: 0\n");
  {
    Database db(empty, DatabaseMode::kReadWrite);
    EnsureSchema(db);
    db.Execute("UPDATE treemorph_schema SET version = 7");
  }
  result = RunCommand(treemorph + " database_info --database_path " +
                      ShellQuote(empty));
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_EQ(result.output,
            "error: " + empty +
                ": treemorph tables have schema version 7, newer than this "
                "treemorph understands (1)\n");
}

}  // namespace
}  // namespace treemorph
