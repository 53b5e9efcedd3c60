#include "semantic/trunk_detection.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <unordered_map>

#include "colmap_ext/error.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/statistics.h"
#include "semantic/cylinder_ransac.h"

namespace treemorph {

namespace {

bool Finite(double v) { return std::isfinite(v); }

int64_t CellKey(int64_t i, int64_t j) {
  return (i + (int64_t(1) << 30)) << 32 | (j + (int64_t(1) << 30));
}

struct RowFrame {
  Eigen::Vector3d o, d, e, u;
  Eigen::Vector3d Local(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d q = x - o;
    return {q.dot(d), q.dot(e), q.dot(u)};
  }
  Eigen::Vector3d World(double s, double c, double h) const {
    return o + s * d + c * e + h * u;
  }
};

// Step 2: the dominant plane below the cameras with its normal near `prior`.
bool FitGroundPlane(const std::vector<Eigen::Vector3d>& pts,
                    const Eigen::Vector3d& prior,
                    const Eigen::Vector3d& camera_mean,
                    const TrunkDetectionOptions& o, Plane* plane,
                    int* num_inliers) {
  if (pts.size() < 3) return false;
  std::mt19937 rng(7);
  std::vector<size_t> sample;
  const size_t n = std::min<size_t>(pts.size(), 20000);
  std::uniform_int_distribution<size_t> pick(0, pts.size() - 1);
  for (size_t i = 0; i < n; ++i) sample.push_back(pick(rng));
  const double cos_tilt = std::cos(o.max_ground_tilt_deg * M_PI / 180);
  int best = -1;
  Plane best_plane;
  std::uniform_int_distribution<size_t> pick_s(0, sample.size() - 1);
  for (int it = 0; it < o.ground_ransac_iterations; ++it) {
    const Eigen::Vector3d& a = pts[sample[pick_s(rng)]];
    const Eigen::Vector3d& b = pts[sample[pick_s(rng)]];
    const Eigen::Vector3d& c = pts[sample[pick_s(rng)]];
    Eigen::Vector3d nrm = (b - a).cross(c - a);
    if (!(nrm.norm() > 1e-9)) continue;
    nrm.normalize();
    if (nrm.dot(prior) < 0) nrm = -nrm;
    if (nrm.dot(prior) < cos_tilt) continue;
    // Below the cameras.
    if (nrm.dot(camera_mean - a) < 0.2) continue;
    int count = 0;
    for (size_t i : sample) {
      if (std::abs(nrm.dot(pts[i] - a)) < o.ground_inlier_m) ++count;
    }
    if (count > best) {
      best = count;
      best_plane.point = a;
      best_plane.normal = nrm;
    }
  }
  if (best < 3) return false;
  // Least-squares refit on the inliers (all points), twice.
  for (int round = 0; round < 2; ++round) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    std::vector<const Eigen::Vector3d*> in;
    for (const auto& x : pts) {
      if (std::abs(best_plane.SignedDistance(x)) < o.ground_inlier_m) {
        in.push_back(&x);
        mean += x;
      }
    }
    if (in.size() < 3) return false;
    mean /= static_cast<double>(in.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto* x : in) cov += (*x - mean) * (*x - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    Eigen::Vector3d nrm = eig.eigenvectors().col(0);
    if (nrm.dot(prior) < 0) nrm = -nrm;
    best_plane.point = mean;
    best_plane.normal = nrm.normalized();
    *num_inliers = static_cast<int>(in.size());
  }
  *plane = best_plane;
  return true;
}

// The local ground: a height field of cells across up (heights along up
// relative to the row frame's origin).
class GroundField {
 public:
  GroundField(const RowFrame& f, const Plane& plane, double cell)
      : f_(f), plane_(plane), cell_(cell) {}
  void Build(const std::vector<Eigen::Vector3d>& local, double window_m,
             double quantile, int min_points) {
    std::unordered_map<int64_t, std::vector<double>> h;
    for (const auto& p : local) {
      const double hp = PlaneHeight(p.x(), p.y());
      if (std::abs(p.z() - hp) > window_m) continue;
      h[Key(p.x(), p.y())].push_back(p.z());
    }
    for (auto& [k, v] : h) {
      if (static_cast<int>(v.size()) >= min_points) {
        height_[k] = Quantile(std::move(v), quantile);
      }
    }
  }
  // Ground height at (s, c): the cell's, else the plane's.
  double At(double s, double c) const {
    const auto it = height_.find(Key(s, c));
    return it != height_.end() ? it->second : PlaneHeight(s, c);
  }
  double PlaneHeight(double s, double c) const {
    // Point on the plane at (s, c): o + s d + c e + h u with n.(x - p) = 0.
    const Eigen::Vector3d x0 = f_.World(s, c, 0);
    const double nu = plane_.normal.dot(f_.u);
    return -plane_.SignedDistance(x0) / nu;
  }

