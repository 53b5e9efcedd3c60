// import_bag on bags the tests write themselves (both layouts), against the
// rendered known answers. Everything is written under the build folder.

#include "recording/bag_import.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "colmap_ext/row_dataset.h"
#include "recording/synthetic_bag.h"
#include "tests/test_support.h"

namespace treemorph::recording {
namespace {
namespace fs = std::filesystem;

// A folder under the build tree, removed afterwards.
class BuildTempDir {
 public:
  BuildTempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::path(TREEMORPH_BINARY_DIR) / "recording_test_tmp" /
            (std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~BuildTempDir() {
    if (!std::getenv("TREEMORPH_KEEP_TEST_DIRS")) {
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
  }
  std::string operator/(const std::string& name) const {
    return (path_ / name).string();
  }

 private:
  fs::path path_;
};

// Small cameras for the fast tests (the 640x480 defaults in the known-answer
// ones).
SyntheticBagOptions Small(BagLayout layout, int frames) {
  SyntheticBagOptions o;
  o.layout = layout;
  o.num_frames = frames;
  o.color = Pinhole(160, 120, 154.0, 79.5, 59.5);
  o.depth = Pinhole(160, 120, 96.0, 80.1, 59.7);
  return o;
}

ImportBagOptions Import(const std::string& bag, const std::string& row,
                        const std::string& side = "front") {
  ImportBagOptions o;
  o.bag_path = bag;
  o.row_path = row;
  o.side = side;
  return o;
}

int CountPngs(const std::string& dir) {
  int n = 0;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  for (const auto& e : fs::recursive_directory_iterator(dir, ec)) {
    if (e.path().extension() == ".png") ++n;
  }
  return n;
}

// Nothing of a failed import may be left in ROW: no PNG, no rig.json, no
// temporary folder.
void ExpectNothingWritten(const std::string& row) {
  EXPECT_EQ(CountPngs(row), 0) << row;
  EXPECT_FALSE(fs::exists(row + "/rig.json"));
  std::error_code ec;
  if (fs::is_directory(row, ec)) {
    for (const auto& e : fs::directory_iterator(row, ec)) {
      EXPECT_NE(e.path().filename().string().substr(0, 1), ".") << e.path();
    }
  }
}

// Registered depth must lie within [min - 1, max + 1] of the reference over
// the pixel's 3x3 neighbourhood (1 px, 1 unit of quantisation); returns the
// pixels that do not.
int OutsideReference(const cv::Mat& a, const cv::Mat& g, int* compared) {
  int outside = 0;
  *compared = 0;
  for (int y = 1; y + 1 < g.rows; ++y) {
    for (int x = 1; x + 1 < g.cols; ++x) {
      const int av = a.at<uint16_t>(y, x);
      if (av == 0) continue;
      int lo = 1 << 30, hi = -1;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int v = g.at<uint16_t>(y + dy, x + dx);
          if (v) lo = std::min(lo, v), hi = std::max(hi, v);
        }
      if (hi < 0) continue;
      ++*compared;
      if (av < lo - 1 || av > hi + 1) ++outside;
    }
  }
  return outside;
}

void ExpectRowMatchesRendering(const std::string& row, const std::string& side,
                               const SyntheticBagOptions& o,
                               const std::vector<int>& frames,
                               bool exact_depth) {
  for (size_t k = 0; k < frames.size(); ++k) {
    char stem[32];
    std::snprintf(stem, sizeof(stem), "%06d", static_cast<int>(k));
    const Rigid3d pose = SyntheticWorldFromColor(o, frames[k]);
    const cv::Mat color = cv::imread(
        row + "/" + side + "/color/" + stem + ".png", cv::IMREAD_COLOR);
    ASSERT_FALSE(color.empty()) << stem;
    const cv::Mat expected = RenderColor(o.color, pose);
    EXPECT_EQ(cv::norm(color, expected, cv::NORM_INF), 0) << stem;
    const cv::Mat depth = cv::imread(
        row + "/" + side + "/depth/" + stem + ".png", cv::IMREAD_UNCHANGED);
    ASSERT_EQ(depth.type(), CV_16UC1) << stem;
    const cv::Mat g = RenderDepth(o.color, pose, o.depth_scale);
    if (exact_depth) {
      EXPECT_EQ(cv::countNonZero(depth != g), 0) << stem;
    } else {
      int compared = 0;
      EXPECT_EQ(OutsideReference(depth, g, &compared), 0) << stem;
      EXPECT_GT(compared, 0.9 * g.total()) << stem;
    }
  }
}

TEST(ImportBag, LibrealsenseBagKnownAnswer) {
  BuildTempDir dir;
  SyntheticBagOptions o;  // 640x480, librealsense layout, unaligned depth
  o.num_frames = 4;
  WriteSyntheticBag(dir / "front.bag", o);
  const ImportBagReport r = ImportBag(Import(dir / "front.bag", dir / "row"));
  EXPECT_EQ(r.layout, "librealsense");
  EXPECT_EQ(r.color_topic, "/device_0/sensor_1/Color_0/image/data");
  EXPECT_EQ(r.depth_topic, "/device_0/sensor_0/Depth_0/image/data");
  EXPECT_TRUE(r.registered);
  EXPECT_EQ(r.written, 4);
  EXPECT_EQ(r.gap_max_s, 0.0);
  ExpectRowMatchesRendering(dir / "row", "front", o, {0, 1, 2, 3}, false);

  // rig.json from the bag.
  const Rig rig = ReadRig(dir / "row/rig.json");
  EXPECT_EQ(rig.color.model, CameraModelId::kPinhole);
  EXPECT_EQ(rig.color.params, o.color.params);
  ASSERT_TRUE(rig.has_ir);
  EXPECT_EQ(rig.ir.width, 640);
  for (size_t i = 0; i < 4; ++i)
    EXPECT_NEAR(rig.ir.params[i], o.depth.params[i], 1e-9);
  EXPECT_NEAR(
      (rig.ir_from_color.translation - o.depth_from_color.translation).norm(),
      0, 1e-9);
  EXPECT_NEAR(
      rig.ir_from_color.rotation.angularDistance(o.depth_from_color.rotation),
      0, 1e-9);
  EXPECT_EQ(rig.depth_scale, 0.001);  // float32 0.001f in the bag
  ASSERT_TRUE(rig.stereo_baseline_m.has_value());
  EXPECT_NEAR(*rig.stereo_baseline_m, 0.05, 1e-9);
  ASSERT_TRUE(rig.fps.has_value());
  EXPECT_NEAR(*rig.fps, 15.0, 1e-9);
  EXPECT_NE(r.validation.find("validate_row"), std::string::npos);

  // The other side, then the whole row loads as run_row.sh's stages load it.
  SyntheticBagOptions back = o;
  back.num_frames = 3;
  back.start_time_s += 100;
  WriteSyntheticBag(dir / "back.bag", back);
  const ImportBagReport rb =
      ImportBag(Import(dir / "back.bag", dir / "row", "back"));
  EXPECT_NE(rb.validation.find("front 4 frames, back 3 frames"),
            std::string::npos)
      << rb.validation;
  const RowDataset ds = RowDataset::Load(dir / "row");
  ASSERT_EQ(ds.frames(Side::kFront).size(), 4u);
  ASSERT_EQ(ds.frames(Side::kBack).size(), 3u);
  const cv::Mat z = ds.ReadDepthMetres(ds.frames(Side::kBack)[2]);
  // The wall straight ahead at 3.5 m (0.001 m units).
  EXPECT_NEAR(z.at<float>(50, 320), 3.5, 0.0015);
}

TEST(ImportBag, RealsenseRosUnalignedAndAlignedDepth) {
  BuildTempDir dir;
  SyntheticBagOptions o;
  o.layout = BagLayout::kRealsenseRos;
  o.num_frames = 3;
  o.compression = "lz4";
  WriteSyntheticBag(dir / "raw.bag", o);
  ImportBagReport r = ImportBag(Import(dir / "raw.bag", dir / "row"));
  EXPECT_EQ(r.layout, "realsense-ros");
  EXPECT_EQ(r.depth_topic, "/camera/depth/image_rect_raw");
  EXPECT_TRUE(r.registered);
  ExpectRowMatchesRendering(dir / "row", "front", o, {0, 1, 2}, false);
  Rig rig = ReadRig(dir / "row/rig.json");
  EXPECT_NEAR(
      (rig.ir_from_color.translation - o.depth_from_color.translation).norm(),
      0, 1e-9);
  ASSERT_TRUE(rig.stereo_baseline_m.has_value());
  EXPECT_NEAR(*rig.stereo_baseline_m, 0.05, 1e-9);
  // realsense-ros has no depth units topic: 0.001 m, said in a note.
  EXPECT_EQ(rig.depth_scale, 0.001);
  bool noted = false;
  for (const auto& n : r.notes)
    noted |= n.find("0.001 m assumed") != std::string::npos;
  EXPECT_TRUE(noted);
  // Header stamps pair the frames, not the (later) bag times.
  EXPECT_LT(r.gap_max_s, 1e-6);

  SyntheticBagOptions a = o;
  a.aligned_depth = true;
  a.compression = "bz2";
  WriteSyntheticBag(dir / "aligned.bag", a);
  r = ImportBag(Import(dir / "aligned.bag", dir / "row", "back"));
  EXPECT_EQ(r.depth_topic, "/camera/aligned_depth_to_color/image_raw");
  EXPECT_FALSE(r.registered);
  ExpectRowMatchesRendering(dir / "row", "back", a, {0, 1, 2}, true);
  rig = ReadRig(dir / "row/rig.json");
  ASSERT_TRUE(rig.has_ir);  // from /camera/depth/camera_info and /tf_static
  EXPECT_NEAR(rig.ir.params[0], o.depth.params[0], 1e-9);
  EXPECT_NEAR(
      (rig.ir_from_color.translation - o.depth_from_color.translation).norm(),
      0, 1e-9);
}

TEST(ImportBag, TopicsGivenOnTheCommandLine) {
  BuildTempDir dir;
  SyntheticBagOptions o = Small(BagLayout::kRealsenseRos, 2);
  WriteSyntheticBag(dir / "a.bag", o);
  ImportBagOptions given = Import(dir / "a.bag", dir / "row");
  given.color_topic = "/camera/color/image_raw";
  given.depth_topic = "/camera/depth/image_rect_raw";
  const ImportBagReport r = ImportBag(given);
  EXPECT_EQ(r.layout, "topics given");
  EXPECT_TRUE(r.registered);
  ExpectRowMatchesRendering(dir / "row", "front", o, {0, 1}, false);
  given.row_path = dir / "row2";
  given.depth_topic = "/camera/depth/image_raw";
  test::ExpectInputError([&] { ImportBag(given); },
                         {"topic /camera/depth/image_raw: not in the bag"});
  given.depth_topic = "/camera/color/camera_info";
  test::ExpectInputError(
      [&] { ImportBag(given); },
      {"holds sensor_msgs/CameraInfo, expected sensor_msgs/Image"});
  given.depth_topic.clear();
  test::ExpectInputError([&] { ImportBag(given); }, {"give both or neither"});
  ExpectNothingWritten(dir / "row2");
}

TEST(ImportBag, EveryColourAndDepthEncoding) {
  BuildTempDir dir;
  int n = 0;
  for (const std::string enc :
       {"rgb8", "bgr8", "rgba8", "bgra8", "yuyv", "yuv422"}) {
    SyntheticBagOptions o = Small(BagLayout::kRealsenseRos, 1);
    o.aligned_depth = true;
    o.color_encoding = enc;
    const std::string bag = dir / (enc + ".bag");
    WriteSyntheticBag(bag, o);
    const std::string row = dir / ("row" + std::to_string(n++));
    ImportBag(Import(bag, row));
    const cv::Mat got =
        cv::imread(row + "/front/color/000000.png", cv::IMREAD_COLOR);
    const cv::Mat want = RenderColor(o.color, SyntheticWorldFromColor(o, 0));
    ASSERT_EQ(got.size(), want.size()) << enc;
    cv::Mat diff;
    cv::absdiff(got, want, diff);
    if (enc == "yuyv" || enc == "yuv422") {
      // 4:2:2: a pixel pair shares its chroma, so compare the pairs whose
      // two pixels have one colour; YUV <-> RGB rounding leaves a few levels.
      int pairs = 0, same = 0, bad = 0;
      for (int r = 0; r < want.rows; ++r) {
        for (int c = 0; c + 1 < want.cols; c += 2, ++pairs) {
          if (want.at<cv::Vec3b>(r, c) != want.at<cv::Vec3b>(r, c + 1))
            continue;
          ++same;
          for (int k = 0; k < 2; ++k)
            for (int ch = 0; ch < 3; ++ch)
              if (diff.at<cv::Vec3b>(r, c + k)[ch] > 4) ++bad;
        }
      }
      EXPECT_GT(same, pairs / 2) << enc;
      EXPECT_EQ(bad, 0) << enc;
    } else {
      EXPECT_EQ(cv::norm(diff, cv::NORM_INF), 0) << enc;
    }
  }
  for (const std::string enc : {"16UC1", "mono16", "z16", "big-endian 16UC1"}) {
    SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 1);
    o.depth_encoding = enc == "big-endian 16UC1" ? "16UC1" : enc;
    o.depth_big_endian = enc == "big-endian 16UC1";
    const std::string bag = dir / ("d" + std::to_string(n) + ".bag");
    WriteSyntheticBag(bag, o);
    const std::string row = dir / ("row" + std::to_string(n++));
    ImportBag(Import(bag, row));
    ExpectRowMatchesRendering(row, "front", o, {0}, false);
  }
}

TEST(ImportBag, DepthUnitsComeFromTheBag) {
  BuildTempDir dir;
  SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 2);
  o.depth_scale = 0.0001;  // 0.1 mm units (D405-like): the wall is 35000
  WriteSyntheticBag(dir / "a.bag", o);
  ImportBag(Import(dir / "a.bag", dir / "row"));
  EXPECT_EQ(ReadRig(dir / "row/rig.json").depth_scale, 0.0001);
  ExpectRowMatchesRendering(dir / "row", "front", o, {0, 1}, false);
  const cv::Mat d =
      cv::imread(dir / "row/front/depth/000001.png", cv::IMREAD_UNCHANGED);
  EXPECT_NEAR(d.at<uint16_t>(10, 80), 35000, 2);
}

TEST(ImportBag, PairsNearestDepthAndReportsTheGap) {
  BuildTempDir dir;
  SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 6);
  o.depth_time_offset_s = 0.01;  // depth 10 ms after colour
  WriteSyntheticBag(dir / "late.bag", o);
  ImportBagReport r = ImportBag(Import(dir / "late.bag", dir / "row"));
  EXPECT_EQ(r.written, 6);
  EXPECT_NEAR(r.gap_mean_s, 0.01, 1e-6);
  EXPECT_NEAR(r.gap_median_s, 0.01, 1e-6);
  EXPECT_NEAR(r.gap_max_s, 0.01, 1e-6);
  // Stricter than the gap: nothing pairs, a clean error, nothing written.
  ImportBagOptions strict = Import(dir / "late.bag", dir / "row2");
  strict.max_pair_gap_s = 0.005;
  test::ExpectInputError(
      [&] { ImportBag(strict); },
      {"late.bag", "within --max_pair_gap_s", "median 0.010"});
  ExpectNothingWritten(dir / "row2");

