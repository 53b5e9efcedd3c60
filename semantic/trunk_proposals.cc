#include "semantic/trunk_proposals.h"

#include "colmap_ext/row_dataset.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>
#include <sstream>
#include <stdexcept>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;

constexpr char kManifestName[] = ".treemorph_auto_manifest";
// Nearest depth (m) in front of the camera a band or ground point may have.
constexpr double kMinPointDepth = 0.05;
// At most about this many visibility samples per band (pixel stride grows).
constexpr int kMaxBandSamples = 1024;

bool Finite(double v) { return std::isfinite(v); }
bool Finite(const Vec3& v) { return v.allFinite(); }

// Trunk with validated, normalised directions.
struct Tree {
  std::string id;
  Vec3 base, axis, normal;
  double radius = 0;
  Vec3 AxisPoint(double s) const { return base + s * axis; }
};

// Per-frame geometry of one tree's band, for frames whose band is inside
// the image (step 2).
struct BandView {
  size_t frame = 0;
  double u_offset = 0;           // |u - cx| of the axis point at h
  Vec3 view_dir = Vec3::Zero();  // unit, from the axis point at h to camera
  std::array<Vec2, 4> quad;      // TL, TR, BR, BL of the silhouette band
  double visible_fraction = 0;
  bool visible = false;
  bool has_ground = false;
  Vec2 ground_lo = Vec2::Zero();  // rectangle corners (rounded, clipped)
  Vec2 ground_hi = Vec2::Zero();
};

// Pixel of a world point; false when it is closer than kMinPointDepth
// (no bounds check). *z_cam receives the depth along the optical axis.
bool Project(const CameraIntrinsics& camera, const Rigid3d& cam_from_world,
             const Vec3& x_world, Vec2* uv, double* z_cam = nullptr) {
  const Vec3 x = cam_from_world * x_world;
  if (!(x.z() > kMinPointDepth)) return false;
  if (!camera.ImageFromCamera(x, uv)) return false;
  if (z_cam) *z_cam = x.z();
  return uv->allFinite();
}

// The limbs at heights s0 < s1 (step 1), projected and ordered TL, TR, BR,
// BL in the image.
bool BandQuad(const CameraIntrinsics& camera, const Vec3& centre,
              const Rigid3d& cam_from_world, const Tree& t, double s0,
              double s1, std::array<Vec2, 4>* quad) {
  Vec3 w = centre - t.base;
  w -= w.dot(t.axis) * t.axis;
  const double d = w.norm();
  if (!(d > t.radius * 1.001)) return false;  // camera inside the trunk
  const Vec3 wh = w / d;
  const Vec3 e = t.axis.cross(wh);
  const Vec3 mid = (t.radius * t.radius / d) * wh;
  const double half = t.radius * std::sqrt(1 - t.radius * t.radius / (d * d));
  std::array<Vec2, 2> lo, hi;  // pixels at s0 / s1
  for (int k = 0; k < 2; ++k) {
    const double sign = k == 0 ? 1.0 : -1.0;
    if (!Project(camera, cam_from_world,
                 t.AxisPoint(s0) + mid + sign * half * e, &lo[k]) ||
        !Project(camera, cam_from_world,
                 t.AxisPoint(s1) + mid + sign * half * e, &hi[k])) {
      return false;
    }
  }
  if (lo[0].x() > lo[1].x()) std::swap(lo[0], lo[1]);
  if (hi[0].x() > hi[1].x()) std::swap(hi[0], hi[1]);
  // Upright camera: the upper band edge (s1) is higher in the image.
  const bool s1_on_top = hi[0].y() + hi[1].y() <= lo[0].y() + lo[1].y();
  const std::array<Vec2, 2>& top = s1_on_top ? hi : lo;
  const std::array<Vec2, 2>& bottom = s1_on_top ? lo : hi;
  *quad = {top[0], top[1], bottom[1], bottom[0]};
  return true;
}

bool InsideConvex(const std::array<Vec2, 4>& poly, const Vec2& p) {
  int sign = 0;
  for (size_t i = 0; i < poly.size(); ++i) {
    const Vec2 a = poly[i], b = poly[(i + 1) % poly.size()];
    const double cr = (b - a).x() * (p - a).y() - (b - a).y() * (p - a).x();
    const int s = cr > 0 ? 1 : (cr < 0 ? -1 : 0);
    if (s == 0) continue;
    if (sign == 0) sign = s;
    if (s != sign) return false;
  }
  return true;
}