 private:
  int64_t Key(double s, double c) const {
    return CellKey(static_cast<int64_t>(std::floor(s / cell_)),
                   static_cast<int64_t>(std::floor(c / cell_)));
  }
  RowFrame f_;
  Plane plane_;
  double cell_;
  std::unordered_map<int64_t, double> height_;
};

struct Component {
  int slab = 0;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  std::vector<int> points;  // indices into the band points
};

// Step 4: the 8-connected components of one slab's occupied cells.
std::vector<Component> SlabComponents(const std::vector<Eigen::Vector3d>& band,
                                      const std::vector<int>& idx, int slab,
                                      const TrunkDetectionOptions& o,
                                      std::map<std::string, int>* rejected) {
  const double cell = o.cluster_cell_m;
  std::unordered_map<int64_t, std::vector<int>> cells;
  for (int i : idx) {
    cells[CellKey(static_cast<int64_t>(std::floor(band[i].x() / cell)),
                  static_cast<int64_t>(std::floor(band[i].y() / cell)))]
        .push_back(i);
  }
  std::unordered_map<int64_t, char> seen;
  std::vector<Component> out;
  for (const auto& [key, members] : cells) {
    if (seen.count(key)) continue;
    Component comp;
    comp.slab = slab;
    std::vector<int64_t> stack = {key};
    seen[key] = 1;
    double s_lo = 1e300, s_hi = -1e300, c_lo = 1e300, c_hi = -1e300;
    while (!stack.empty()) {
      const int64_t k = stack.back();
      stack.pop_back();
      const auto& m = cells.at(k);
      comp.points.insert(comp.points.end(), m.begin(), m.end());
      const int64_t i = (k >> 32) - (int64_t(1) << 30);
      const int64_t j = (k & 0xffffffffLL) - (int64_t(1) << 30);
      s_lo = std::min(s_lo, i * cell);
      s_hi = std::max(s_hi, (i + 1) * cell);
      c_lo = std::min(c_lo, j * cell);
      c_hi = std::max(c_hi, (j + 1) * cell);
      for (int di = -1; di <= 1; ++di) {
        for (int dj = -1; dj <= 1; ++dj) {
          const int64_t nk = CellKey(i + di, j + dj);
          if (!cells.count(nk) || seen.count(nk)) continue;
          seen[nk] = 1;
          stack.push_back(nk);
        }
      }
    }
    if (static_cast<int>(comp.points.size()) < o.min_cluster_points) continue;
    if (s_hi - s_lo > o.max_cluster_extent_m ||
        c_hi - c_lo > o.max_cluster_extent_m) {
      ++(*rejected)["wide_cluster"];
      continue;
    }
    for (int i : comp.points) comp.centroid += band[i].head<2>();
    comp.centroid /= static_cast<double>(comp.points.size());
    out.push_back(std::move(comp));
  }
  return out;
}

// Algebraic (Kasa) circle fit of 2D points: centre and radius.
bool FitCircle(const std::vector<Eigen::Vector2d>& p, Eigen::Vector2d* centre,
               double* radius) {
  if (p.size() < 3) return false;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& q : p) mean += q;
  mean /= static_cast<double>(p.size());
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& q0 : p) {
    const Eigen::Vector2d q = q0 - mean;
    const Eigen::Vector3d row(q.x(), q.y(), 1.0);
    const double z = q.squaredNorm();
    A += row * row.transpose();
    b += row * z;
  }
  const Eigen::Vector3d x = A.ldlt().solve(b);
  if (!x.allFinite()) return false;
  const Eigen::Vector2d c(x(0) / 2, x(1) / 2);
  const double r2 = x(2) + c.squaredNorm();
  if (!(r2 > 0)) return false;
  *centre = c + mean;
  *radius = std::sqrt(r2);
  return true;
}

struct StemFit {
  Cylinder cylinder;
  int num_points = 0;
  double rms = 0;
  bool ok = false;
  std::string reason;
};