  // Depth at half the colour rate: every other colour frame has depth at the
  // same instant, the others one depth frame interval (67 ms) away.
  SyntheticBagOptions half = Small(BagLayout::kLibrealsense, 7);
  half.depth_fps = 7.5;
  WriteSyntheticBag(dir / "half.bag", half);
  r = ImportBag(Import(dir / "half.bag", dir / "row3"));
  EXPECT_EQ(r.candidates, 7);
  EXPECT_EQ(r.skipped_gap, 3);
  EXPECT_EQ(r.written, 4);
  EXPECT_NEAR(r.gap_max_s, 1.0 / 15, 1e-6);
  ASSERT_EQ(r.kept_times_s.size(), 4u);
  EXPECT_NEAR(r.kept_times_s[1], 2.0 / 15, 1e-6);
}

TEST(ImportBag, EveryNthFrameAndTimeWindow) {
  BuildTempDir dir;
  SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 10);
  WriteSyntheticBag(dir / "a.bag", o);
  ImportBagOptions every = Import(dir / "a.bag", dir / "row");
  every.every = 3;
  ImportBagReport r = ImportBag(every);
  EXPECT_EQ(r.written, 4);
  ExpectRowMatchesRendering(dir / "row", "front", o, {0, 3, 6, 9}, false);

  ImportBagOptions window = Import(dir / "a.bag", dir / "row2");
  window.start_s = 0.2;  // frames 3 (0.2 s) .. 7 (0.467 s)
  window.end_s = 0.5;
  r = ImportBag(window);
  EXPECT_EQ(r.candidates, 5);
  EXPECT_EQ(r.written, 5);
  ExpectRowMatchesRendering(dir / "row2", "front", o, {3, 4, 5, 6, 7}, false);

  ImportBagOptions none = Import(dir / "a.bag", dir / "row3");
  none.start_s = 5;
  test::ExpectInputError([&] { ImportBag(none); },
                         {"a.bag", "no colour frame between --start_s"});
  ExpectNothingWritten(dir / "row3");
}

