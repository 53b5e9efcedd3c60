#include "synth/generator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "colmap_ext/error.h"
#include "colmap_ext/row_dataset.h"
#include "synth/sensor.h"
#include "tests/test_support.h"

namespace treemorph::synth {
namespace {

namespace fs = std::filesystem;

// A very small row for the byte-identity tests.
SynthConfig MiniConfig() {
  SynthConfig c = PresetConfig("tiny");
  c.scene.num_trees = 2;
  c.capture.frames_per_side = 8;
  c.capture.width = 160;
  c.capture.height = 120;
  return c;
}

std::map<std::string, std::string> ReadTree(const std::string& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    files[fs::relative(e.path(), root).string()] = ss.str();
  }
  return files;
}

TEST(SynthGenerator, SameSeedWritesByteIdenticalFiles) {
  test::TempDir dir("synth_det");
  SynthConfig c = MiniConfig();
  GenerateRow(c, dir / "a", false);
  c.threads = 1;  // thread count must not change a byte
  GenerateRow(c, dir / "b", false);
  const auto a = ReadTree(dir / "a");
  const auto b = ReadTree(dir / "b");
  ASSERT_EQ(a.size(), b.size());
  EXPECT_GE(a.size(), 2u + 2 * 2 * 8);  // rig, gt, colour + depth per frame
  for (const auto& [name, bytes] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    EXPECT_TRUE(bytes == b.at(name)) << name << " differs";
  }
  c.seed = 7;
  GenerateRow(c, dir / "c", false);
  const auto other = ReadTree(dir / "c");
  EXPECT_NE(other.at("front/color/000003.png"), a.at("front/color/000003.png"));
}

TEST(SynthGenerator, RefusesNonEmptyOutputUnlessOverwrite) {
  test::TempDir dir("synth_ow");
  const std::string out = dir / "row";
  fs::create_directories(out);
  std::ofstream(out + "/keep.txt") << "x";
  try {
    GenerateRow(MiniConfig(), out, false);
    ADD_FAILURE() << "overwrote a non-empty folder";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(out), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::exists(out + "/keep.txt"));
  GenerateRow(MiniConfig(), out, true);
  EXPECT_FALSE(fs::exists(out + "/keep.txt"));
  EXPECT_TRUE(fs::exists(out + "/rig.json"));
}

// The loop trajectory (front then back in one walk, the paper's ORB-SLAM2
// experiment): one continuous sequence split at the row end, stems numbered
// on across the sides, no jump between the last front and first back pose.
TEST(SynthGenerator, LoopIsOneContinuousSequence) {
  test::TempDir dir("treemorph_synth_loop");
  SynthConfig c = MiniConfig();
  c.capture.high_pass = false;
  c.capture.loop = true;
  c.capture.frames_per_side = 12;
  GenerateRow(c, dir / "row", false);
  const RowDataset row = RowDataset::Load(dir / "row");
  const auto& front = row.frames(Side::kFront);
  const auto& back = row.frames(Side::kBack);
  ASSERT_FALSE(front.empty());
  ASSERT_FALSE(back.empty());
  EXPECT_EQ(std::stoi(back.front().stem), std::stoi(front.back().stem) + 1);
  const GroundTruth& gt = *row.ground_truth();
  const auto& cf = gt.cameras.at("front");
  const auto& cb = gt.cameras.at("back");
  // Largest step between consecutive frames within the walk ...
  double max_step = 0;
  std::vector<Eigen::Vector3d> centres;
  for (const auto& cam : cf) centres.push_back(cam.world_from_camera.translation);
  for (const auto& cam : cb) centres.push_back(cam.world_from_camera.translation);
  for (size_t i = 1; i < centres.size(); ++i) {
    max_step = std::max(max_step, (centres[i] - centres[i - 1]).norm());
  }
  // ... is a walking step (frames at 5 fps, well under a metre), so the turn
  // at the row end from +y to -y is walked, not jumped.
  EXPECT_LT(max_step, 0.6);
  EXPECT_GT(cf.front().world_from_camera.translation.y(), 0.5);
  EXPECT_LT(cb.back().world_from_camera.translation.y(), -0.5);
}

// Region of interest: the end trees are in the scene (ground truth, marked
// not captured), no annotation names them and the walk stays within the
// captured trees (the hidden ones may show at the edges of the first and last
// frames, as in a real capture of a middle section).
TEST(SynthGenerator, RegionOfInterestHidesTheRowEnds) {
  test::TempDir dir("treemorph_synth_roi");
  SynthConfig c = MiniConfig();
  c.scene.num_trees = 5;
  c.capture.roi_hidden_trees = 1;
  c.capture.frames_per_side = 10;
  GenerateRow(c, dir / "row", false);
  const RowDataset row = RowDataset::Load(dir / "row");
  const GroundTruth& gt = *row.ground_truth();
  ASSERT_EQ(gt.trees.size(), 5u);
  std::set<std::string> hidden;
  for (const GroundTruthTree& t : gt.trees) {
    if (t.extra_json.find("\"captured\": false") != std::string::npos ||
        t.extra_json.find("\"captured\":false") != std::string::npos) {
      hidden.insert(t.id);
    }
  }
  ASSERT_EQ(hidden.size(), 2u);
  EXPECT_TRUE(hidden.count(gt.trees.front().id));
  EXPECT_TRUE(hidden.count(gt.trees.back().id));
  for (Side side : {Side::kFront, Side::kBack}) {
    for (const Frame& f : row.frames(side)) {
      const auto a = row.ReadAnnotation(f);
      if (!a) continue;
      for (const auto& shape : a->shapes) {
        const std::string id = shape.label.substr(shape.label.find(':') + 1);
        EXPECT_FALSE(hidden.count(id)) << shape.label << " in " << f.stem;
      }
    }
  }
  // No camera centre beyond the captured trees along the row (0.3 m margin
  // plus the hand-held wobble).
  const double x_first = gt.trees[1].trunk->base.x();
  const double x_last = gt.trees[3].trunk->base.x();
  for (const auto& [side, cams] : gt.cameras) {
    for (const auto& cam : cams) {
      const double x = cam.world_from_camera.translation.x();
      EXPECT_GT(x, x_first - 0.5) << side << " " << cam.frame;
      EXPECT_LT(x, x_last + 0.5) << side << " " << cam.frame;
    }
  }
}

// One-sided coverage with stakes: the front leaves out the last tree, the
// back the first; each side walks only its stretch, with frames in
// proportion to its length; a tree outside a side's stretch has no
// annotation on that side and "captured_<side>": false (still "captured":
// true, the other side has it); the stakes are in the ground truth and no
// trunk polygon is drawn where a stake stands in front of the trunk band.
TEST(SynthGenerator, OneSidedCoverageWithStakes) {
  test::TempDir dir("treemorph_synth_one_sided");
  SynthConfig c = PresetConfig("tiny");
  c.seed = 2;  // all four stakes across the row: two on each side
  c.scene.stake_probability = 1;
  c.capture.front_skip_end_trees = 1;
  c.capture.back_skip_start_trees = 1;
  GenerateRow(c, dir / "row", false);
  const Scene scene = BuildScene(c);
  ASSERT_EQ(scene.trees.size(), 4u);
  ASSERT_EQ(scene.stakes.size(), 4u);
  const RowDataset row = RowDataset::Load(dir / "row");
  const GroundTruth& gt = *row.ground_truth();

  // Frames: the full walk is from 0.5 m (tiny's start margin) before T-01 to
  // 0.5 m after T-04; the front stops 0.3 m after T-03, the back starts
  // 0.3 m before T-02.
  auto x = [&](int i) { return scene.trees[i].axis_ground_point.x(); };
  const double full = x(3) + 0.5 - (x(0) - 0.5);
  const int n = c.capture.frames_per_side;
  const int front_frames =
      static_cast<int>(std::lround(n * (x(2) + 0.3 - (x(0) - 0.5)) / full));
  const int back_frames =
      static_cast<int>(std::lround(n * (x(3) + 0.5 - (x(1) - 0.3)) / full));
  EXPECT_LT(front_frames, n);
  EXPECT_EQ(static_cast<int>(row.frames(Side::kFront).size()), front_frames);
  EXPECT_EQ(static_cast<int>(row.frames(Side::kBack).size()), back_frames);
  for (const auto& cam : gt.cameras.at("front")) {
    EXPECT_LT(cam.world_from_camera.translation.x(), x(2) + 0.3 + 0.05);
    EXPECT_GT(cam.world_from_camera.translation.x(), x(0) - 0.5 - 0.05);
  }
  for (const auto& cam : gt.cameras.at("back")) {
    EXPECT_GT(cam.world_from_camera.translation.x(), x(1) - 0.3 - 0.05);
    EXPECT_LT(cam.world_from_camera.translation.x(), x(3) + 0.5 + 0.05);
  }

  // Ground truth flags.
  std::ifstream in(dir / "row" + "/ground_truth.json");
  std::stringstream ss;
  ss << in.rdbuf();
  const nlohmann::json j = nlohmann::json::parse(ss.str());
  ASSERT_EQ(j["trees"].size(), 4u);
  std::map<std::string, std::pair<bool, bool>> captured;
  for (size_t i = 0; i < 4; ++i) {
    const nlohmann::json& synth = j["trees"][i]["synth"];
    const std::string id = j["trees"][i]["id"];
    EXPECT_TRUE(synth["captured"].get<bool>()) << id;
    captured[id] = {synth["captured_front"].get<bool>(),
                    synth["captured_back"].get<bool>()};
  }
  EXPECT_EQ(captured["T-01"], std::make_pair(true, false));
  EXPECT_EQ(captured["T-02"], std::make_pair(true, true));
  EXPECT_EQ(captured["T-03"], std::make_pair(true, true));
  EXPECT_EQ(captured["T-04"], std::make_pair(false, true));

  // Stakes in the ground truth, as in the scene.
  const nlohmann::json& stakes = j["synth"]["stakes"];
  ASSERT_EQ(stakes.size(), scene.stakes.size());
  for (size_t i = 0; i < stakes.size(); ++i) {
    const Stake& k = scene.stakes[i];
    EXPECT_EQ(stakes[i]["tree"], scene.trees[k.tree].id);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(stakes[i]["base"][a].get<double>(), k.base[a], 1e-9);
      EXPECT_NEAR(stakes[i]["top"][a].get<double>(), k.Top()[a], 1e-9);
    }
    EXPECT_NEAR(stakes[i]["diameter_m"].get<double>(), 2 * k.radius, 1e-12);
    EXPECT_NEAR(stakes[i]["clearance_m"].get<double>(), k.clearance, 1e-12);
  }
  EXPECT_EQ(j["synth"]["poles"].size(), scene.poles.size());