StemFit FitStem(const std::vector<Eigen::Vector3d>& pts, const RowFrame& f,
                const TrunkDetectionOptions& o, double range_m) {
  StemFit out;
  std::vector<Eigen::Vector2d> sc;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& x : pts) {
    const Eigen::Vector3d l = f.Local(x);
    sc.emplace_back(l.x(), l.y());
    mean += x;
  }
  mean /= static_cast<double>(pts.size());
  Eigen::Vector2d c2;
  double r0;
  if (!FitCircle(sc, &c2, &r0)) {
    out.reason = "circle_fit";
    return out;
  }
  // A half shell seen from one side: the algebraic fit is fine as a start
  // but keep it inside the radius limits.
  r0 = std::clamp(r0, o.min_radius_m * 1.01, o.max_radius_m * 0.99);
  Cylinder cur;
  cur.axis = f.u;
  cur.point = f.World(c2.x(), c2.y(), f.Local(mean).z());
  cur.radius = r0;
  GatedRefineOptions g;
  g.min_radius_m = o.min_radius_m;
  g.max_radius_m = o.max_radius_m;
  g.min_gate_m = 0.004;
  g.max_gate_m = 0.02;
  g.min_points = o.min_stem_points / 2;
  const GatedRefineResult refined = RefineCylinderGated(pts, cur, g);
  if (!refined.ok) {
    out.reason = "refine_failed";
    return out;
  }
  cur = refined.cylinder;
  const double gate = refined.gate_m;
  double ss = 0;
  int n = 0;
  for (const auto& x : pts) {
    const double d = cur.SignedDistance(x);
    if (std::abs(d) <= gate) {
      ss += d * d;
      ++n;
    }
  }
  out.num_points = n;
  out.rms = n > 0 ? std::sqrt(ss / n) : 0;
  if (cur.axis.dot(f.u) < 0) cur.axis = -cur.axis;
  out.cylinder = cur;
  const double lim = 1e-3;
  if (cur.radius < o.min_radius_m * (1 + lim)) {
    out.reason = "too_thin";
  } else if (cur.radius > o.max_radius_m * (1 - lim)) {
    out.reason = "too_thick";
  } else if (std::acos(std::min(1.0, cur.axis.dot(f.u))) >
             o.max_tilt_deg * M_PI / 180) {
    out.reason = "tilted";
  } else if (out.rms >
             std::max(o.max_rms_m, o.max_rms_sigmas * o.depth_sigma_at_1m_m *
                                       range_m * range_m)) {
    out.reason = "not_a_cylinder";
  } else if (n < o.min_stem_points) {
    out.reason = "few_points";
  } else {
    out.ok = true;
  }
  return out;
}

// Step 7 for one stem; `loc` are the points in the row frame (s, c, h).
PostTestResult PostTest(const std::vector<Eigen::Vector3d>& loc,
                        const RowFrame& f, const GroundField& gf,
                        const Cylinder& world_cyl,
                        const TrunkDetectionOptions& o) {
  PostTestResult out;
  Cylinder cyl;
  cyl.point = f.Local(world_cyl.point);
  cyl.axis = Eigen::Vector3d(world_cyl.axis.dot(f.d), world_cyl.axis.dot(f.e),
                             world_cyl.axis.dot(f.u))
                 .normalized();
  cyl.radius = world_cyl.radius;
  const double reach = cyl.radius + 0.05 + o.post_test_top_m *
                                               std::tan(5 * M_PI / 180);
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> hrel;
  for (const auto& p : loc) {
    const Eigen::Vector2d q = p.head<2>() - cyl.point.head<2>();
    if (q.norm() > reach) continue;
    const double h = p.z() - gf.At(p.x(), p.y());
    if (h < o.band_bottom_m || h >= o.post_test_top_m) continue;
    if (std::abs(cyl.SignedDistance(p)) > 0.03) continue;
    pts.push_back(p);
    hrel.push_back(h);
  }
  if (pts.size() < 10) return out;
  CylinderRefineOptions ro;
  ro.loss_scale_m = 0.004;
  ro.max_distance_m = 0.03;
  ro.min_radius_m = 0.5 * cyl.radius;
  ro.max_radius_m = 1.5 * cyl.radius;
  ro.max_num_iterations = 50;
  CylinderRefineReport rep;
  const Cylinder tall = RefineCylinder(pts, cyl, ro, &rep);
  const double lo = o.post_test_bottom_m;
  const int n = static_cast<int>(
      std::round((o.post_test_top_m - lo) / o.post_slab_m));
  std::vector<std::vector<double>> dist(n);
  std::vector<double> band_d;
  for (size_t i = 0; i < pts.size(); ++i) {
    const double d = tall.SignedDistance(pts[i]);
    if (std::abs(d) > 0.03) continue;
    if (hrel[i] < o.band_top_m) {
      band_d.push_back(d);
      continue;
    }
    if (hrel[i] < lo) continue;
    const int k = std::min(
        n - 1, static_cast<int>((hrel[i] - lo) / o.post_slab_m));
    dist[k].push_back(d);
  }
  if (band_d.size() < 10) return out;
  out.band_sigma_m = RobustSigma(band_d);
  // A slab supports the post when its points near the surface spread no
  // more than the band's (the same surface at the same range), not the
  // diffuse spread of a thin leader and its twigs.
  std::vector<double> hs, rs;
  int observed = 0;
  for (int k = 0; k < n; ++k) {
    if (static_cast<int>(dist[k].size()) < o.post_min_slab_points) continue;
    ++observed;
    out.observed_top_m = lo + (k + 1) * o.post_slab_m;
    if (RobustSigma(dist[k]) > o.post_max_spread_ratio * out.band_sigma_m) {
      continue;
    }
    hs.push_back(lo + (k + 0.5) * o.post_slab_m);
    rs.push_back(tall.radius + UpperMedian(dist[k]));
  }
  out.num_observed_slabs = observed;
  out.num_slabs = n;
  // Slabs the cameras did not see above the band (a low pass sees a post
  // up to ~1.3 m) are neither for nor against.
  out.support = observed >= o.post_min_observed_slabs
                    ? static_cast<double>(hs.size()) / observed
                    : 0;
  if (hs.size() >= 3) {
    double mh = 0, mr = 0;
    for (size_t i = 0; i < hs.size(); ++i) {
      mh += hs[i];
      mr += rs[i];
    }
    mh /= hs.size();
    mr /= hs.size();
    double shh = 0, shr = 0;
    for (size_t i = 0; i < hs.size(); ++i) {
      shh += (hs[i] - mh) * (hs[i] - mh);
      shr += (hs[i] - mh) * (rs[i] - mr);
    }
    const double slope = shh > 0 ? shr / shh : 0;
    out.taper_per_m = -slope / world_cyl.radius;
  }
  out.determined = out.observed_top_m >= o.post_min_top_m;
  out.is_post =
      rep.converged && out.determined && out.support >= o.post_min_support;
  return out;
}

}  // namespace

