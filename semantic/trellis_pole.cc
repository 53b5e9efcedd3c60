#include "semantic/trellis_pole.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "colmap_ext/statistics.h"
#include "semantic/cylinder.h"
#include "semantic/cylinder_ransac.h"

namespace treemorph {

namespace {

bool Finite(double v) { return std::isfinite(v); }

// Coordinates of the search: s along the row, c across it, h along up.
struct RowFrame {
  Eigen::Vector3d o, d, e, u;
  Eigen::Vector3d World(double s, double c, double h) const {
    return o + s * d + c * e + h * u;
  }
};

struct CorridorPoint {
  Eigen::Vector3d x;
  double s, c, h;
};

struct PoleFit {
  Cylinder cylinder;
  double gate = 0;
  bool ok = false;
};

// Step 3: three rounds of RefineCylinder with the residuals' gate
// (RefineCylinderGated), between min_inlier_m and max_inlier_m.
PoleFit FitPole(const std::vector<Eigen::Vector3d>& pts, const Cylinder& init,
                const PoleDetectionOptions& o) {
  GatedRefineOptions g;
  g.min_radius_m = o.min_radius_m;
  g.max_radius_m = o.max_radius_m;
  g.min_gate_m = o.min_inlier_m;
  g.max_gate_m = o.max_inlier_m;
  g.min_points = o.min_inliers;
  const GatedRefineResult r = RefineCylinderGated(pts, init, g);
  PoleFit out;
  out.cylinder = r.cylinder;
  out.gate = r.gate_m;
  out.ok = r.ok;
  return out;
}

}  // namespace

void PoleDetectionOptions::Check() const {
  RequireOption(min_radius_m > 0 && Finite(min_radius_m),
                "PoleDetectionOptions", "min_radius_m", "must be positive");
  RequireOption(max_radius_m > min_radius_m && Finite(max_radius_m),
                "PoleDetectionOptions", "max_radius_m",
                "must exceed min_radius_m");
  RequireOption(corridor_half_width_m > 0 && Finite(corridor_half_width_m),
                "PoleDetectionOptions", "corridor_half_width_m",
                "must be positive");
  RequireOption(beyond_ends_m >= 0 && Finite(beyond_ends_m),
                "PoleDetectionOptions", "beyond_ends_m",
                "must be non-negative");
  RequireOption(max_height_m > min_height_m && Finite(min_height_m) &&
                    Finite(max_height_m),
                "PoleDetectionOptions", "max_height_m",
                "must exceed min_height_m");
  RequireOption(trunk_clearance_m >= 0 && Finite(trunk_clearance_m),
                "PoleDetectionOptions", "trunk_clearance_m",
                "must be non-negative");
  RequireOption(cell_m > 0 && Finite(cell_m), "PoleDetectionOptions", "cell_m",
                "must be positive");
  RequireOption(slab_m > 0 && Finite(slab_m), "PoleDetectionOptions", "slab_m",
                "must be positive");
  RequireOption(ring_m > 0 && Finite(ring_m), "PoleDetectionOptions", "ring_m",
                "must be positive");
  RequireOption(min_slab_points >= 1, "PoleDetectionOptions", "min_slab_points",
                "must be at least 1");
  RequireOption(min_length_m > slab_m && Finite(min_length_m),
                "PoleDetectionOptions", "min_length_m", "must exceed slab_m");
  RequireOption(min_coverage >= 0 && min_coverage <= 1, "PoleDetectionOptions",
                "min_coverage", "must be in [0, 1]");
  RequireOption(min_inlier_m > 0 && Finite(min_inlier_m),
                "PoleDetectionOptions", "min_inlier_m", "must be positive");
  RequireOption(max_inlier_m >= min_inlier_m && Finite(max_inlier_m),
                "PoleDetectionOptions", "max_inlier_m",
                "must be at least min_inlier_m");
  RequireOption(max_tilt_deg > 0 && max_tilt_deg < 90, "PoleDetectionOptions",
                "max_tilt_deg", "must be in (0, 90)");
  RequireOption(min_separation_m >= 0 && Finite(min_separation_m),
                "PoleDetectionOptions", "min_separation_m",
                "must be non-negative");
  RequireOption(max_candidates >= 1, "PoleDetectionOptions", "max_candidates",
                "must be at least 1");
  RequireOption(min_inliers >= 10, "PoleDetectionOptions", "min_inliers",
                "must be at least 10");
  // The grid must stay small: cells per metre across the corridor.
  RequireOption((max_height_m - min_height_m) / slab_m <= 1000,
                "PoleDetectionOptions", "slab_m",
                "gives more than 1000 height slabs");
}

namespace {

// Step 1: the row frame (s along the trunks' line, c across, h up, origin
// at their mean) and the trunks' (s, c); false with a message when the
// trunks do not span a row direction.
bool MakeRowFrame(const std::vector<Eigen::Vector3d>& trunk_points,
                  const Eigen::Vector3d& up, RowFrame* frame,
                  std::vector<Eigen::Vector2d>* trunks_sc,
                  std::string* message) {
  RowFrame& f = *frame;
  f.u = up.normalized();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : trunk_points) mean += p;
  mean /= static_cast<double>(trunk_points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : trunk_points) {
    Eigen::Vector3d q = p - mean;
    q -= q.dot(f.u) * f.u;
    cov += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  f.d = eig.eigenvectors().col(2);
  f.d = (f.d - f.d.dot(f.u) * f.u);
  if (!(f.d.norm() > 1e-9)) {
    *message = "the trunks do not span a row direction";
    return false;
  }
  f.d.normalize();
  // Deterministic direction: from the first trunk given to the last.
  if ((trunk_points.back() - trunk_points.front()).dot(f.d) < 0) f.d = -f.d;
  f.e = f.u.cross(f.d);
  f.o = mean;
  for (const auto& p : trunk_points) {
    const Eigen::Vector3d q = p - f.o;
    trunks_sc->emplace_back(q.dot(f.d), q.dot(f.e));
  }
  return true;
}

// Step 2: point counts per cell (cell_m, in s and c) and height slab
// (slab_m) of the corridor, as prefix sums; a cell is post-like in a slab
// when its box of half-size a (the largest pole radius) holds at least
// min_slab_points and its ring out to b (ring_m more) no more than that.
struct SlabGrid {
  double s_lo = 0, w = 0;
  int ns = 0, nc = 0, nh = 0, ps = 0, a = 0, b = 0;
  const PoleDetectionOptions* o = nullptr;
  std::vector<int> prefix;

