#include "semantic/trunk_proposals.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <set>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/labelme.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;

// A row seen from one side: flat ground z = 0, vertical trunks on the line
// y = 0, optionally a box (a leaf cluster) in front of one trunk; cameras
// on the line y = -1.2 at 0.9 m, looking +y, pitched down 30 degrees
// (OpenCV camera: x right, y down, z forward), 640 x 480, f = 525.
struct TestTree {
  std::string id;
  double x, r;
};
constexpr double kTreeHeight = 1.2;
constexpr double kCameraY = -1.2, kCameraZ = 0.9, kPitchDeg = 30.0;
constexpr double kStartX = -1.0, kStepX = 0.02;
constexpr int kNumFrames = 201;  // x = -1.0 .. 3.0

const std::vector<TestTree>& Trees() {
  static const std::vector<TestTree> t = {{"T-01", 0.0, 0.025},
                                          {"T-02", 0.8, 0.035},
                                          {"T-03", 1.6, 0.045},
                                          // Right of the last camera: its
                                          // band is cut by the image edge.
                                          {"T-04", 3.79, 0.03}};
  return t;
}

CameraIntrinsics Camera() {
  CameraIntrinsics c;
  c.model = CameraModelId::kPinhole;
  c.width = 640;
  c.height = 480;
  c.params = {525.0, 525.0, 319.5, 239.5};
  return c;
}

double CameraX(size_t k) { return kStartX + kStepX * static_cast<double>(k); }

Rigid3d Pose(double x) {
  const double p = kPitchDeg * M_PI / 180;
  const Vec3 f(0, std::cos(p), -std::sin(p));
  const Vec3 right = f.cross(Vec3::UnitZ()).normalized();
  const Vec3 down = f.cross(right).normalized();
  Eigen::Matrix3d R;
  R.col(0) = right;
  R.col(1) = down;
  R.col(2) = f;
  return Rigid3d(R, Vec3(x, kCameraY, kCameraZ));
}

struct Box {
  Vec3 lo, hi;
};
// Occluder in front of T-02's band, seen from cameras near x = 0.8.
const Box kLeaves{Vec3(0.74, -0.51, 0.49), Vec3(0.86, -0.49, 0.61)};

enum : int { kNothing = -1, kGround = 0, kBoxId = 100 };  // trees 1..n

struct Scene {
  bool with_box = false;

  // Nearest hit of o + s d (s > 0) and the id of the surface hit.
  bool Intersect(const Vec3& o, const Vec3& d, double* s_out, int* id) const {
    double best = std::numeric_limits<double>::infinity();
    int best_id = kNothing;
    if (d.z() < 0) {
      const double s = -o.z() / d.z();
      if (s > 0) best = s, best_id = kGround;
    }
    for (size_t i = 0; i < Trees().size(); ++i) {
      const TestTree& t = Trees()[i];
      const double ox = o.x() - t.x, oy = o.y();
      const double a = d.x() * d.x() + d.y() * d.y();
      const double b = 2 * (ox * d.x() + oy * d.y());
      const double c = ox * ox + oy * oy - t.r * t.r;
      const double disc = b * b - 4 * a * c;
      if (a <= 0 || disc < 0) continue;
      for (const double s : {(-b - std::sqrt(disc)) / (2 * a),
                             (-b + std::sqrt(disc)) / (2 * a)}) {
        const double z = o.z() + s * d.z();
        if (s > 0 && z >= 0 && z <= kTreeHeight) {
          if (s < best) best = s, best_id = static_cast<int>(i) + 1;
          break;
        }
      }
    }
    if (with_box) {
      double t0 = 0, t1 = std::numeric_limits<double>::infinity();
      bool hit = true;
      for (int k = 0; k < 3 && hit; ++k) {
        if (std::abs(d[k]) < 1e-15) {
          hit = o[k] >= kLeaves.lo[k] && o[k] <= kLeaves.hi[k];
          continue;
        }
        double a = (kLeaves.lo[k] - o[k]) / d[k];
        double b = (kLeaves.hi[k] - o[k]) / d[k];
        if (a > b) std::swap(a, b);
        t0 = std::max(t0, a);
        t1 = std::min(t1, b);
        hit = t0 <= t1;
      }
      if (hit && t0 > 0 && t0 < best) best = t0, best_id = kBoxId;
    }
    if (best_id == kNothing) return false;
    *s_out = best;
    *id = best_id;
    return true;
  }