const char* StemKindName(StemKind kind) {
  return kind == StemKind::kPost ? "post" : "trunk";
}

void TrunkDetectionOptions::Check() const {
  const char* n = "TrunkDetectionOptions";
  RequireOption(pixel_stride >= 1, n, "pixel_stride", "must be >= 1");
  RequireOption(max_points >= 10000, n, "max_points", "must be >= 10000");
  RequireOption(min_depth_m > 0 && max_depth_m > min_depth_m &&
                    Finite(max_depth_m),
                n, "max_depth_m", "must exceed min_depth_m > 0");
  RequireOption(max_ground_tilt_deg > 0 && max_ground_tilt_deg < 90, n,
                "max_ground_tilt_deg", "must be in (0, 90)");
  RequireOption(ground_inlier_m > 0 && Finite(ground_inlier_m), n,
                "ground_inlier_m", "must be positive");
  RequireOption(ground_ransac_iterations >= 1, n, "ground_ransac_iterations",
                "must be >= 1");
  RequireOption(ground_cell_m > 0 && Finite(ground_cell_m), n,
                "ground_cell_m", "must be positive");
  RequireOption(ground_quantile >= 0 && ground_quantile <= 1, n,
                "ground_quantile", "must be in [0, 1]");
  RequireOption(min_ground_cell_points >= 1, n, "min_ground_cell_points",
                "must be >= 1");
  RequireOption(band_bottom_m >= 0 && band_top_m > band_bottom_m &&
                    Finite(band_top_m),
                n, "band_top_m", "must exceed band_bottom_m >= 0");
  RequireOption(slab_m > 0 && (band_top_m - band_bottom_m) / slab_m >= 2 &&
                    (band_top_m - band_bottom_m) / slab_m <= 200,
                n, "slab_m", "must give 2-200 slabs over the band");
  RequireOption(cluster_cell_m > 0 && Finite(cluster_cell_m), n,
                "cluster_cell_m", "must be positive");
  RequireOption(min_cluster_points >= 1, n, "min_cluster_points",
                "must be >= 1");
  RequireOption(max_cluster_extent_m > cluster_cell_m &&
                    Finite(max_cluster_extent_m),
                n, "max_cluster_extent_m", "must exceed cluster_cell_m");
  RequireOption(link_distance_m > 0 && Finite(link_distance_m), n,
                "link_distance_m", "must be positive");
  RequireOption(min_slab_fraction > 0 && min_slab_fraction <= 1, n,
                "min_slab_fraction", "must be in (0, 1]");
  RequireOption(min_radius_m > 0 && max_radius_m > min_radius_m &&
                    Finite(max_radius_m),
                n, "max_radius_m", "must exceed min_radius_m > 0");
  RequireOption(max_tilt_deg > 0 && max_tilt_deg < 90, n, "max_tilt_deg",
                "must be in (0, 90)");
  RequireOption(max_rms_m > 0 && Finite(max_rms_m), n, "max_rms_m",
                "must be positive");
  RequireOption(depth_sigma_at_1m_m >= 0 && Finite(depth_sigma_at_1m_m), n,
                "depth_sigma_at_1m_m", "must be >= 0");
  RequireOption(max_rms_sigmas > 0 && Finite(max_rms_sigmas), n,
                "max_rms_sigmas", "must be positive");
  RequireOption(min_stem_points >= 10, n, "min_stem_points", "must be >= 10");
  RequireOption(corridor_half_width_m > 0 && Finite(corridor_half_width_m), n,
                "corridor_half_width_m", "must be positive");
  RequireOption(post_test_bottom_m >= band_top_m &&
                    Finite(post_test_bottom_m),
                n, "post_test_bottom_m", "must be >= band_top_m");
  RequireOption(post_test_top_m > post_test_bottom_m + post_slab_m &&
                    Finite(post_test_top_m),
                n, "post_test_top_m",
                "must exceed post_test_bottom_m + post_slab_m");
  RequireOption(post_slab_m > 0 && Finite(post_slab_m), n, "post_slab_m",
                "must be positive");
  RequireOption(post_max_spread_ratio >= 1 && Finite(post_max_spread_ratio),
                n, "post_max_spread_ratio", "must be >= 1");
  RequireOption(post_min_slab_points >= 1, n, "post_min_slab_points",
                "must be >= 1");
  RequireOption(post_min_observed_slabs >= 2, n, "post_min_observed_slabs",
                "must be >= 2");
  RequireOption(post_min_top_m > post_test_bottom_m &&
                    post_min_top_m <= post_test_top_m,
                n, "post_min_top_m",
                "must be in (post_test_bottom_m, post_test_top_m]");
  RequireOption(post_min_support > 0 && post_min_support <= 1, n,
                "post_min_support", "must be in (0, 1]");
}