  // Annotations per side: none for a tree that side did not capture; the
  // others have trunk polygons, none hidden by a stake in front (which
  // happens in other frames: the check is not empty).
  const CameraIntrinsics& K = row.rig().color;
  // Whether, seen from `pose`, a stake's axis at the trunk's measurement
  // height is in front of the trunk band, between its silhouettes.
  auto stake_in_front = [&](const Rigid3d& pose, const Tree& tree) {
    const Eigen::Vector3d pm = tree.AxisPoint(tree.measurement_height_m);
    Eigen::Vector3d l, r;
    Eigen::Vector2d ul, ur, um;
    if (!TrunkSilhouette(pose.translation, pm, tree.axis,
                         tree.RadiusAt(tree.measurement_height_m), &l, &r) ||
        !ProjectWorldPoint(K, pose, l, &ul) ||
        !ProjectWorldPoint(K, pose, r, &ur) ||
        !ProjectWorldPoint(K, pose, pm, &um) || um.x() < 0 ||
        um.x() > K.width - 1) {
      return false;
    }
    for (const Stake& k : scene.stakes) {
      const Eigen::Vector3d ps =
          k.base + (pm.z() - k.base.z()) / k.axis.z() * k.axis;
      if ((ps - pose.translation).norm() >= (pm - pose.translation).norm()) {
        continue;  // behind the trunk
      }
      if (!ProjectWorldPoint(K, pose, ps, &um)) continue;
      if (um.x() > std::min(ul.x(), ur.x()) &&
          um.x() < std::max(ul.x(), ur.x())) {
        return true;
      }
    }
    return false;
  };
  int hidden_views = 0;
  for (Side side : {Side::kFront, Side::kBack}) {
    const bool front = side == Side::kFront;
    std::map<std::string, int> shapes;
    const auto& frames = row.frames(side);
    const auto& cams = gt.cameras.at(SideName(side));
    for (size_t fi = 0; fi < frames.size(); ++fi) {
      const Rigid3d& pose = cams[fi].world_from_camera;
      for (const Tree& t : scene.trees) hidden_views += stake_in_front(pose, t);
      const auto a = row.ReadAnnotation(frames[fi]);
      if (!a) continue;
      for (const LabelMeShape& s : a->shapes) {
        ++shapes[s.tree_id];
        if (s.kind != AnnotationKind::kTrunk) continue;
        const Tree* tree = nullptr;
        for (const Tree& t : scene.trees) {
          if (t.id == s.tree_id) tree = &t;
        }
        ASSERT_NE(tree, nullptr);
        EXPECT_FALSE(stake_in_front(pose, *tree))
            << SideName(side) << " " << frames[fi].stem << " " << s.tree_id
            << ": a stake stands in front of the annotated trunk band";
      }
    }
    EXPECT_EQ(shapes.count(front ? "T-04" : "T-01"), 0u) << SideName(side);
    for (const std::string id : {"T-02", "T-03", front ? "T-01" : "T-04"}) {
      EXPECT_GE(shapes[id], 1) << SideName(side) << " " << id;
    }
  }
  EXPECT_GT(hidden_views, 0);
}