  // Depth (z along the optical axis) with N(0, 4 mm) noise and 1% of the
  // pixels missing, and the id of the surface at each pixel.
  void Render(const Rigid3d& pose, uint32_t seed, cv::Mat* depth,
              cv::Mat* ids = nullptr) const {
    const CameraIntrinsics cam = Camera();
    *depth = cv::Mat(cam.height, cam.width, CV_32F, cv::Scalar(0));
    if (ids) *ids = cv::Mat(cam.height, cam.width, CV_32S, cv::Scalar(-1));
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.0f, 0.004f);
    std::uniform_real_distribution<float> u(0, 1);
    const Eigen::Matrix3d R = pose.RotationMatrix();
    for (int v = 0; v < cam.height; ++v) {
      for (int x = 0; x < cam.width; ++x) {
        const Vec3 d = R * Vec3((x - cam.params[2]) / cam.params[0],
                                (v - cam.params[3]) / cam.params[1], 1.0);
        double s;
        int id;
        const float n = noise(rng);
        const bool drop = u(rng) < 0.01f;
        if (!Intersect(pose.translation, d, &s, &id)) continue;
        if (ids) ids->at<int>(v, x) = id;
        if (!drop) depth->at<float>(v, x) = static_cast<float>(s) + n;
      }
    }
  }
};

std::vector<DetectedTrunk> Detected() {
  std::vector<DetectedTrunk> out;
  for (const TestTree& t : Trees()) {
    DetectedTrunk d;
    d.tree_id = t.id;
    d.base = Vec3(t.x, 0, 0);
    d.axis = Vec3::UnitZ();
    d.radius_m = t.r;
    d.ground_normal = Vec3::UnitZ();
    out.push_back(d);
  }
  return out;
}

std::string Stem(size_t k) {
  char buf[24];
  std::snprintf(buf, sizeof(buf), "%06zu", k);
  return buf;
}

// Frames 50 and 51 are unposed (never read).
std::vector<ProposalFrame> Frames() {
  std::vector<ProposalFrame> frames(kNumFrames);
  for (size_t k = 0; k < frames.size(); ++k) {
    frames[k].stem = Stem(k);
    if (k != 50 && k != 51) frames[k].world_from_camera = Pose(CameraX(k));
  }
  return frames;
}

struct ProposalRun {
  std::vector<ProposalFrame> frames;
  TrunkProposalResult result;
  std::map<size_t, int> loads;  // frame -> load_depth calls
};

ProposalRun Propose(bool with_box, const TrunkProposalOptions& options = {}) {
  ProposalRun run;
  run.frames = Frames();
  Scene scene;
  scene.with_box = with_box;
  run.result = ProposeTrunkAnnotations(
      Camera(), run.frames,
      [&](size_t k) {
        ++run.loads[k];
        cv::Mat depth;
        scene.Render(Pose(CameraX(k)), static_cast<uint32_t>(k + 1), &depth);
        return depth;
      },
      Detected(), options);
  return run;
}

const ProposalRun& OpenRun() {
  static const ProposalRun run = Propose(false);
  return run;
}
const ProposalRun& OccludedRun() {
  static const ProposalRun run = Propose(true);
  return run;
}

const TrunkProposalResult::TreeReport& Report(const ProposalRun& run,
                                              const std::string& id) {
  for (const auto& t : run.result.trees) {
    if (t.tree_id == id) return t;
  }
  throw std::runtime_error("no report for " + id);
}

size_t FrameOf(const std::string& stem) { return std::stoul(stem); }

Vec2 Pixel(const Rigid3d& pose, const Vec3& x) {
  const Vec3 c = pose.Inverse() * x;
  return Vec2(525.0 * c.x() / c.z() + 319.5, 525.0 * c.y() / c.z() + 239.5);
}