std::vector<DetectedStem> DetectTrunksInPoints(
    const std::vector<Eigen::Vector3d>& points,
    const std::vector<Rigid3d>& camera_poses, const TrunkDetectionOptions& o,
    TrunkDetectionReport* report) {
  o.Check();
  TrunkDetectionReport local;
  TrunkDetectionReport& rep = report ? *report : local;
  const int frames_used = rep.num_frames_used;
  rep = TrunkDetectionReport();
  rep.num_frames_used = frames_used;
  rep.num_points = static_cast<int>(points.size());
  std::vector<DetectedStem> stems;
  if (camera_poses.size() < 2) {
    rep.message = "fewer than two posed frames";
    return stems;
  }
  // Step 2: up.
  Eigen::Vector3d right = Eigen::Vector3d::Zero(), up0 = Eigen::Vector3d::Zero(),
                  cmean = Eigen::Vector3d::Zero();
  for (const Rigid3d& p : camera_poses) {
    const Eigen::Matrix3d R = p.RotationMatrix();
    right += R.col(0);
    up0 -= R.col(1);
    cmean += p.translation;
  }
  cmean /= static_cast<double>(camera_poses.size());
  if (!(right.norm() > 1e-6)) {
    rep.message = "the cameras' right axes cancel: no row direction";
    return stems;
  }
  right.normalize();
  up0 -= up0.dot(right) * right;
  if (!(up0.norm() > 1e-6)) {
    rep.message = "the cameras' up axes are along their right axes";
    return stems;
  }
  up0.normalize();
  Plane ground;
  if (!FitGroundPlane(points, up0, cmean, o, &ground,
                      &rep.num_ground_inliers)) {
    rep.message = "no ground plane below the cameras";
    return stems;
  }
  // Step 3: row frame.
  RowFrame f;
  f.u = ground.normal;
  f.o = cmean;
  {
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const Rigid3d& p : camera_poses) {
      Eigen::Vector3d q = p.translation - cmean;
      q -= q.dot(f.u) * f.u;
      cov += q * q.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    Eigen::Vector3d d = eig.eigenvectors().col(2);
    d -= d.dot(f.u) * f.u;
    if (!(d.norm() > 1e-9)) {
      rep.message = "the cameras do not move along a row";
      return stems;
    }
    d.normalize();
    if (d.dot(right) < 0) d = -d;
    f.d = d;
    f.e = f.u.cross(f.d);
  }
  rep.up = f.u;
  rep.row_direction = f.d;
  rep.origin = f.o;

  std::vector<Eigen::Vector3d> loc;
  loc.reserve(points.size());
  for (const auto& x : points) {
    if (x.allFinite()) loc.push_back(f.Local(x));
  }
  GroundField gf(f, ground, o.ground_cell_m);
  gf.Build(loc, 0.3, o.ground_quantile, o.min_ground_cell_points);

  // Step 4: band slabs.
  const int num_slabs = static_cast<int>(
      std::round((o.band_top_m - o.band_bottom_m) / o.slab_m));
  std::vector<Eigen::Vector3d> band;  // (s, c, height above ground)
  std::vector<int> band_src;
  for (size_t i = 0; i < loc.size(); ++i) {
    const double hr = loc[i].z() - gf.At(loc[i].x(), loc[i].y());
    if (hr < o.band_bottom_m || hr >= o.band_top_m) continue;
    band.emplace_back(loc[i].x(), loc[i].y(), hr);
    band_src.push_back(static_cast<int>(i));
  }
  rep.num_band_points = static_cast<int>(band.size());
  std::vector<std::vector<int>> by_slab(num_slabs);
  for (size_t i = 0; i < band.size(); ++i) {
    const int k = std::min(
        num_slabs - 1,
        static_cast<int>((band[i].z() - o.band_bottom_m) / o.slab_m));
    by_slab[k].push_back(static_cast<int>(i));
  }
  struct Track {
    std::vector<Component> comps;
  };
  std::vector<Track> tracks;
  for (int k = 0; k < num_slabs; ++k) {
    std::vector<Component> comps =
        SlabComponents(band, by_slab[k], k, o, &rep.rejected);
    for (Component& c : comps) {
      int best = -1;
      double best_d = o.link_distance_m;
      for (size_t t = 0; t < tracks.size(); ++t) {
        const Component& last = tracks[t].comps.back();
        if (last.slab >= k || k - last.slab > 2) continue;
        const double dd = (last.centroid - c.centroid).norm();
        if (dd < best_d) {
          best_d = dd;
          best = static_cast<int>(t);
        }
      }
      if (best >= 0) {
        tracks[best].comps.push_back(std::move(c));
      } else {
        tracks.push_back({{std::move(c)}});
      }
    }
  }
  // Step 5: fits.
  struct Candidate {
    StemFit fit;
    int slabs;
  };
  std::vector<Candidate> cands;
  for (const Track& t : tracks) {
    std::vector<char> slab_seen(num_slabs, 0);
    size_t npts = 0;
    for (const Component& c : t.comps) {
      slab_seen[c.slab] = 1;
      npts += c.points.size();
    }
    const int slabs = static_cast<int>(
        std::count(slab_seen.begin(), slab_seen.end(), 1));
    if (slabs < o.min_slab_fraction * num_slabs) {
      if (npts >= static_cast<size_t>(o.min_stem_points)) {
        ++rep.rejected["short"];
      }
      continue;
    }
    ++rep.num_candidates;
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(npts);
    for (const Component& c : t.comps) {
      for (int i : c.points) pts.push_back(points[band_src[i]]);
    }
    if (pts.size() < static_cast<size_t>(o.min_stem_points)) {
      ++rep.rejected["few_points"];
      continue;
    }
    // The range the stem was seen from: across the row from the cameras'
    // line, and down from their mean height to the band.
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& x : pts) centroid += x;
    centroid /= static_cast<double>(pts.size());
    const Eigen::Vector3d lc = f.Local(centroid);
    const double range = std::hypot(lc.y(), lc.z());
    StemFit fit = FitStem(pts, f, o, range);
    if (!fit.ok) {
      ++rep.rejected[fit.reason];
      continue;
    }
    cands.push_back({fit, slabs});
  }
  // Duplicates: two tracks of one stem (a gap in the linking).
  std::sort(cands.begin(), cands.end(), [](const Candidate& a,
                                           const Candidate& b) {
    return a.fit.num_points > b.fit.num_points;
  });
  std::vector<Candidate> kept;
  for (const Candidate& c : cands) {
    bool dup = false;
    const Eigen::Vector3d lc = f.Local(c.fit.cylinder.point);
    for (const Candidate& k : kept) {
      const Eigen::Vector3d lk = f.Local(k.fit.cylinder.point);
      if ((lc.head<2>() - lk.head<2>()).norm() <
          c.fit.cylinder.radius + k.fit.cylinder.radius) {
        dup = true;
      }
    }
    if (dup) {
      ++rep.rejected["duplicate"];
    } else {
      kept.push_back(c);
    }
  }
  if (kept.empty()) {
    rep.message = "no vertical stem in the band above the ground";
    return stems;
  }
  // Step 6: the row line.
  std::vector<double> offs;
  for (const Candidate& c : kept) {
    offs.push_back(f.Local(c.fit.cylinder.point).y());
  }
  double a = UpperMedian(offs), b = 0;
  for (int round = 0; round < 2; ++round) {
    double sw = 0, ss = 0, sc = 0, sss = 0, ssc = 0;
    for (const Candidate& c : kept) {
      const Eigen::Vector3d l = f.Local(c.fit.cylinder.point);
      if (std::abs(l.y() - (a + b * l.x())) > o.corridor_half_width_m) continue;
      sw += 1;
      ss += l.x();
      sc += l.y();
      sss += l.x() * l.x();
      ssc += l.x() * l.y();
    }
    const double det = sw * sss - ss * ss;
    if (sw >= 3 && det > 1e-9 * sw * sw) {
      b = (sw * ssc - ss * sc) / det;
      a = (sc - b * ss) / sw;
    } else if (sw >= 1) {
      a = sc / sw;
      b = 0;
    }
  }
  rep.row_line_offset_m = a;
  rep.row_line_slope = b;
  // Step 7: posts.
  std::vector<Candidate> in_row;
  for (const Candidate& c : kept) {
    const Eigen::Vector3d l = f.Local(c.fit.cylinder.point);
    if (std::abs(l.y() - (a + b * l.x())) > o.corridor_half_width_m) {
      ++rep.rejected["outside_row"];
      continue;
    }
    in_row.push_back(c);
  }
  std::sort(in_row.begin(), in_row.end(),
            [&](const Candidate& x, const Candidate& y) {
              return f.Local(x.fit.cylinder.point).x() <
                     f.Local(y.fit.cylinder.point).x();
            });
  for (const Candidate& c : in_row) {
    DetectedStem s;
    s.cylinder = c.fit.cylinder;
    s.num_points = c.fit.num_points;
    s.num_slabs = c.slabs;
    s.rms_m = c.fit.rms;
    // The axis point on the local ground.
    const Eigen::Vector3d l = f.Local(s.cylinder.point);
    const double hg = gf.At(l.x(), l.y());
    const double t = (hg - l.z()) / s.cylinder.axis.dot(f.u);
    s.cylinder.point += t * s.cylinder.axis;
    s.base = s.cylinder.point;
    s.ground_normal = f.u;
    const Eigen::Vector3d lb = f.Local(s.base);
    s.along_row_m = lb.x();
    s.across_row_m = lb.y() - (a + b * lb.x());
    s.post_test = PostTest(loc, f, gf, s.cylinder, o);
    if (!s.post_test.determined) ++rep.num_post_test_undetermined;
    if (s.post_test.is_post) {
      s.kind = StemKind::kPost;
      ++rep.num_poles;
    }
    stems.push_back(s);
  }
  return stems;
}