// Ray parameter of the first intersection of o + s * dir with the (infinite)
// trunk cylinder; false when the ray misses it or it is behind.
bool RayCylinder(const Vec3& o, const Vec3& dir, const Tree& t, double* s) {
  const Vec3 oc = o - t.base;
  const Vec3 dp = dir - dir.dot(t.axis) * t.axis;
  const Vec3 op = oc - oc.dot(t.axis) * t.axis;
  const double a = dp.squaredNorm();
  const double b = 2 * op.dot(dp);
  const double c = op.squaredNorm() - t.radius * t.radius;
  const double disc = b * b - 4 * a * c;
  if (a <= 0 || disc < 0) return false;
  const double root = (-b - std::sqrt(disc)) / (2 * a);
  if (!(root > 0)) return false;
  *s = root;
  return true;
}

// Step 3: fraction of the band's inner samples whose depth agrees with the
// cylinder's front surface; 0 when there are fewer than min samples.
double BandVisibility(const CameraIntrinsics& camera,
                      const Rigid3d& world_from_camera, const cv::Mat& depth,
                      const Tree& t, const std::array<Vec2, 4>& quad,
                      const TrunkProposalOptions& options) {
  const double f = options.visibility_edge_inset;
  const std::array<Vec2, 4> inner = {
      quad[0] + f * (quad[1] - quad[0]), quad[1] + f * (quad[0] - quad[1]),
      quad[2] + f * (quad[3] - quad[2]), quad[3] + f * (quad[2] - quad[3])};
  Eigen::AlignedBox2d box;
  box.setEmpty();
  for (const Vec2& q : inner) box.extend(q);
  const int x0 = std::max(0, static_cast<int>(std::ceil(box.min().x())));
  const int x1 = std::min(depth.cols - 1, static_cast<int>(box.max().x()));
  const int y0 = std::max(0, static_cast<int>(std::ceil(box.min().y())));
  const int y1 = std::min(depth.rows - 1, static_cast<int>(box.max().y()));
  if (x1 < x0 || y1 < y0) return 0;
  const double area = static_cast<double>(x1 - x0 + 1) * (y1 - y0 + 1);
  const int stride =
      std::max(1, static_cast<int>(std::sqrt(area / kMaxBandSamples)));
  const Eigen::Matrix3d R = world_from_camera.RotationMatrix();
  const Vec3 o = world_from_camera.translation;
  int samples = 0, visible = 0;
  for (int y = y0; y <= y1; y += stride) {
    for (int x = x0; x <= x1; x += stride) {
      const Vec2 p(x, y);
      if (!InsideConvex(inner, p)) continue;
      const Vec2 n = camera.CameraFromImage(p);
      const Vec3 dir = R * Vec3(n.x(), n.y(), 1.0);  // s = depth along z
      double s;
      if (!RayCylinder(o, dir, t, &s)) continue;
      ++samples;
      const float z = depth.at<float>(y, x);
      if (z > 0 && std::abs(z - s) <= options.depth_tolerance_m) ++visible;
    }
  }
  return samples >= options.min_visibility_samples
             ? static_cast<double>(visible) / samples
             : 0.0;
}