// The true limb pixels of a tree's band edge at height z, left then right
// in the image: tangent points of the circle from the camera's centre (an
// independent formulation: at angle +-acos(r / d) from the direction to the
// camera).
std::array<Vec2, 2> TrueLimbs(const TestTree& t, const Rigid3d& pose,
                              double z) {
  const Vec2 w(pose.translation.x() - t.x, pose.translation.y());
  const double d = w.norm(), theta = std::atan2(w.y(), w.x());
  const double alpha = std::acos(t.r / d);
  std::array<Vec2, 2> p;
  for (int k = 0; k < 2; ++k) {
    const double a = theta + (k == 0 ? alpha : -alpha);
    p[k] = Pixel(pose, Vec3(t.x + t.r * std::cos(a), t.r * std::sin(a), z));
  }
  if (p[0].x() > p[1].x()) std::swap(p[0], p[1]);
  return p;
}

bool InsidePolygon(const std::vector<Vec2>& poly, const Vec2& p) {
  int sign = 0;
  for (size_t i = 0; i < poly.size(); ++i) {
    const Vec2 a = poly[i], b = poly[(i + 1) % poly.size()];
    const double cr = (b - a).x() * (p - a).y() - (b - a).y() * (p - a).x();
    if (std::abs(cr) < 1e-9) continue;
    const int s = cr > 0 ? 1 : -1;
    if (sign == 0) sign = s;
    if (s != sign) return false;
  }
  return true;
}

// Shapes of a run: (tree id, frame) -> shape.
std::map<std::pair<std::string, size_t>, const LabelMeShape*> ShapesOf(
    const ProposalRun& run, AnnotationKind kind) {
  std::map<std::pair<std::string, size_t>, const LabelMeShape*> out;
  for (const auto& [f, file] : run.result.files) {
    for (const LabelMeShape& s : file.shapes) {
      if (s.kind == kind) out[{s.tree_id, f}] = &s;
    }
  }
  return out;
}

TEST(TrunkProposals, EachVisibleTreeGetsFourSpreadFramesAndTwoGrounds) {
  const ProposalRun& run = OpenRun();
  const TrunkProposalOptions options;
  ASSERT_EQ(run.result.trees.size(), 4u);
  for (const std::string id : {"T-01", "T-02", "T-03"}) {
    const auto& r = Report(run, id);
    SCOPED_TRACE(id);
    EXPECT_EQ(r.status, "ok");
    ASSERT_EQ(r.trunk_stems.size(), 4u);
    EXPECT_EQ(r.ground_stems.size(), 2u);
    EXPECT_GT(r.candidate_frames, 20);
    for (size_t i = 0; i < r.trunk_stems.size(); ++i) {
      const size_t fi = FrameOf(r.trunk_stems[i]);
      EXPECT_NE(fi, 50u);
      EXPECT_NE(fi, 51u);
      for (size_t j = 0; j < i; ++j) {
        const size_t fj = FrameOf(r.trunk_stems[j]);
        EXPECT_GE(fi - fj, 2u);  // sorted by frame
        // Viewing directions from the band centre at least 4 degrees apart.
        const TestTree& t =
            *std::find_if(Trees().begin(), Trees().end(),
                          [&](const TestTree& x) { return x.id == id; });
        const Vec3 p(t.x, 0, options.measurement_height_m);
        const Vec3 a = (Pose(CameraX(fi)).translation - p).normalized();
        const Vec3 b = (Pose(CameraX(fj)).translation - p).normalized();
        EXPECT_GE(std::acos(std::min(1.0, a.dot(b))) * 180 / M_PI, 4.0 - 1e-9);
      }
    }
    const size_t g0 = FrameOf(r.ground_stems[0]);
    const size_t g1 = FrameOf(r.ground_stems[1]);
    EXPECT_GE(g1 - g0, 3u);
  }
  // T-02 (x = 0.8) is straight ahead of frame 90: the most central frame.
  const auto& t2 = Report(run, "T-02").trunk_stems;
  EXPECT_NE(std::find(t2.begin(), t2.end(), "000090"), t2.end());
  const auto& g2 = Report(run, "T-02").ground_stems;
  EXPECT_NE(std::find(g2.begin(), g2.end(), "000090"), g2.end());
}