std::vector<DetectedStem> DetectTrunks(const TrunkDetectionInput& in,
                                       const TrunkDetectionOptions& o,
                                       TrunkDetectionReport* report) {
  o.Check();
  TrunkDetectionReport local;
  TrunkDetectionReport& rep = report ? *report : local;
  rep = TrunkDetectionReport();
  std::vector<Rigid3d> poses;
  std::vector<size_t> posed;
  for (size_t i = 0; i < in.frames.size(); ++i) {
    if (in.frames[i].world_from_camera) {
      poses.push_back(*in.frames[i].world_from_camera);
      posed.push_back(i);
    }
  }
  const double per_frame =
      std::ceil(in.camera.width / double(o.pixel_stride)) *
      std::ceil(in.camera.height / double(o.pixel_stride));
  const int stride = std::max(
      1, static_cast<int>(std::ceil(posed.size() * per_frame / o.max_points)));
  std::vector<Eigen::Vector3d> pts;
  int used = 0;
  for (size_t k = 0; k < posed.size(); k += stride) {
    const size_t fi = posed[k];
    const Rigid3d& pose = *in.frames[fi].world_from_camera;
    const cv::Mat depth = in.load_depth(fi);
    if (depth.empty()) continue;
    ++used;
    for (int v = 0; v < depth.rows; v += o.pixel_stride) {
      const float* row = depth.ptr<float>(v);
      for (int u = 0; u < depth.cols; u += o.pixel_stride) {
        const double z = row[u];
        if (!(z >= o.min_depth_m && z <= o.max_depth_m)) continue;
        pts.push_back(pose * BackProjectDepthPixel(in.camera,
                                                   Eigen::Vector2d(u, v), z));
      }
    }
  }
  rep.num_frames_used = used;
  return DetectTrunksInPoints(pts, poses, o, &rep);
}

}  // namespace treemorph

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/json_util.h"