// Step 6: the ground rectangle of a frame; false when the patch is behind
// the camera, too small in the image or mostly not seen in depth.
bool GroundRectangle(const CameraIntrinsics& camera, const Vec3& centre,
                     const Rigid3d& cam_from_world, const cv::Mat& depth,
                     const Tree& t, const TrunkProposalOptions& options,
                     Vec2* lo, Vec2* hi) {
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  Vec3 ey = centre - t.base;
  ey -= ey.dot(t.normal) * t.normal;
  if (!(ey.norm() > 1e-6)) return false;  // camera straight above the base
  ey.normalize();
  const Vec3 ex = t.normal.cross(ey);
  const int g = options.ground_grid;
  Eigen::AlignedBox2d box;
  box.setEmpty();
  int in_image = 0, visible = 0;
  for (int i = 0; i < g; ++i) {
    for (int j = 0; j < g; ++j) {
      const double a = options.ground_half_width_m * (-1.0 + 2.0 * i / (g - 1));
      const double b =
          -options.ground_behind_m +
          (options.ground_behind_m + options.ground_front_m) * j / (g - 1);
      Vec2 uv;
      double z;
      if (!Project(camera, cam_from_world, t.base + a * ex + b * ey, &uv, &z)) {
        return false;
      }
      box.extend(uv);
      const int px = static_cast<int>(std::lround(uv.x()));
      const int py = static_cast<int>(std::lround(uv.y()));
      if (px < 0 || py < 0 || px >= depth.cols || py >= depth.rows) continue;
      ++in_image;
      // Seen: the measured surface along the pixel's ray lies near the
      // local ground plane (soil, weeds, the trunk's foot), not a hole and
      // not an occluder far above it. A height test, not a depth test: at
      // the grazing angles the ground is seen at, a few cm of undulation
      // are many cm of depth.
      const float zm = depth.at<float>(py, px);
      if (!(zm > 0)) continue;
      const Vec3 x = world_from_cam * BackProjectDepthPixel(
                                          camera, Vec2(px, py), zm);
      const double h = t.normal.dot(x - t.base);
      if (h >= -options.ground_height_tolerance_m &&
          h <= options.ground_max_height_m) {
        ++visible;
      }
    }
  }
  const Vec2 l = box.min().cwiseMax(Vec2(0, 0));
  const Vec2 h = box.max().cwiseMin(Vec2(camera.width - 1, camera.height - 1));
  if (!((h - l).minCoeff() >= options.min_ground_box_px)) return false;
  if (in_image == 0 ||
      visible < options.min_ground_visible_fraction * in_image) {
    return false;
  }
  *lo = Vec2(std::round(l.x()), std::round(l.y()));
  *hi = Vec2(std::round(h.x()), std::round(h.y()));
  return true;
}

// Step 5. The top and bottom edges are extended along themselves (so the
// silhouette's corners stay on them) and the vertices rounded outwards to
// 0.1 px (so that rounding never cuts the silhouette).
LabelMeShape TrunkPolygon(const CameraIntrinsics& camera, const std::string& id,
                          const std::array<Vec2, 4>& q, double margin) {
  const Vec2 top = (q[1] - q[0]).normalized();
  const Vec2 bottom = (q[2] - q[3]).normalized();
  std::array<Vec2, 4> p = {q[0] - margin * top, q[1] + margin * top,
                           q[2] + margin * bottom, q[3] - margin * bottom};
  auto down = [](double v) { return std::floor(v * 10) / 10; };
  auto up = [](double v) { return std::ceil(v * 10) / 10; };
  p[0] = Vec2(down(p[0].x()), down(p[0].y()));  // top-left
  p[1] = Vec2(up(p[1].x()), down(p[1].y()));    // top-right
  p[2] = Vec2(up(p[2].x()), up(p[2].y()));      // bottom-right
  p[3] = Vec2(down(p[3].x()), up(p[3].y()));    // bottom-left
  LabelMeShape s;
  s.label = "trunk:" + id;
  s.kind = AnnotationKind::kTrunk;
  s.tree_id = id;
  s.shape_type = "polygon";
  for (const Vec2& v : p) {
    s.points.emplace_back(std::clamp(v.x(), 0.0, camera.width - 1.0),
                          std::clamp(v.y(), 0.0, camera.height - 1.0));
  }
  return s;
}