TEST(TrunkProposals, TreeCutByTheImageEdgeIsNotVisible) {
  for (const double centre_fraction : {0.75, 1.0}) {
    TrunkProposalOptions options;
    options.max_center_offset_fraction = centre_fraction;
    const ProposalRun run =
        centre_fraction == 0.75 ? OpenRun() : Propose(false, options);
    const auto& r = Report(run, "T-04");
    EXPECT_EQ(r.status, "not_visible");
    EXPECT_EQ(r.candidate_frames, 0);
    EXPECT_TRUE(r.trunk_stems.empty());
    EXPECT_TRUE(r.ground_stems.empty());
    for (const auto& [f, file] : run.result.files) {
      for (const LabelMeShape& s : file.shapes) EXPECT_NE(s.tree_id, "T-04");
    }
  }
}

TEST(TrunkProposals, PolygonsCoverTheTrueBandWithTheMargin) {
  const ProposalRun& run = OpenRun();
  const TrunkProposalOptions options;
  const double z0 = options.measurement_height_m - options.band_half_height_m;
  const double z1 = options.measurement_height_m + options.band_half_height_m;
  const auto shapes = ShapesOf(run, AnnotationKind::kTrunk);
  EXPECT_EQ(shapes.size(), 12u);
  for (const auto& [key, s] : shapes) {
    SCOPED_TRACE(key.first + " frame " + std::to_string(key.second));
    EXPECT_EQ(s->label, "trunk:" + key.first);
    EXPECT_EQ(s->shape_type, "polygon");
    EXPECT_FALSE(s->is_proposal);
    ASSERT_EQ(s->points.size(), 4u);
    const auto& p =
        s->points;  // top-left, top-right, bottom-right, bottom-left
    EXPECT_LT(p[0].x(), p[1].x());
    EXPECT_LT(p[3].x(), p[2].x());
    EXPECT_LT(p[0].y(), p[3].y());
    EXPECT_LT(p[1].y(), p[2].y());
    for (const Vec2& q : p) {
      EXPECT_TRUE(q.x() >= 0 && q.x() <= 639 && q.y() >= 0 && q.y() <= 479);
    }
    const TestTree& t =
        *std::find_if(Trees().begin(), Trees().end(),
                      [&id = key.first](const TestTree& x) { return x.id == id; });
    const Rigid3d pose = Pose(CameraX(key.second));
    const auto top = TrueLimbs(t, pose, z1);
    const auto bottom = TrueLimbs(t, pose, z0);
    const std::array<Vec2, 4> truth = {top[0], top[1], bottom[1], bottom[0]};
    for (int i = 0; i < 4; ++i) {
      EXPECT_TRUE(InsidePolygon(p, truth[i])) << i;
      // Drawn margin_px outside the silhouette, to the rounding.
      EXPECT_LE((p[i] - truth[i]).norm(), options.margin_px + 1.0) << i;
      EXPECT_GE(std::abs(p[i].x() - truth[i].x()), options.margin_px - 0.1);
    }
  }
}

TEST(TrunkProposals, GroundRectanglesLieInsideTheImageBelowTheTrunk) {
  const ProposalRun& run = OpenRun();
  const TrunkProposalOptions options;
  const auto shapes = ShapesOf(run, AnnotationKind::kGround);
  EXPECT_EQ(shapes.size(), 6u);
  for (const auto& [key, s] : shapes) {
    SCOPED_TRACE(key.first + " frame " + std::to_string(key.second));
    EXPECT_EQ(s->label, "ground:" + key.first);
    EXPECT_EQ(s->shape_type, "rectangle");
    ASSERT_EQ(s->points.size(), 2u);
    const Vec2 lo = s->points[0], hi = s->points[1];
    EXPECT_GE(lo.minCoeff(), 0);
    EXPECT_LE(hi.x(), 639);
    EXPECT_LE(hi.y(), 479);
    EXPECT_GE((hi - lo).minCoeff(), 20);
    const TestTree& t =
        *std::find_if(Trees().begin(), Trees().end(),
                      [&id = key.first](const TestTree& x) { return x.id == id; });
    const Rigid3d pose = Pose(CameraX(key.second));
    const Vec2 base = Pixel(pose, Vec3(t.x, 0, 0));
    const Vec2 band = Pixel(pose, Vec3(t.x, 0, options.measurement_height_m));
    EXPECT_TRUE(base.x() > lo.x() && base.x() < hi.x() && base.y() > lo.y() &&
                base.y() < hi.y());
    EXPECT_GT(0.5 * (lo.y() + hi.y()), band.y());
    EXPECT_GT(hi.y(), band.y() + 50);
    // Mostly on the camera's side: the part nearer than the base is taller.
    EXPECT_GT(hi.y() - base.y(), base.y() - lo.y());
  }
}