  void CellOf(double s, double c, int* i, int* j) const {
    *i = std::clamp(static_cast<int>((s - s_lo) / o->cell_m), 0, ns - 1);
    *j = std::clamp(static_cast<int>((c + w) / o->cell_m), 0, nc - 1);
  }
  int SlabOf(double h) const {
    return std::clamp(static_cast<int>((h - o->min_height_m) / o->slab_m), 0,
                      nh - 1);
  }
  int Box(int k, int i, int j, int half) const {
    const int i0 = std::max(0, i - half), i1 = std::min(ns - 1, i + half);
    const int j0 = std::max(0, j - half), j1 = std::min(nc - 1, j + half);
    const int* P = &prefix[static_cast<size_t>(k) * ps];
    return P[(i1 + 1) * (nc + 1) + (j1 + 1)] - P[i0 * (nc + 1) + (j1 + 1)] -
           P[(i1 + 1) * (nc + 1) + j0] + P[i0 * (nc + 1) + j0];
  }
  bool PostLike(int k, int i, int j) const {
    const int inner = Box(k, i, j, a);
    return inner >= o->min_slab_points && Box(k, i, j, b) - inner <= inner;
  }
};

// The grid's size; false when it would be too large to hold.
bool MakeSlabGrid(const std::vector<CorridorPoint>& cp, double s_lo,
                  double s_hi, double w, const PoleDetectionOptions& o,
                  SlabGrid* grid) {
  SlabGrid& g = *grid;
  g.o = &o;
  g.s_lo = s_lo;
  g.w = w;
  g.ns = std::max(1, static_cast<int>(std::ceil((s_hi - s_lo) / o.cell_m)));
  g.nc = std::max(1, static_cast<int>(std::ceil(2 * w / o.cell_m)));
  g.nh = std::max(1, static_cast<int>(std::ceil(
                         (o.max_height_m - o.min_height_m) / o.slab_m)));
  if (static_cast<double>(g.ns) * g.nc * g.nh > 5e7) return false;
  g.ps = (g.ns + 1) * (g.nc + 1);
  g.prefix.assign(static_cast<size_t>(g.nh) * g.ps, 0);
  for (const auto& p : cp) {
    int i, j;
    g.CellOf(p.s, p.c, &i, &j);
    ++g.prefix[static_cast<size_t>(g.SlabOf(p.h)) * g.ps + (i + 1) * (g.nc + 1) +
               (j + 1)];
  }
  for (int k = 0; k < g.nh; ++k) {
    int* P = &g.prefix[static_cast<size_t>(k) * g.ps];
    for (int i = 1; i <= g.ns; ++i) {
      for (int j = 1; j <= g.nc; ++j) {
        P[i * (g.nc + 1) + j] += P[(i - 1) * (g.nc + 1) + j] +
                                 P[i * (g.nc + 1) + j - 1] -
                                 P[(i - 1) * (g.nc + 1) + j - 1];
      }
    }
  }
  g.a = static_cast<int>(std::ceil(o.max_radius_m / o.cell_m));
  g.b = g.a + static_cast<int>(std::ceil(o.ring_m / o.cell_m));
  return true;
}

struct Cand {
  int score, i, j;
};

// Step 4 for one candidate cell at (s, c) = `at`: the corridor points near
// it, a circle through its post-like points, FitPole, and the checks of a
// pole (radius inside the bounds, plumb, inliers, length, coverage);
// nullopt with the reason counted in rep->rejected.
std::optional<PoleObject> FitPoleCandidate(
    const std::vector<CorridorPoint>& cp, const SlabGrid& grid,
    const Cand& cand, const Eigen::Vector2d& at, const RowFrame& f,
    const PoleDetectionOptions& o, PoleDetectionReport* report) {
  PoleDetectionReport& rep = *report;
  const double gather = o.max_radius_m + o.ring_m;
  const double cos_tilt = std::cos(o.max_tilt_deg * M_PI / 180.0);
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector2d> seed;
  double h_sum = 0;
  for (const auto& p : cp) {
    if ((Eigen::Vector2d(p.s, p.c) - at).norm() > gather) continue;
    pts.push_back(p.x);
    int i, j;
    grid.CellOf(p.s, p.c, &i, &j);
    if (std::abs(i - cand.i) <= grid.a && std::abs(j - cand.j) <= grid.a &&
        grid.PostLike(grid.SlabOf(p.h), cand.i, cand.j)) {
      seed.emplace_back(p.s, p.c);
      h_sum += p.h;
    }
  }
  if (static_cast<int>(pts.size()) < o.min_inliers || seed.size() < 3) {
    ++rep.rejected["too_few_points"];
    return std::nullopt;
  }
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const auto& q : seed) centre += q;
  centre /= static_cast<double>(seed.size());
  double radius = 0.5 * (o.min_radius_m + o.max_radius_m);
  Eigen::Vector2d cc;
  double rr = 0;
  if (FitCircleAlgebraic(seed, &cc, &rr) && rr >= 0.5 * o.min_radius_m &&
      rr <= 1.5 * o.max_radius_m && (cc - at).norm() <= gather) {
    centre = cc;
    radius = rr;
  }
  Cylinder init;
  init.axis = f.u;
  init.point = f.World(centre.x(), centre.y(),
                       h_sum / static_cast<double>(seed.size()));
  init.radius = radius;
  const PoleFit fit = FitPole(pts, init, o);
  if (!fit.ok) {
    ++rep.rejected["no_fit"];
    return std::nullopt;
  }
  Cylinder c = fit.cylinder;
  if (c.axis.dot(f.u) < 0) c.axis = -c.axis;
  std::vector<Eigen::Vector3d> inl;
  for (const auto& x : pts) {
    if (std::abs(c.SignedDistance(x)) <= fit.gate) inl.push_back(x);
  }
  const double rtol = 1e-3 * (o.max_radius_m - o.min_radius_m);
  if (c.radius <= o.min_radius_m + rtol || c.radius >= o.max_radius_m - rtol) {
    ++rep.rejected["radius_at_bound"];
    return std::nullopt;
  }
  if (c.axis.dot(f.u) < cos_tilt) {
    ++rep.rejected["tilted"];
    return std::nullopt;
  }
  if (static_cast<int>(inl.size()) < o.min_inliers) {
    ++rep.rejected["too_few_inliers"];
    return std::nullopt;
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& x : inl) centroid += x;
  c = CanonicalCylinder(c, centroid / static_cast<double>(inl.size()));
  std::vector<double> hs;
  double ss = 0;
  for (const auto& x : inl) {
    hs.push_back((x - c.point).dot(c.axis));
    const double d = c.SignedDistance(x);
    ss += d * d;
  }
  const double h0 = Quantile(hs, 0.01), h1 = Quantile(hs, 0.99);
  if (h1 - h0 < o.min_length_m) {
    ++rep.rejected["too_short"];
    return std::nullopt;
  }
  const int nslab = std::max(1, static_cast<int>(std::ceil((h1 - h0) / o.slab_m)));
  std::vector<int> per(nslab, 0);
  for (double h : hs) {
    if (h < h0 || h > h1) continue;
    ++per[std::min(nslab - 1, static_cast<int>((h - h0) / o.slab_m))];
  }
  const double coverage =
      static_cast<double>(std::count_if(per.begin(), per.end(),
                                        [](int n) { return n >= 3; })) /
      nslab;
  if (coverage < o.min_coverage) {
    ++rep.rejected["low_coverage"];
    return std::nullopt;
  }
  PoleObject p;
  p.cylinder = c;
  p.height_min = h0;
  p.height_max = h1;
  p.num_inliers = inl.size();
  p.rms_m = std::sqrt(ss / static_cast<double>(inl.size()));
  p.coverage = coverage;
  return p;
}

}  // namespace