std::vector<Tree> ValidatedTrees(const std::vector<DetectedTrunk>& trunks) {
  std::vector<Tree> trees;
  std::set<std::string> ids;
  for (const DetectedTrunk& d : trunks) {
    const std::string what = "DetectedTrunk \"" + d.tree_id + "\": ";
    if (!IsValidTreeId(d.tree_id)) {
      throw std::invalid_argument(what +
                                  "invalid tree id (1-64 printable "
                                  "characters, no spaces)");
    }
    if (!ids.insert(d.tree_id).second) {
      throw std::invalid_argument(what + "duplicate tree id");
    }
    if (!Finite(d.base)) throw std::invalid_argument(what + "non-finite base");
    if (!Finite(d.axis) || d.axis.norm() < 1e-9) {
      throw std::invalid_argument(what + "axis must be finite and non-zero");
    }
    if (!Finite(d.ground_normal) || d.ground_normal.norm() < 1e-9) {
      throw std::invalid_argument(what +
                                  "ground_normal must be finite and non-zero");
    }
    if (!(d.radius_m > 0) || !Finite(d.radius_m)) {
      throw std::invalid_argument(what + "radius_m must be positive");
    }
    Tree t;
    t.id = d.tree_id;
    t.base = d.base;
    t.axis = d.axis.normalized();
    t.normal = d.ground_normal.normalized();
    t.radius = d.radius_m;
    if (t.axis.dot(t.normal) <= 0) {
      throw std::invalid_argument(
          what +
          "axis points away from the ground normal (both must point up)");
    }
    trees.push_back(std::move(t));
  }
  return trees;
}

double AngleDeg(const Vec3& a, const Vec3& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

// Step 4.
std::vector<const BandView*> ChooseTrunkFrames(
    const std::vector<BandView>& views, const TrunkProposalOptions& options) {
  std::vector<const BandView*> ranked;
  for (const BandView& v : views) {
    if (v.visible) ranked.push_back(&v);
  }
  std::sort(ranked.begin(), ranked.end(),
            [](const BandView* a, const BandView* b) {
              return a->u_offset != b->u_offset ? a->u_offset < b->u_offset
                                                : a->frame < b->frame;
            });
  std::vector<const BandView*> chosen;
  for (const bool spread : {true, false}) {
    for (const BandView* v : ranked) {
      if (static_cast<int>(chosen.size()) >= options.frames_per_tree) break;
      bool ok = true;
      for (const BandView* c : chosen) {
        const size_t gap =
            c->frame > v->frame ? c->frame - v->frame : v->frame - c->frame;
        ok = ok && gap >= static_cast<size_t>(options.min_frame_separation);
        if (spread) {
          ok = ok && AngleDeg(c->view_dir, v->view_dir) >=
                         options.min_view_angle_separation_deg;
        }
      }
      if (ok) chosen.push_back(v);
    }
  }
  std::sort(
      chosen.begin(), chosen.end(),
      [](const BandView* a, const BandView* b) { return a->frame < b->frame; });
  return chosen;
}

std::vector<const BandView*> ChooseGroundFrames(
    const std::vector<BandView>& views, const TrunkProposalOptions& options) {
  std::vector<const BandView*> ranked;
  for (const BandView& v : views) {
    if (v.has_ground) ranked.push_back(&v);
  }
  std::sort(ranked.begin(), ranked.end(),
            [](const BandView* a, const BandView* b) {
              return a->u_offset != b->u_offset ? a->u_offset < b->u_offset
                                                : a->frame < b->frame;
            });
  std::vector<const BandView*> chosen;
  for (const BandView* v : ranked) {
    if (static_cast<int>(chosen.size()) >= options.ground_frames_per_tree) {
      break;
    }
    bool ok = true;
    for (const BandView* c : chosen) {
      const size_t gap =
          c->frame > v->frame ? c->frame - v->frame : v->frame - c->frame;
      ok =
          ok && gap >= static_cast<size_t>(options.min_ground_frame_separation);
    }
    if (ok) chosen.push_back(v);
  }
  std::sort(
      chosen.begin(), chosen.end(),
      [](const BandView* a, const BandView* b) { return a->frame < b->frame; });
  return chosen;
}

uint64_t Fnv1a64(const std::string& text) {
  uint64_t h = 14695981039346656037ull;
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return h;
}

std::string Hex(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx",
                static_cast<unsigned long long>(v));
  return buf;
}

// Manifest: lines "<16 hex digits> <stem>"; a stem may have several digests
// (while a write is in progress). Malformed lines are ignored.
std::map<std::string, std::set<std::string>> ReadManifest(
    const std::string& path) {
  std::map<std::string, std::set<std::string>> m;
  if (!fs::is_regular_file(path)) return m;
  std::istringstream in(ReadFileToString(path));
  std::string line;
  while (std::getline(in, line)) {
    if (line.size() < 18 || line[16] != ' ') continue;
    m[line.substr(17)].insert(line.substr(0, 16));
  }
  return m;
}