TEST(TrunkProposals, OccludedFramesAreNotChosen) {
  const ProposalRun& run = OccludedRun();
  const auto& r = Report(run, "T-02");
  EXPECT_EQ(r.status, "ok");
  ASSERT_EQ(r.trunk_stems.size(), 4u);
  EXPECT_LT(r.visible_frames, Report(OpenRun(), "T-02").visible_frames - 10);
  EXPECT_EQ(r.candidate_frames, Report(OpenRun(), "T-02").candidate_frames);
  const TrunkProposalOptions options;
  Scene scene;
  scene.with_box = true;
  const TestTree& t = Trees()[1];
  for (const std::string& stem : r.trunk_stems) {
    SCOPED_TRACE(stem);
    const size_t k = FrameOf(stem);
    // |x - 0.8| <= 0.1: the leaves cover the whole band.
    EXPECT_GT(std::abs(CameraX(k) - 0.8), 0.1);
    // Known answer from the render's surface ids: (almost) no leaf pixel
    // inside the true band.
    const Rigid3d pose = Pose(CameraX(k));
    cv::Mat depth, ids;
    scene.Render(pose, 1, &depth, &ids);
    const auto top = TrueLimbs(t, pose, options.measurement_height_m + 0.04);
    const auto bottom = TrueLimbs(t, pose, options.measurement_height_m - 0.04);
    const std::vector<Vec2> band = {top[0], top[1], bottom[1], bottom[0]};
    int inside = 0, leaves = 0;
    for (int v = 0; v < 480; ++v) {
      for (int u = 0; u < 640; ++u) {
        if (!InsidePolygon(band, Vec2(u, v))) continue;
        ++inside;
        leaves += ids.at<int>(v, u) == kBoxId;
      }
    }
    ASSERT_GT(inside, 100);
    EXPECT_LE(leaves, 0.1 * inside);
  }
  // The other trees are not affected.
  for (const std::string id : {"T-01", "T-03"}) {
    EXPECT_EQ(Report(run, id).trunk_stems, Report(OpenRun(), id).trunk_stems);
  }
}

TEST(TrunkProposals, DepthIsReadOnceAndOnlyForPosedCandidateFrames) {
  const ProposalRun& run = OpenRun();
  EXPECT_EQ(run.result.depth_frames_read, static_cast<int>(run.loads.size()));
  for (const auto& [k, n] : run.loads) {
    EXPECT_EQ(n, 1) << k;
    EXPECT_NE(k, 50u);
    EXPECT_NE(k, 51u);
  }
  // The first camera (x = -1.0) sees T-01 1 m to its right, beyond the
  // central 75% of the image: not read.
  EXPECT_EQ(run.loads.count(0), 0u);
}