TEST(ImportBag, MinMotionKeepsAFramePerDistanceMoved) {
  BuildTempDir dir;
  SyntheticBagOptions o;  // 640x480: texture enough for ORB
  o.num_frames = 30;
  o.still_frames = 6;  // 0.4 s standing still, then 0.3 m/s = 2 cm per frame
  WriteSyntheticBag(dir / "walk.bag", o);
  ImportBagOptions m = Import(dir / "walk.bag", dir / "row");
  m.min_motion_m = 0.1;
  const ImportBagReport r = ImportBag(m);
  // 23 moving frames = 0.46 m: the first frame and about one per 10 cm.
  EXPECT_GE(r.written, 4);
  EXPECT_LE(r.written, 6);
  EXPECT_EQ(r.motion_failures, 0);
  ASSERT_GE(r.kept_times_s.size(), 2u);
  EXPECT_NEAR(r.kept_times_s[0], 0.0, 1e-9);
  for (size_t k = 1; k < r.kept_times_s.size(); ++k) {
    const int a = static_cast<int>(std::lround(r.kept_times_s[k - 1] * o.fps));
    const int b = static_cast<int>(std::lround(r.kept_times_s[k] * o.fps));
    const double moved = (SyntheticWorldFromColor(o, b).translation -
                          SyntheticWorldFromColor(o, a).translation)
                             .norm();
    EXPECT_GE(moved, 0.09) << k;  // the odometry's error is well below 1 cm
    EXPECT_LE(moved, 0.13) << k;
  }
}