void WriteManifest(const std::string& path,
                   const std::map<std::string, std::set<std::string>>& m) {
  std::string text;
  for (const auto& [stem, digests] : m) {
    for (const std::string& d : digests) text += d + " " + stem + "\n";
  }
  WriteStringAtomically(path, text);
}

}  // namespace

void TrunkProposalOptions::Check() const {
  constexpr char kName[] = "TrunkProposalOptions";
  RequireOption(measurement_height_m > 0 && Finite(measurement_height_m), kName,
                "measurement_height_m", "must be positive");
  RequireOption(
      band_half_height_m > 0 && band_half_height_m < measurement_height_m,
      kName, "band_half_height_m", "must be in (0, measurement_height_m)");
  RequireOption(frames_per_tree >= 1, kName, "frames_per_tree",
                "must be at least 1");
  RequireOption(
      min_frames_per_tree >= 1 && min_frames_per_tree <= frames_per_tree, kName,
      "min_frames_per_tree", "must be in [1, frames_per_tree]");
  RequireOption(min_frame_separation >= 1, kName, "min_frame_separation",
                "must be at least 1");
  RequireOption(
      min_view_angle_separation_deg >= 0 && min_view_angle_separation_deg < 180,
      kName, "min_view_angle_separation_deg", "must be in [0, 180)");
  RequireOption(image_border_px >= 0 && Finite(image_border_px), kName,
                "image_border_px", "must be non-negative");
  RequireOption(
      max_center_offset_fraction > 0 && max_center_offset_fraction <= 1, kName,
      "max_center_offset_fraction", "must be in (0, 1]");
  RequireOption(min_visible_fraction > 0 && min_visible_fraction <= 1, kName,
                "min_visible_fraction", "must be in (0, 1]");
  RequireOption(depth_tolerance_m > 0 && Finite(depth_tolerance_m), kName,
                "depth_tolerance_m", "must be positive");
  RequireOption(visibility_edge_inset >= 0 && visibility_edge_inset < 0.5,
                kName, "visibility_edge_inset", "must be in [0, 0.5)");
  RequireOption(min_visibility_samples >= 1, kName, "min_visibility_samples",
                "must be at least 1");
  RequireOption(margin_px >= 0 && Finite(margin_px), kName, "margin_px",
                "must be non-negative");
  RequireOption(ground_half_width_m > 0 && Finite(ground_half_width_m), kName,
                "ground_half_width_m", "must be positive");
  RequireOption(ground_behind_m >= 0 && Finite(ground_behind_m), kName,
                "ground_behind_m", "must be non-negative");
  RequireOption(ground_front_m > 0 && Finite(ground_front_m), kName,
                "ground_front_m", "must be positive");
  RequireOption(ground_grid >= 2, kName, "ground_grid", "must be at least 2");
  RequireOption(min_ground_box_px >= 1 && Finite(min_ground_box_px), kName,
                "min_ground_box_px", "must be at least 1");
  RequireOption(
      min_ground_visible_fraction >= 0 && min_ground_visible_fraction <= 1,
      kName, "min_ground_visible_fraction", "must be in [0, 1]");
  RequireOption(ground_height_tolerance_m >= 0 &&
                    std::isfinite(ground_height_tolerance_m),
                kName, "ground_height_tolerance_m", "must be >= 0");
  RequireOption(ground_max_height_m > 0 && std::isfinite(ground_max_height_m),
                kName, "ground_max_height_m", "must be positive");
  RequireOption(ground_frames_per_tree >= 0, kName, "ground_frames_per_tree",
                "must be non-negative");
  RequireOption(min_ground_frame_separation >= 1, kName,
                "min_ground_frame_separation", "must be at least 1");
}