TEST(SynthGenerator, BadConfigRejected) {
  test::TempDir dir("synth_bad");
  SynthConfig c = MiniConfig();
  c.capture.fps = -1;
  EXPECT_THROW(GenerateRow(c, dir / "row", false), std::invalid_argument);
  EXPECT_FALSE(fs::exists(dir / "row"));
}

TEST(SynthGenerator, TruthCloudsHoldTheGeometryBehindTheGroundTruth) {
  test::TempDir dir("synth_truth_clouds");
  const SynthConfig c = MiniConfig();
  const Scene scene = BuildScene(c);
  ASSERT_EQ(WriteTruthClouds(c, dir / "clouds"),
            static_cast<int>(scene.trees.size()));
  for (const Tree& tree : scene.trees) {
    const std::string path = dir / "clouds" + "/" + tree.id + ".ply";
    std::ifstream in(path, std::ios::binary);
    ASSERT_TRUE(in) << path;
    std::string line;
    size_t n = 0;
    while (std::getline(in, line) && line != "end_header") {
      if (line.rfind("element vertex ", 0) == 0) n = std::stoul(line.substr(15));
    }
    ASSERT_GT(n, 0u);
    std::vector<Eigen::Vector3d> foliage;
    double top = -1e9;
    for (size_t i = 0; i < n; ++i) {
      float xyz[3];
      uint8_t part = 0;
      in.read(reinterpret_cast<char*>(xyz), 12);
      in.read(reinterpret_cast<char*>(&part), 1);
      ASSERT_TRUE(in) << path << ": truncated at vertex " << i;
      const Eigen::Vector3d p(xyz[0], xyz[1], xyz[2]);
      ASSERT_GE(part, static_cast<uint8_t>(Part::kTrunk));
      ASSERT_LE(part, static_cast<uint8_t>(Part::kFoliage));
      if (part == static_cast<uint8_t>(Part::kFoliage)) foliage.push_back(p);
      top = std::max(top, tree.local_ground.SignedDistance(p));
    }
    // The ground truth's hull and height come from exactly these vertices
    // (float storage: relative 1e-5).
    EXPECT_NEAR(ComputeConvexHull(foliage).volume, tree.convex_hull_volume_m3,
                1e-4 * tree.convex_hull_volume_m3)
        << tree.id;
    EXPECT_NEAR(top, tree.height_m, 1e-5) << tree.id;
  }
}