TEST(ImportBag, SecondRunRefusesUnlessOverwrite) {
  BuildTempDir dir;
  SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 3);
  WriteSyntheticBag(dir / "a.bag", o);
  ImportBag(Import(dir / "a.bag", dir / "row"));
  test::ExpectInputError([&] { ImportBag(Import(dir / "a.bag", dir / "row")); },
                         {"front", "already holds frames", "--overwrite 1"});
  EXPECT_EQ(CountPngs(dir / "row/front"), 6);
  ImportBagOptions again = Import(dir / "a.bag", dir / "row");
  again.overwrite = true;
  again.every = 2;
  EXPECT_EQ(ImportBag(again).written, 2);
  EXPECT_EQ(CountPngs(dir / "row/front"), 4);
  // Annotations of the old frames: refused even with --overwrite.
  fs::create_directories(dir / "row/front/annotations");
  std::ofstream(dir / "row/front/annotations/000000.json") << "{}";
  test::ExpectInputError([&] { ImportBag(again); },
                         {"annotations", "move them away"});
  // Another camera on the other side: refused, nothing written.
  SyntheticBagOptions other = o;
  other.color = Pinhole(160, 120, 150.0, 79.5, 59.5);
  WriteSyntheticBag(dir / "b.bag", other);
  test::ExpectInputError(
      [&] { ImportBag(Import(dir / "b.bag", dir / "row", "back")); },
      {"rig.json", "the colour camera differs"});
  EXPECT_EQ(CountPngs(dir / "row/back"), 0);
}