TEST(TrunkProposals, FilesRoundTripThroughReadLabelMe) {
  const ProposalRun& run = OpenRun();
  test::TempDir tmp("trunk_proposals");
  const std::string dir = tmp / "annotations_auto";
  const ProposalWriteReport w = WriteProposalFiles(dir, run.frames, run.result);
  EXPECT_EQ(w.written.size(), run.result.files.size());
  EXPECT_TRUE(w.removed.empty());
  EXPECT_TRUE(w.kept_user.empty());
  std::map<std::string, std::set<std::string>> trunk_stems, ground_stems;
  for (const auto& [f, file] : run.result.files) {
    const std::string& stem = run.frames[f].stem;
    const LabelMeFile read = ReadLabelMe(dir + "/" + stem + ".json");
    EXPECT_EQ(read.image_path, "../color/" + stem + ".png");
    EXPECT_EQ(read.image_width, 640);
    EXPECT_EQ(read.image_height, 480);
    EXPECT_TRUE(HasTrunkProposalFlag(read));
    ASSERT_EQ(read.shapes.size(), file.shapes.size());
    for (size_t i = 0; i < read.shapes.size(); ++i) {
      const LabelMeShape& s = read.shapes[i];
      EXPECT_EQ(s.label, file.shapes[i].label);
      EXPECT_EQ(s.tree_id, file.shapes[i].tree_id);
      EXPECT_EQ(s.kind, file.shapes[i].kind);
      EXPECT_FALSE(s.is_proposal);
      for (size_t k = 0; k < s.points.size(); ++k) {
        EXPECT_NEAR((s.points[k] - file.shapes[i].points[k]).norm(), 0, 1e-9);
      }
      (s.kind == AnnotationKind::kTrunk ? trunk_stems : ground_stems)[s.tree_id]
          .insert(stem);
    }
  }
  for (const auto& r : run.result.trees) {
    EXPECT_EQ(
        trunk_stems[r.tree_id],
        std::set<std::string>(r.trunk_stems.begin(), r.trunk_stems.end()));
    EXPECT_EQ(
        ground_stems[r.tree_id],
        std::set<std::string>(r.ground_stems.begin(), r.ground_stems.end()));
  }
}

// A result with one trunk polygon in each of the given frames.
TrunkProposalResult HandResult(const std::vector<size_t>& frames, double x) {
  TrunkProposalResult r;
  for (const size_t f : frames) {
    LabelMeFile file;
    file.image_path = "../color/" + std::to_string(f) + ".png";
    file.image_width = 640;
    file.image_height = 480;
    file.flags_json = "{\"treemorph_auto\":true}";
    LabelMeShape s;
    s.label = "trunk:T-01";
    s.kind = AnnotationKind::kTrunk;
    s.tree_id = "T-01";
    s.points = {Vec2(x, 100), Vec2(x + 30, 100), Vec2(x + 30, 140),
                Vec2(x, 140)};
    file.shapes.push_back(s);
    r.files[f] = file;
  }
  return r;
}

TEST(TrunkProposals, WriteRemovesOnlyItsOwnStaleFilesAndKeepsUserEdits) {
  test::TempDir tmp("trunk_proposals_write");
  const std::string dir = tmp.path();
  std::vector<ProposalFrame> frames(12);
  for (size_t k = 0; k < frames.size(); ++k) frames[k].stem = Stem(k);
  auto path = [&](size_t k) { return dir + "/" + frames[k].stem + ".json"; };

  const ProposalWriteReport w1 =
      WriteProposalFiles(dir, frames, HandResult({0, 1, 2}, 100));
  EXPECT_EQ(w1.written,
            (std::vector<std::string>{"000000", "000001", "000002"}));
  // The user: a hand-drawn file (no flag), a copied automatic file that this
  // run did not write, a LabelMe edit of an automatic file (LabelMe keeps the
  // flag), an unrelated file.
  LabelMeFile user = HandResult({10}, 300).files.at(10);
  user.flags_json = "{}";
  WriteLabelMe(path(10), user);
  WriteLabelMe(path(3), HandResult({3}, 200).files.at(3));
  LabelMeFile edited = ReadLabelMe(path(1));
  edited.shapes[0].points[0].x() -= 4;
  WriteLabelMe(path(1), edited);
  const std::string edited_text = ReadFileToString(path(1));
  WriteStringAtomically(dir + "/notes.txt", "keep me\n");

  const TrunkProposalResult second = HandResult({1, 3, 4}, 120);
  const ProposalWriteReport w2 = WriteProposalFiles(dir, frames, second);
  EXPECT_EQ(w2.written, (std::vector<std::string>{"000004"}));
  EXPECT_EQ(w2.removed, (std::vector<std::string>{"000000", "000002"}));
  EXPECT_EQ(w2.kept_user, (std::vector<std::string>{"000001", "000003"}));
  EXPECT_FALSE(fs::exists(path(0)));
  EXPECT_FALSE(fs::exists(path(2)));
  EXPECT_EQ(ReadFileToString(path(1)), edited_text);
  EXPECT_EQ(ReadLabelMe(path(3)).shapes[0].points[0].x(), 200);
  EXPECT_EQ(ReadLabelMe(path(4)).shapes[0].points[0].x(), 120);
  EXPECT_TRUE(fs::exists(path(10)));
  EXPECT_TRUE(fs::exists(dir + "/notes.txt"));

  // Idempotent: the same result again rewrites its own file only.
  const ProposalWriteReport w3 = WriteProposalFiles(dir, frames, second);
  EXPECT_EQ(w3.written, (std::vector<std::string>{"000004"}));
  EXPECT_TRUE(w3.removed.empty());
  EXPECT_EQ(w3.kept_user, w2.kept_user);

  // An empty result removes this tool's files only.
  const ProposalWriteReport w4 =
      WriteProposalFiles(dir, frames, TrunkProposalResult());
  EXPECT_EQ(w4.removed, (std::vector<std::string>{"000004"}));
  EXPECT_TRUE(fs::exists(path(1)) && fs::exists(path(3)) &&
              fs::exists(path(10)));

  // Without the manifest nothing counts as this tool's: nothing is removed.
  WriteProposalFiles(dir, frames, HandResult({5}, 100));
  fs::remove(dir + "/.treemorph_auto_manifest");
  const ProposalWriteReport w5 =
      WriteProposalFiles(dir, frames, HandResult({6}, 100));
  EXPECT_TRUE(w5.removed.empty());
  EXPECT_TRUE(fs::exists(path(5)));

  // A file index without a frame.
  EXPECT_THROW(WriteProposalFiles(dir, frames, HandResult({12}, 100)),
               std::invalid_argument);
}