TEST(SynthGenerator, TruthCloudsIntoAFileIsAnInputErrorNamingIt) {
  test::TempDir dir("synth_truth_bad");
  const std::string file = dir / "not_a_folder";
  std::ofstream(file) << "x";
  try {
    WriteTruthClouds(MiniConfig(), file);
    FAIL() << "no error for " << file;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
  }
}

// Distance along the ray c + t d (|d| = 1) to the tapered trunk surface.
bool RayTrunk(const Tree& tree, const Eigen::Vector3d& c,
              const Eigen::Vector3d& d, double* t_hit) {
  double r = tree.RadiusAt(tree.measurement_height_m);
  double t = 0;
  for (int it = 0; it < 6; ++it) {
    const Eigen::Vector3d w = c - tree.base;
    const Eigen::Vector3d dp = d - d.dot(tree.axis) * tree.axis;
    const Eigen::Vector3d wp = w - w.dot(tree.axis) * tree.axis;
    const double a = dp.squaredNorm(), b = 2 * dp.dot(wp),
                 cc = wp.squaredNorm() - r * r;
    const double disc = b * b - 4 * a * cc;
    if (disc < 0) return false;
    t = (-b - std::sqrt(disc)) / (2 * a);
    const double s = (c + t * d - tree.base).dot(tree.axis);
    r = tree.RadiusAt(s);
  }
  *t_hit = t;
  return true;
}