struct BadBag {
  std::string name;
  std::function<void(SyntheticBagOptions*)> change;
  std::vector<std::string> needles;
};

TEST(ImportBag, BadBagsGiveOneCleanErrorAndWriteNothing) {
  BuildTempDir dir;
  const std::vector<BadBag> cases = {
      {"no_depth",
       [](SyntheticBagOptions* o) { o->write_depth = false; },
       {"no depth stream"}},
      {"no_color",
       [](SyntheticBagOptions* o) { o->write_color = false; },
       {"no colour stream"}},
      {"ros_no_color",
       [](SyntheticBagOptions* o) {
         o->layout = BagLayout::kRealsenseRos;
         o->write_color = false;
       },
       {"no colour topic"}},
      {"ros_no_depth",
       [](SyntheticBagOptions* o) {
         o->layout = BagLayout::kRealsenseRos;
         o->write_depth = false;
       },
       {"no depth topic beside /camera/color/image_raw"}},
      {"no_color_info",
       [](SyntheticBagOptions* o) { o->write_color_info = false; },
       {"topic /device_0/sensor_1/Color_0/image/data", "no camera_info"}},
      {"no_extrinsics",
       [](SyntheticBagOptions* o) { o->write_extrinsics = false; },
       {"no extrinsics /device_0/sensor_1/Color_0/tf/0"}},
      {"ros_no_tf",
       [](SyntheticBagOptions* o) {
         o->layout = BagLayout::kRealsenseRos;
         o->write_extrinsics = false;
       },
       {"/tf_static holds no transform"}},
      {"size_mismatch",
       [](SyntheticBagOptions* o) { o->color_info_width_delta = 2; },
       {"topic /device_0/sensor_1/Color_0/image/data at t=0.000 s",
        "image is 160x120 but", "says 162x120"}},
      {"aligned_size_mismatch",
       [](SyntheticBagOptions* o) {
         o->layout = BagLayout::kRealsenseRos;
         o->aligned_depth = true;
         o->color_info_width_delta = 2;
       },
       {"aligned depth is 160x120 but the colour frames are 162x120"}},
      {"bad_encoding",
       [](SyntheticBagOptions* o) { o->color_encoding_label = "bayer_rggb8"; },
       {"at t=0.000 s", "colour encoding \"bayer_rggb8\" is not supported"}},
      {"bad_depth_encoding",
       [](SyntheticBagOptions* o) { o->depth_encoding = "32FC1"; },
       {"topic /device_0/sensor_0/Depth_0/image/data at t=0.000 s",
        "depth encoding \"32FC1\""}},
  };
  for (const BadBag& c : cases) {
    SCOPED_TRACE(c.name);
    SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 2);
    c.change(&o);
    const std::string bag = dir / (c.name + ".bag");
    WriteSyntheticBag(bag, o);
    std::vector<std::string> needles = {bag};
    needles.insert(needles.end(), c.needles.begin(), c.needles.end());
    test::ExpectInputError([&] { ImportBag(Import(bag, dir / c.name)); },
                           needles);
    ExpectNothingWritten(dir / c.name);
  }
  test::ExpectInputError(
      [&] { ImportBag(Import(dir / "missing.bag", dir / "x")); },
      {"missing.bag", "does not exist"});
  std::ofstream(dir / "text.bag") << "not a bag\n";
  test::ExpectInputError(
      [&] { ImportBag(Import(dir / "text.bag", dir / "x")); },
      {"text.bag", "cannot be read as a ROS1 bag"});
  ExpectNothingWritten(dir / "x");
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(ImportBag, TruncatedAndCorruptedBagsNeverCrashOrHalfWrite) {
  BuildTempDir dir;
  for (const std::string compression : {"none", "lz4"}) {
    SCOPED_TRACE(compression);
    SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 3);
    o.compression = compression;
    const std::string good = dir / ("good_" + compression + ".bag");
    WriteSyntheticBag(good, o);
    const std::string bytes = ReadAll(good);
    int case_id = 0;
    // Truncations: inside the file header, in the first chunk, mid-file,
    // in the index at the end, one byte short.
    for (const double f : {0.001, 0.02, 0.3, 0.5, 0.9, 0.99}) {
      for (const size_t cut :
           {static_cast<size_t>(f * bytes.size()), bytes.size() - 1}) {
        const std::string bag =
            dir / ("cut" + compression + std::to_string(case_id) + ".bag");
        std::ofstream(bag, std::ios::binary) << bytes.substr(0, cut);
        const std::string row =
            dir / ("cutrow" + compression + std::to_string(case_id++));
        test::ExpectInputError([&] { ImportBag(Import(bag, row)); }, {bag});
        ExpectNothingWritten(row);
      }
    }
    // Flipped bytes all over the file: an error naming the bag, or (where
    // the flip hit pixel values) a complete import; never a crash, never a
    // partial row.
    std::mt19937 rng(7);
    int errors = 0, imported = 0;
    // TREEMORPH_FUZZ_TRIALS=N runs more (a one-off search for crashes).
    const int trials = std::getenv("TREEMORPH_FUZZ_TRIALS")
                           ? std::atoi(std::getenv("TREEMORPH_FUZZ_TRIALS"))
                           : 60;
    for (int trial = 0; trial < trials; ++trial) {
      std::string b = bytes;
      const size_t at =
          std::uniform_int_distribution<size_t>(0, b.size() - 8)(rng);
      for (int k = 0; k < 8; ++k)
        b[at + k] = static_cast<char>(b[at + k] ^ 0xA5);
      const std::string bag =
          dir / ("flip" + compression + std::to_string(case_id) + ".bag");
      std::ofstream(bag, std::ios::binary) << b;
      const std::string row =
          dir / ("fliprow" + compression + std::to_string(case_id++));
      try {
        ImportBag(Import(bag, row));
        ++imported;
        EXPECT_EQ(CountPngs(row + "/front"), 6);
        EXPECT_TRUE(fs::exists(row + "/rig.json"));
      } catch (const InputError& e) {
        ++errors;
        EXPECT_NE(std::string(e.what()).find(bag), std::string::npos)
            << e.what();
        EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos)
            << e.what();
        ExpectNothingWritten(row);
      }
      fs::remove(bag);
    }
    EXPECT_EQ(errors + imported, trials);
    std::printf("%s: %d flips, %d errors, %d complete imports\n",
                compression.c_str(), trials, errors, imported);
  }
}