TEST(TrunkProposals, CheckRejectsBadOptions) {
  EXPECT_NO_THROW(TrunkProposalOptions().Check());
  const std::vector<
      std::pair<std::string, std::function<void(TrunkProposalOptions*)>>>
      bad = {
          {"measurement_height_m",
           [](auto* o) { o->measurement_height_m = 0; }},
          {"band_half_height_m", [](auto* o) { o->band_half_height_m = 0.4; }},
          {"band_half_height_m", [](auto* o) { o->band_half_height_m = 0; }},
          {"frames_per_tree", [](auto* o) { o->frames_per_tree = 0; }},
          {"min_frames_per_tree", [](auto* o) { o->min_frames_per_tree = 5; }},
          {"min_frames_per_tree", [](auto* o) { o->min_frames_per_tree = 0; }},
          {"min_frame_separation",
           [](auto* o) { o->min_frame_separation = 0; }},
          {"min_view_angle_separation_deg",
           [](auto* o) { o->min_view_angle_separation_deg = -1; }},
          {"image_border_px", [](auto* o) { o->image_border_px = -1; }},
          {"max_center_offset_fraction",
           [](auto* o) { o->max_center_offset_fraction = 1.5; }},
          {"min_visible_fraction",
           [](auto* o) { o->min_visible_fraction = 0; }},
          {"depth_tolerance_m", [](auto* o) { o->depth_tolerance_m = 0; }},
          {"depth_tolerance_m", [](auto* o) { o->depth_tolerance_m = NAN; }},
          {"visibility_edge_inset",
           [](auto* o) { o->visibility_edge_inset = 0.5; }},
          {"min_visibility_samples",
           [](auto* o) { o->min_visibility_samples = 0; }},
          {"margin_px", [](auto* o) { o->margin_px = -1; }},
          {"ground_half_width_m", [](auto* o) { o->ground_half_width_m = 0; }},
          {"ground_behind_m", [](auto* o) { o->ground_behind_m = -0.1; }},
          {"ground_front_m", [](auto* o) { o->ground_front_m = 0; }},
          {"ground_grid", [](auto* o) { o->ground_grid = 1; }},
          {"min_ground_box_px", [](auto* o) { o->min_ground_box_px = 0; }},
          {"min_ground_visible_fraction",
           [](auto* o) { o->min_ground_visible_fraction = 1.1; }},
          {"ground_frames_per_tree",
           [](auto* o) { o->ground_frames_per_tree = -1; }},
          {"min_ground_frame_separation",
           [](auto* o) { o->min_ground_frame_separation = 0; }},
      };
  for (const auto& [field, set] : bad) {
    TrunkProposalOptions o;
    set(&o);
    try {
      o.Check();
      ADD_FAILURE() << field << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos)
          << e.what();
    }
  }
}