namespace treemorph {

namespace {
using Json = json_util::Json;
Json Vec(const Eigen::Vector3d& v) { return json_util::ToJson(v); }
}  // namespace

std::string TrunkDetectionsToJson(const SideTrunkDetections& d) {
  Json j;
  j["side"] = d.side;
  j["up"] = Vec(d.up);
  j["row_direction"] = Vec(d.row_direction);
  j["origin"] = Vec(d.origin);
  const TrunkDetectionReport& r = d.report;
  j["report"] = {{"frames_used", r.num_frames_used},
                 {"points", r.num_points},
                 {"band_points", r.num_band_points},
                 {"ground_inliers", r.num_ground_inliers},
                 {"candidates", r.num_candidates},
                 {"rejected", r.rejected},
                 {"poles", r.num_poles},
                 {"post_test_undetermined", r.num_post_test_undetermined},
                 {"row_line_offset_m", r.row_line_offset_m},
                 {"row_line_slope", r.row_line_slope},
                 {"message", r.message}};
  j["stems"] = Json::array();
  for (const DetectedStem& s : d.stems) {
    Json o = {{"kind", StemKindName(s.kind)},
              {"base", Vec(s.base)},
              {"axis", Vec(s.cylinder.axis)},
              {"radius_m", s.cylinder.radius},
              {"ground_normal", Vec(s.ground_normal)},
              {"along_row_m", s.along_row_m},
              {"across_row_m", s.across_row_m},
              {"num_points", s.num_points},
              {"num_slabs", s.num_slabs},
              {"rms_m", s.rms_m}};
    o["post_test"] = {{"support", s.post_test.support},
                      {"taper_per_m", s.post_test.taper_per_m},
                      {"band_sigma_m", s.post_test.band_sigma_m},
                      {"slabs", s.post_test.num_slabs},
                      {"observed_slabs", s.post_test.num_observed_slabs},
                      {"observed_top_m", s.post_test.observed_top_m},
                      {"determined", s.post_test.determined}};
    j["stems"].push_back(o);
  }
  return j.dump(1) + "\n";
}

void WriteTrunkDetections(const std::string& path,
                          const SideTrunkDetections& d) {
  WriteStringAtomically(path, TrunkDetectionsToJson(d));
}

SideTrunkDetections ReadTrunkDetections(const std::string& path) {
  const Json j = json_util::Parse(ReadFileToString(path), path);
  SideTrunkDetections d;
  d.side = json_util::String(json_util::Member(j, "side", path, ""), path,
                             "side");
  d.up = json_util::Vector3(json_util::Member(j, "up", path, ""), path, "up");
  d.row_direction = json_util::Vector3(
      json_util::Member(j, "row_direction", path, ""), path, "row_direction");
  d.origin = json_util::Vector3(json_util::Member(j, "origin", path, ""), path,
                                "origin");
  const Json& stems = json_util::Member(j, "stems", path, "");
  RequireInput(stems.is_array(), path, "stems must be an array");
  for (size_t i = 0; i < stems.size(); ++i) {
    const std::string where = "stems[" + std::to_string(i) + "]";
    const Json& o = stems[i];
    DetectedStem s;
    const std::string kind =
        json_util::String(json_util::Member(o, "kind", path, where), path,
                          where + ".kind");
    RequireInput(kind == "trunk" || kind == "post", path,
                 where + ".kind must be trunk or post");
    s.kind = kind == "post" ? StemKind::kPost : StemKind::kTrunk;
    s.base = json_util::Vector3(json_util::Member(o, "base", path, where),
                                path, where + ".base");
    s.cylinder.point = s.base;
    s.cylinder.axis = json_util::Vector3(
        json_util::Member(o, "axis", path, where), path, where + ".axis");
    RequireInput(std::abs(s.cylinder.axis.norm() - 1) < 1e-3, path,
                 where + ".axis must be a unit vector");
    s.cylinder.radius = json_util::Number(
        json_util::Member(o, "radius_m", path, where), path,
        where + ".radius_m");
    RequireInput(s.cylinder.radius > 0, path,
                 where + ".radius_m must be positive");
    s.ground_normal = json_util::Vector3(
        json_util::Member(o, "ground_normal", path, where), path,
        where + ".ground_normal");
    s.along_row_m = json_util::Number(
        json_util::Member(o, "along_row_m", path, where), path,
        where + ".along_row_m");
    s.across_row_m = json_util::Number(
        json_util::Member(o, "across_row_m", path, where), path,
        where + ".across_row_m");
    if (o.contains("post_test") && o["post_test"].is_object()) {
      const auto& pt = o["post_test"];
      if (pt.contains("support") && pt["support"].is_number()) {
        s.post_test.support = pt["support"].get<double>();
      }
      if (pt.contains("determined") && pt["determined"].is_boolean()) {
        s.post_test.determined = pt["determined"].get<bool>();
      }
    }
    d.stems.push_back(s);
  }
  return d;
}

}  // namespace treemorph