TEST(ImportBag, CommandLineImportsAndValidateRowPasses) {
  BuildTempDir dir;
  SyntheticBagOptions o = Small(BagLayout::kLibrealsense, 4);
  WriteSyntheticBag(dir / "front.bag", o);
  o.start_time_s += 60;
  WriteSyntheticBag(dir / "back.bag", o);
  const std::string exe = test::ShellQuote(test::TreemorphExecutable());
  const std::string row = test::ShellQuote(dir / "row");
  test::CommandResult r = test::RunCommand(
      exe + " import_bag --bag " + test::ShellQuote(dir / "front.bag") +
      " --row_path " + row + " --side front --every 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote 2 frames"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("validate_row's checks passed on front/"),
            std::string::npos)
      << r.output;
  r = test::RunCommand(exe + " import_bag --bag " +
                       test::ShellQuote(dir / "back.bag") + " --row_path " +
                       row + " --side back");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::RunCommand(exe + " validate_row --row_path " + row);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("front: 2 frames (2 with depth)"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("back: 4 frames (4 with depth)"), std::string::npos)
      << r.output;
  // run_row.sh's own validate stage accepts the row (the stages after it
  // need COLMAP and minutes; they read the row through RowDataset, which
  // LibrealsenseBagKnownAnswer loads).
  r = test::RunCommand(
      "TREEMORPH=" + exe + " " +
      test::ShellQuote(test::SourceDir() + "/scripts/run_row.sh") + " " + row +
      " " + test::ShellQuote(dir / "ws") + " --only validate");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  // A second run: one error line, exit 1.
  r = test::RunCommand(exe + " import_bag --bag " +
                       test::ShellQuote(dir / "back.bag") + " --row_path " +
                       row + " --side back");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(r.output.rfind("error: ", 0), 0u) << r.output;
  EXPECT_NE(r.output.find("--overwrite 1"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace treemorph::recording