TrunkProposalResult ProposeTrunkAnnotations(
    const CameraIntrinsics& camera, const std::vector<ProposalFrame>& frames,
    const std::function<cv::Mat(size_t)>& load_depth,
    const std::vector<DetectedTrunk>& trunks,
    const TrunkProposalOptions& options) {
  options.Check();
  if (camera.width <= 0 || camera.height <= 0) {
    throw std::invalid_argument("ProposeTrunkAnnotations: camera has no size");
  }
  if (!load_depth) {
    throw std::invalid_argument("ProposeTrunkAnnotations: no load_depth");
  }
  const std::vector<Tree> trees = ValidatedTrees(trunks);
  const double h = options.measurement_height_m;
  const double s0 = h - options.band_half_height_m;
  const double s1 = h + options.band_half_height_m;
  const double border = options.image_border_px;
  const double max_offset =
      options.max_center_offset_fraction * 0.5 * camera.width;
  const double cx = camera.PrincipalX();

  TrunkProposalResult result;
  std::vector<std::vector<BandView>> views(trees.size());
  // One pass over the frames for all trees (steps 2, 3 and 6).
  for (size_t f = 0; f < frames.size(); ++f) {
    if (!frames[f].world_from_camera) continue;
    const Rigid3d& world_from_camera = *frames[f].world_from_camera;
    const Rigid3d cam_from_world = world_from_camera.Inverse();
    const Vec3 centre = world_from_camera.translation;
    std::vector<std::pair<size_t, BandView>> cand;
    for (size_t ti = 0; ti < trees.size(); ++ti) {
      const Tree& t = trees[ti];
      BandView v;
      v.frame = f;
      Vec2 uv;
      if (!Project(camera, cam_from_world, t.AxisPoint(h), &uv)) continue;
      v.u_offset = std::abs(uv.x() - cx);
      if (v.u_offset > max_offset) continue;
      if (!BandQuad(camera, centre, cam_from_world, t, s0, s1, &v.quad)) {
        continue;
      }
      bool inside = true;
      for (const Vec2& q : v.quad) {
        inside = inside && q.x() >= border && q.y() >= border &&
                 q.x() <= camera.width - 1 - border &&
                 q.y() <= camera.height - 1 - border;
      }
      if (!inside) continue;
      v.view_dir = (centre - t.AxisPoint(h)).normalized();
      cand.emplace_back(ti, v);
    }
    if (cand.empty()) continue;
    const cv::Mat depth = load_depth(f);
    ++result.depth_frames_read;
    if (!depth.empty() &&
        (depth.type() != CV_32F || depth.cols != camera.width ||
         depth.rows != camera.height)) {
      throw std::invalid_argument(
          "ProposeTrunkAnnotations: depth of frame " + frames[f].stem +
          " must be CV_32F of the camera's size " +
          std::to_string(camera.width) + "x" + std::to_string(camera.height));
    }
    for (auto& [ti, v] : cand) {
      if (!depth.empty()) {
        v.visible_fraction = BandVisibility(camera, world_from_camera, depth,
                                            trees[ti], v.quad, options);
        v.visible = v.visible_fraction >= options.min_visible_fraction;
        v.has_ground =
            options.ground_frames_per_tree > 0 &&
            GroundRectangle(camera, centre, cam_from_world, depth, trees[ti],
                            options, &v.ground_lo, &v.ground_hi);
      }
      views[ti].push_back(v);
    }
  }

  for (size_t ti = 0; ti < trees.size(); ++ti) {
    const Tree& t = trees[ti];
    TrunkProposalResult::TreeReport report;
    report.tree_id = t.id;
    report.candidate_frames = static_cast<int>(views[ti].size());
    for (const BandView& v : views[ti]) report.visible_frames += v.visible;
    const std::vector<const BandView*> chosen =
        ChooseTrunkFrames(views[ti], options);
    if (chosen.empty()) {
      report.status = "not_visible";
      result.trees.push_back(report);
      continue;
    }
    report.status =
        static_cast<int>(chosen.size()) >= options.min_frames_per_tree
            ? "ok"
            : "few_frames";
    for (const BandView* v : chosen) {
      result.files[v->frame].shapes.push_back(
          TrunkPolygon(camera, t.id, v->quad, options.margin_px));
      report.trunk_stems.push_back(frames[v->frame].stem);
    }
    for (const BandView* v : ChooseGroundFrames(views[ti], options)) {
      LabelMeShape s;
      s.label = "ground:" + t.id;
      s.kind = AnnotationKind::kGround;
      s.tree_id = t.id;
      s.shape_type = "rectangle";
      s.points = {v->ground_lo, v->ground_hi};
      result.files[v->frame].shapes.push_back(s);
      report.ground_stems.push_back(frames[v->frame].stem);
    }
    result.trees.push_back(report);
  }
  for (auto& [f, file] : result.files) {
    file.image_path = "../color/" + frames[f].stem + ".png";
    file.image_width = camera.width;
    file.image_height = camera.height;
    file.flags_json = std::string("{\"") + kTrunkProposalFlag + "\":true}";
  }
  return result;
}