bool InsidePolygon(const std::vector<Eigen::Vector2d>& poly,
                   const Eigen::Vector2d& p) {
  bool in = false;
  for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    if ((poly[i].y() > p.y()) != (poly[j].y() > p.y()) &&
        p.x() < (poly[j].x() - poly[i].x()) * (p.y() - poly[i].y()) /
                        (poly[j].y() - poly[i].y()) +
                    poly[i].x()) {
      in = !in;
    }
  }
  return in;
}

class TinyRow : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("synth_tiny");
    config_ = new SynthConfig(PresetConfig("tiny"));
    report_ = new GenerateReport(GenerateRow(*config_, *dir_ / "row", false));
  }
  static void TearDownTestSuite() {
    delete report_;
    delete config_;
    delete dir_;
  }
  static test::TempDir* dir_;
  static SynthConfig* config_;
  static GenerateReport* report_;
};
test::TempDir* TinyRow::dir_ = nullptr;
SynthConfig* TinyRow::config_ = nullptr;
GenerateReport* TinyRow::report_ = nullptr;

TEST_F(TinyRow, LoadsAsARowDatasetWithAnnotationsOnBothSides) {
  const RowDataset row = RowDataset::Load(*dir_ / "row");
  EXPECT_EQ(static_cast<int>(row.frames(Side::kFront).size()),
            config_->capture.frames_per_side);
  EXPECT_EQ(static_cast<int>(row.frames(Side::kBack).size()),
            config_->capture.frames_per_side);
  ASSERT_TRUE(row.ground_truth().has_value());
  const GroundTruth& gt = *row.ground_truth();
  EXPECT_EQ(gt.trees.size(), 4u);
  EXPECT_EQ(gt.cameras.at("front").size(), row.frames(Side::kFront).size());
  EXPECT_TRUE(row.rig().has_ir);
  ASSERT_TRUE(row.rig().stereo_baseline_m.has_value());
  for (Side side : {Side::kFront, Side::kBack}) {
    std::map<std::string, int> trunk, ground;
    for (const Frame& f : row.frames(side)) {
      const auto ann = row.ReadAnnotation(f);
      if (!ann) continue;
      for (const LabelMeShape& s : ann->shapes) {
        if (s.kind == AnnotationKind::kTrunk) {
          ++trunk[s.tree_id];
          EXPECT_GE(s.points.size(), 4u);
          EXPECT_LE(s.points.size(), 8u);
        }
        if (s.kind == AnnotationKind::kGround) ++ground[s.tree_id];
      }
    }
    for (const GroundTruthTree& t : gt.trees) {
      EXPECT_GE(trunk[t.id], 3) << SideName(side) << " " << t.id;
      EXPECT_LE(trunk[t.id], 4) << SideName(side) << " " << t.id;
      EXPECT_GE(ground[t.id], 1) << SideName(side) << " " << t.id;
      EXPECT_LE(ground[t.id], 2) << SideName(side) << " " << t.id;
    }
  }
  // Colour has texture (not flat) and depth has measurements.
  const Frame& f = row.frames(Side::kFront)[10];
  cv::Mat color = row.ReadColor(f);
  cv::Scalar mean, sd;
  cv::meanStdDev(color, mean, sd);
  EXPECT_GT(sd[1], 15);
  cv::Mat depth = row.ReadDepthMetres(f);
  EXPECT_GT(cv::countNonZero(depth), depth.total() / 3);
}