std::vector<PoleObject> DetectTrellisPoles(
    const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
    const std::vector<Eigen::Vector3d>& trunk_points,
    const PoleDetectionOptions& o, PoleDetectionReport* report) {
  o.Check();
  PoleDetectionReport local;
  PoleDetectionReport& rep = report ? *report : local;
  rep = PoleDetectionReport();
  std::vector<PoleObject> poles;
  if (!(up.norm() > 0) || !up.allFinite()) {
    rep.message = "no up direction";
    return poles;
  }
  if (trunk_points.size() < 2) {
    rep.message = "fewer than two trunks: no row line to search along";
    return poles;
  }

  // Step 1: the row frame.
  RowFrame f;
  std::vector<Eigen::Vector2d> trunk_sc;
  if (!MakeRowFrame(trunk_points, up, &f, &trunk_sc, &rep.message)) {
    return poles;
  }
  double s_lo = 1e300, s_hi = -1e300;
  for (const Eigen::Vector2d& t : trunk_sc) {
    s_lo = std::min(s_lo, t.x());
    s_hi = std::max(s_hi, t.x());
  }
  s_lo -= o.beyond_ends_m;
  s_hi += o.beyond_ends_m;
  const double w = o.corridor_half_width_m;

  std::vector<CorridorPoint> cp;
  for (const auto& x : points) {
    if (!x.allFinite()) continue;
    const Eigen::Vector3d q = x - f.o;
    const double s = q.dot(f.d), c = q.dot(f.e), h = q.dot(f.u);
    if (s < s_lo || s >= s_hi || c < -w || c >= w || h < o.min_height_m ||
        h >= o.max_height_m) {
      continue;
    }
    cp.push_back({x, s, c, h});
  }
  rep.num_points = static_cast<int>(cp.size());

  // Step 2: grid counts and post-like slabs.
  SlabGrid grid;
  if (!MakeSlabGrid(cp, s_lo, s_hi, w, o, &grid)) {
    rep.message = "search grid too large (row longer than ~1 km?)";
    return poles;
  }
  std::vector<Cand> cands;
  const int min_score =
      static_cast<int>(std::ceil(0.5 * o.min_length_m / o.slab_m));
  for (int i = 0; i < grid.ns; ++i) {
    for (int j = 0; j < grid.nc; ++j) {
      int score = 0;
      for (int k = 0; k < grid.nh; ++k) score += grid.PostLike(k, i, j) ? 1 : 0;
      if (score >= min_score) cands.push_back({score, i, j});
    }
  }
  std::sort(cands.begin(), cands.end(), [](const Cand& x, const Cand& y) {
    return x.score != y.score ? x.score > y.score
                              : (x.i != y.i ? x.i < y.i : x.j < y.j);
  });

  // Steps 3-4: candidates in order of score, away from the trunks, the
  // poles found and the cells tried.
  std::vector<Eigen::Vector2d> tried, accepted;
  for (const Cand& cand : cands) {
    if (rep.num_candidates >= o.max_candidates) break;
    const Eigen::Vector2d at(s_lo + (cand.i + 0.5) * o.cell_m,
                             -w + (cand.j + 0.5) * o.cell_m);
    const auto near = [&](const std::vector<Eigen::Vector2d>& v, double r) {
      return std::any_of(v.begin(), v.end(), [&](const Eigen::Vector2d& q) {
        return (q - at).norm() < r;
      });
    };
    if (near(accepted, o.min_separation_m) || near(tried, 2 * o.max_radius_m)) {
      continue;
    }
    if (near(trunk_sc, o.trunk_clearance_m)) continue;
    tried.push_back(at);
    ++rep.num_candidates;
    const std::optional<PoleObject> p =
        FitPoleCandidate(cp, grid, cand, at, f, o, &rep);
    if (!p) continue;
    poles.push_back(*p);
    const Eigen::Vector3d q = p->cylinder.point - f.o;
    accepted.emplace_back(q.dot(f.d), q.dot(f.e));
  }
  std::sort(poles.begin(), poles.end(),
            [&](const PoleObject& x, const PoleObject& y) {
              return (x.cylinder.point - f.o).dot(f.d) <
                     (y.cylinder.point - f.o).dot(f.d);
            });
  for (size_t k = 0; k < poles.size(); ++k) {
    const std::string n = std::to_string(k + 1);
    poles[k].id = "P-" + std::string(n.size() < 2 ? 2 - n.size() : 0, '0') + n;
  }
  return poles;
}

}  // namespace treemorph