TEST(TrunkProposals, RejectsBadTrunksAndDepth) {
  const std::vector<ProposalFrame> frames = {{"000000", Pose(0.0)}};
  auto run = [&](const std::vector<DetectedTrunk>& trunks,
                 cv::Mat depth = cv::Mat(480, 640, CV_32F, cv::Scalar(1))) {
    ProposeTrunkAnnotations(Camera(), frames, [&](size_t) { return depth; },
                            trunks, {});
  };
  EXPECT_NO_THROW(run(Detected()));
  auto with = [](std::function<void(DetectedTrunk*)> f) {
    std::vector<DetectedTrunk> t = Detected();
    f(&t[0]);
    return t;
  };
  EXPECT_THROW(run(with([](auto* t) { t->tree_id = "T 01"; })),
               std::invalid_argument);
  EXPECT_THROW(run(with([](auto* t) { t->tree_id = "T-02"; })),
               std::invalid_argument);  // duplicate
  EXPECT_THROW(run(with([](auto* t) { t->axis = Vec3::Zero(); })),
               std::invalid_argument);
  EXPECT_THROW(run(with([](auto* t) { t->axis = -Vec3::UnitZ(); })),
               std::invalid_argument);
  EXPECT_THROW(run(with([](auto* t) { t->radius_m = 0; })),
               std::invalid_argument);
  EXPECT_THROW(run(with([](auto* t) { t->ground_normal = Vec3(NAN, 0, 1); })),
               std::invalid_argument);
  // T-01 is straight ahead of the camera at x = 0: its depth is read.
  EXPECT_THROW(run(Detected(), cv::Mat(240, 320, CV_32F, cv::Scalar(1))),
               std::invalid_argument);
  EXPECT_THROW(run(Detected(), cv::Mat(480, 640, CV_16U, cv::Scalar(1))),
               std::invalid_argument);
  // A frame without depth (empty Mat) is no candidate.
  const TrunkProposalResult r = ProposeTrunkAnnotations(
      Camera(), frames, [](size_t) { return cv::Mat(); }, Detected(), {});
  EXPECT_TRUE(r.files.empty());
  EXPECT_EQ(r.depth_frames_read, 1);
}

// Cost on a side of 600 frames and 30 trees (depth reading excluded: one
// constant depth map is handed out; every band is then "not visible", but
// its samples are all cast).
TEST(TrunkProposals, SideOf600FramesAnd30TreesIsCheap) {
  std::vector<ProposalFrame> frames(600);
  for (size_t k = 0; k < frames.size(); ++k) {
    frames[k].stem = Stem(k);
    frames[k].world_from_camera = Pose(-1.0 + 0.04 * k);
  }
  std::vector<DetectedTrunk> trunks;
  for (int i = 0; i < 30; ++i) {
    DetectedTrunk d;
    d.tree_id = "T-" + std::to_string(i);
    d.base = Vec3(0.75 * i, 0, 0);
    d.radius_m = 0.045;
    trunks.push_back(d);
  }
  const cv::Mat depth(480, 640, CV_32F, cv::Scalar(5.0));
  const auto start = std::chrono::steady_clock::now();
  const TrunkProposalResult r = ProposeTrunkAnnotations(
      Camera(), frames, [&](size_t) { return depth; }, trunks, {});
  const double s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::printf("600 frames x 30 trees: %.3f s, %d depth frames read\n", s,
              r.depth_frames_read);
  EXPECT_EQ(r.trees.size(), 30u);
  for (const auto& t : r.trees) EXPECT_EQ(t.status, "not_visible");
  EXPECT_LE(r.depth_frames_read, 600);
}

}  // namespace
}  // namespace treemorph