// GT axes project into the trunk polygons, the polygons hold both trunk
// silhouettes, and depth inside the band matches the GT trunk surface
// within the stereo noise model.
TEST_F(TinyRow, GroundTruthIsConsistentWithPixels) {
  const RowDataset row = RowDataset::Load(*dir_ / "row");
  const GroundTruth& gt = *row.ground_truth();
  const Scene scene = BuildScene(*config_);
  const CameraIntrinsics& K = row.rig().color;
  int polygons = 0;
  std::vector<double> normalised_errors;
  for (Side side : {Side::kFront, Side::kBack}) {
    const auto& cams = gt.cameras.at(SideName(side));
    const auto& frames = row.frames(side);
    for (size_t fi = 0; fi < frames.size(); ++fi) {
      const auto ann = row.ReadAnnotation(frames[fi]);
      if (!ann) continue;
      ASSERT_EQ(cams[fi].frame, frames[fi].stem);
      const Rigid3d& pose = cams[fi].world_from_camera;
      cv::Mat depth;
      for (const LabelMeShape& s : ann->shapes) {
        if (s.kind != AnnotationKind::kTrunk) continue;
        ++polygons;
        const GroundTruthTree* g = gt.FindTree(s.tree_id);
        ASSERT_NE(g, nullptr);
        const Tree* tree = nullptr;
        for (const Tree& t : scene.trees) {
          if (t.id == s.tree_id) tree = &t;
        }
        ASSERT_NE(tree, nullptr);
        EXPECT_LT((tree->base - g->trunk->base).norm(), 1e-9);
        const double h = *g->trunk->measurement_height_m;
        const Eigen::Vector3d axis_point = g->trunk->base + h * g->trunk->axis;
        Eigen::Vector2d uv;
        ASSERT_TRUE(ProjectWorldPoint(K, pose, axis_point, &uv));
        EXPECT_TRUE(InsidePolygon(s.points, uv))
            << frames[fi].stem << " " << s.tree_id;
        // Both silhouette lines at the measurement height are inside.
        Eigen::Vector3d l, r;
        ASSERT_TRUE(TrunkSilhouette(pose.translation, axis_point,
                                    g->trunk->axis, 0.5 * *g->trunk->diameter_m,
                                    &l, &r));
        Eigen::Vector2d ul, ur;
        ASSERT_TRUE(ProjectWorldPoint(K, pose, l, &ul));
        ASSERT_TRUE(ProjectWorldPoint(K, pose, r, &ur));
        EXPECT_TRUE(InsidePolygon(s.points, ul));
        EXPECT_TRUE(InsidePolygon(s.points, ur));
        // The polygon is a drawn band, not much wider than the trunk.
        double minx = 1e9, maxx = -1e9;
        for (const auto& p : s.points) {
          minx = std::min(minx, p.x());
          maxx = std::max(maxx, p.x());
        }
        EXPECT_LT((maxx - minx) - std::abs(ur.x() - ul.x()), 20);
        // Depth in the inner half of the trunk band.
        if (depth.empty()) depth = row.ReadDepthMetres(frames[fi]);
        const double u0 = std::min(ul.x(), ur.x()),
                     u1 = std::max(ul.x(), ur.x());
        const double w = u1 - u0;
        for (int v = static_cast<int>(uv.y()) - 3;
             v <= static_cast<int>(uv.y()) + 3; ++v) {
          for (int u = static_cast<int>(std::ceil(u0 + 0.25 * w));
               u <= static_cast<int>(std::floor(u1 - 0.25 * w)); ++u) {
            const float z = depth.at<float>(v, u);
            if (z <= 0) continue;
            const Eigen::Vector3d ray_c =
                BackProjectDepthPixel(K, Eigen::Vector2d(u, v), 1.0);
            const Eigen::Vector3d d =
                (pose.RotationMatrix() * ray_c).normalized();
            double t;
            if (!RayTrunk(*tree, pose.translation, d, &t)) continue;
            const double z_true = t / ray_c.norm();
            const double sigma =
                std::hypot(StereoDepthSigma(z_true, config_->sensor,
                                            row.rig().ir.params[0]),
                           config_->sensor.depth_scale / std::sqrt(12.0));
            normalised_errors.push_back((z - z_true) / sigma);
          }
        }
      }
    }
  }
  EXPECT_GE(polygons, 4 * 2 * 3);
  ASSERT_GT(normalised_errors.size(), 200u);
  std::vector<double> abs_err;
  double mean = 0;
  for (double e : normalised_errors) {
    abs_err.push_back(std::abs(e));
    mean += e;
  }
  mean /= normalised_errors.size();
  std::sort(abs_err.begin(), abs_err.end());
  const double median = abs_err[abs_err.size() / 2];
  // For N(0, 1) the median of |e| is 0.674; allow for the few flying pixels
  // and the polygonal trunk (< 0.1 mm).
  EXPECT_LT(median, 1.0);
  EXPECT_GT(median, 0.4);  // the noise is really there
  EXPECT_LT(std::abs(mean), 0.3);
}