bool HasTrunkProposalFlag(const LabelMeFile& file) {
  try {
    const json_util::Json j = json_util::Parse(file.flags_json, "");
    if (!j.is_object()) return false;
    const auto it = j.find(kTrunkProposalFlag);
    return it != j.end() && it->is_boolean() && it->get<bool>();
  } catch (const InputError&) {
    return false;
  }
}

ProposalWriteReport WriteProposalFiles(const std::string& dir,
                                       const std::vector<ProposalFrame>& frames,
                                       const TrunkProposalResult& result) {
  // The new files' text, by stem.
  std::map<std::string, const LabelMeFile*> new_files;
  for (const auto& [f, file] : result.files) {
    if (f >= frames.size()) {
      throw std::invalid_argument("WriteProposalFiles: file for frame " +
                                  std::to_string(f) + " of " +
                                  std::to_string(frames.size()));
    }
    const std::string& stem = frames[f].stem;
    if (stem.empty() || stem.find('/') != std::string::npos ||
        stem.find('\n') != std::string::npos || stem[0] == '.') {
      throw std::invalid_argument("WriteProposalFiles: bad stem \"" + stem +
                                  "\"");
    }
    new_files[stem] = &file;
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) {
    throw InputError(dir, "cannot create the folder: " + ec.message());
  }
  const std::string manifest_path = dir + "/" + kManifestName;
  const auto manifest = ReadManifest(manifest_path);

  // Existing *.json files: this tool's (flag and a digest of the manifest)
  // or the user's.
  std::map<std::string, std::string> ours;  // stem -> current digest
  std::set<std::string> users;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const fs::path& p = entry.path();
    if (p.extension() != ".json") continue;
    const std::string stem = p.stem().string();
    if (!entry.is_regular_file()) {
      users.insert(stem);  // never touched
      continue;
    }
    const std::string text = ReadFileToString(p.string());
    const std::string digest = Hex(Fnv1a64(text));
    bool flagged = false;
    try {
      flagged = HasTrunkProposalFlag(ParseLabelMe(text, p.string()));
    } catch (const InputError&) {
      flagged = false;  // not a valid LabelMe file: the user's problem
    }
    const auto m = manifest.find(stem);
    if (flagged && m != manifest.end() && m->second.count(digest)) {
      ours[stem] = digest;
    } else {
      users.insert(stem);
    }
  }

  ProposalWriteReport report;
  std::map<std::string, std::string> texts;  // stems to write
  for (const auto& [stem, file] : new_files) {
    if (users.count(stem)) {
      report.kept_user.push_back(stem);
    } else {
      texts[stem] = LabelMeToJson(*file);
    }
  }
  // Phase 1: the manifest accepts both the current and the new bytes, so an
  // interrupted run leaves no file of ours that looks like a user's.
  std::map<std::string, std::set<std::string>> during;
  for (const auto& [stem, digest] : ours) during[stem].insert(digest);
  for (const auto& [stem, text] : texts) {
    during[stem].insert(Hex(Fnv1a64(text)));
  }
  WriteManifest(manifest_path, during);
  // Phase 2: write, then remove the stale files.
  std::map<std::string, std::set<std::string>> after;
  for (const auto& [stem, text] : texts) {
    WriteLabelMe(dir + "/" + stem + ".json", *new_files.at(stem));
    after[stem].insert(Hex(Fnv1a64(text)));
    report.written.push_back(stem);
  }
  for (const auto& [stem, digest] : ours) {
    if (texts.count(stem)) continue;
    fs::remove(dir + "/" + stem + ".json", ec);
    if (ec) {
      throw InputError(dir + "/" + stem + ".json",
                       "cannot remove the stale file: " + ec.message());
    }
    report.removed.push_back(stem);
  }
  // Phase 3: only the files now on disk.
  WriteManifest(manifest_path, after);
  return report;
}

}  // namespace treemorph