TEST_F(TinyRow, NoiseFreeDepthIsExactUpToQuantisation) {
  SynthConfig c = *config_;
  ApplyNoiseLevel("none", &c);
  c.capture.frames_per_side = 12;
  test::TempDir dir("synth_clean");
  GenerateRow(c, dir / "row", false);
  const RowDataset row = RowDataset::Load(dir / "row");
  const Scene scene = BuildScene(c);
  const GroundTruth& gt = *row.ground_truth();
  const CameraIntrinsics& K = row.rig().color;
  int checked = 0;
  for (size_t fi = 0; fi < row.frames(Side::kFront).size(); ++fi) {
    const Frame& f = row.frames(Side::kFront)[fi];
    const Rigid3d& pose = gt.cameras.at("front")[fi].world_from_camera;
    cv::Mat depth = row.ReadDepthMetres(f);
    for (const Tree& tree : scene.trees) {
      const Eigen::Vector3d p = tree.AxisPoint(tree.measurement_height_m);
      Eigen::Vector2d uv;
      if (!ProjectWorldPoint(K, pose, p, &uv)) continue;
      const int u = static_cast<int>(std::lround(uv.x())),
                v = static_cast<int>(std::lround(uv.y()));
      if (u < 1 || v < 1 || u >= K.width - 1 || v >= K.height - 1) continue;
      const float z = depth.at<float>(v, u);
      if (z <= 0) continue;
      const Eigen::Vector3d ray_c =
          BackProjectDepthPixel(K, Eigen::Vector2d(u, v), 1.0);
      double t;
      if (!RayTrunk(tree, pose.translation,
                    (pose.RotationMatrix() * ray_c).normalized(), &t))
        continue;
      const double z_true = t / ray_c.norm();
      if (std::abs(z - z_true) > 0.05)
        continue;  // occluded by a weed or a leaf
      // Quantisation (0.5 mm) + supersample averaging over a curved surface.
      EXPECT_NEAR(z, z_true, 0.0008) << f.stem << " " << tree.id;
      ++checked;
    }
  }
  EXPECT_GE(checked, 10);
}

}  // namespace
}  // namespace treemorph::synth
