#include "synth/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "synth/noise.h"

namespace treemorph::synth {
namespace {

using Vec3 = Eigen::Vector3d;
using Vec3f = Eigen::Vector3f;

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  double Uniform(double lo, double hi) {
    return lo +
           (hi - lo) * std::uniform_real_distribution<double>(0, 1)(engine_);
  }
  double Normal(double sd) {
    return sd * std::normal_distribution<double>(0, 1)(engine_);
  }
  int Int(int lo, int hi) {  // inclusive
    return std::uniform_int_distribution<int>(lo, hi)(engine_);
  }
  uint32_t U32() { return static_cast<uint32_t>(engine_() >> 32); }
  Vec3 UnitVector() {
    const double z = Uniform(-1, 1), a = Uniform(0, 2 * M_PI);
    const double r = std::sqrt(std::max(0.0, 1 - z * z));
    return Vec3(r * std::cos(a), r * std::sin(a), z);
  }

 private:
  std::mt19937_64 engine_;
};

double SmoothStep(double a, double b, double x) {
  const double t = std::clamp((x - a) / (b - a), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// Two unit vectors perpendicular to `a` (and to each other).
void Perpendiculars(const Vec3& a, Vec3* u, Vec3* v) {
  const Vec3 ref = std::abs(a.z()) < 0.9 ? Vec3::UnitZ() : Vec3::UnitX();
  *u = a.cross(ref).normalized();
  *v = a.cross(*u).normalized();
}

void FinishBounds(Mesh* m, float grow) {
  m->bounds.setEmpty();
  for (const Vec3f& p : m->positions) m->bounds.extend(p);
  m->bounds.min().array() -= grow;
  m->bounds.max().array() += grow;
}

// A tube along a polyline with per-point radii. With `area_equal`, vertices
// sit at the radius that gives the N-gon the area of the circle.
void AddTube(const std::vector<Vec3>& centers, const std::vector<double>& radii,
             int sides, bool area_equal, bool cap_top, Mesh* m) {
  const double k =
      area_equal ? std::sqrt(2 * M_PI / (sides * std::sin(2 * M_PI / sides)))
                 : 1.0;
  const int first = static_cast<int>(m->positions.size());
  Vec3 u, v;
  for (size_t i = 0; i < centers.size(); ++i) {
    Vec3 t = (i + 1 < centers.size() ? centers[i + 1] - centers[i]
                                     : centers[i] - centers[i - 1])
                 .normalized();
    if (i == 0) {
      Perpendiculars(t, &u, &v);
    } else {  // rotation-minimising: project the previous u
      u = (u - u.dot(t) * t).normalized();
      v = t.cross(u).normalized();
    }
    for (int j = 0; j < sides; ++j) {
      const double a = 2 * M_PI * j / sides;
      const Vec3 dir = std::cos(a) * u + std::sin(a) * v;
      m->positions.push_back((centers[i] + k * radii[i] * dir).cast<float>());
      m->normals.push_back(dir.cast<float>());
    }
  }
  for (size_t i = 0; i + 1 < centers.size(); ++i) {
    const int r0 = first + static_cast<int>(i) * sides, r1 = r0 + sides;
    for (int j = 0; j < sides; ++j) {
      const int j1 = (j + 1) % sides;
      m->triangles.emplace_back(r0 + j, r0 + j1, r1 + j1);
      m->triangles.emplace_back(r0 + j, r1 + j1, r1 + j);
    }
  }
  if (cap_top) {
    const int c = static_cast<int>(m->positions.size());
    const Vec3 t = (centers.back() - centers[centers.size() - 2]).normalized();
    m->positions.push_back(centers.back().cast<float>());
    m->normals.push_back(t.cast<float>());
    const int r0 = first + static_cast<int>(centers.size() - 1) * sides;
    for (int j = 0; j < sides; ++j) {
      m->triangles.emplace_back(r0 + j, r0 + (j + 1) % sides, c);
    }
  }
}

double MinNormalisedRadius(const std::vector<Ellipsoid>& blobs, const Vec3& x) {
  double best = 1e9;
  for (const Ellipsoid& e : blobs) best = std::min(best, e.NormalisedRadius(x));
  return best;
}

GroundModel MakeGround(const SceneConfig& s, Rng* rng) {
  GroundModel g;
  const double max_slope = std::tan(s.slope_max_deg * M_PI / 180);
  g.slope_x = rng->Uniform(-max_slope, max_slope);
  g.slope_y = rng->Uniform(-max_slope, max_slope) * 0.6;
  for (int i = 0; i < 4; ++i) {
    const double lambda = s.undulation_wavelength_m * rng->Uniform(0.6, 1.6);
    const double dir = rng->Uniform(0, 2 * M_PI);
    GroundModel::Wave w;
    w.kx = 2 * M_PI / lambda * std::cos(dir);
    w.ky = 2 * M_PI / lambda * std::sin(dir);
    w.amplitude = s.undulation_amplitude_m * rng->Uniform(0.3, 0.6);
    w.phase = rng->Uniform(0, 2 * M_PI);
    g.waves.push_back(w);
  }
  g.bump_amplitude = s.bump_amplitude_m;
  g.bump_seed = rng->U32();
  return g;
}

// Leaf wind amplitude grows towards the tip; vertex 0 is the stalk.
constexpr float kLeafWindWeight[4] = {0.25f, 0.7f, 1.0f, 0.7f};

}  // namespace

// --- Ellipsoid ------------------------------------------------------------

double Ellipsoid::NormalisedRadius(const Vec3& x) const {
  const Vec3 l = rotation.transpose() * (x - center);
  return l.cwiseQuotient(semi_axes).norm();
}

double Ellipsoid::Volume() const { return 4.0 / 3.0 * M_PI * semi_axes.prod(); }

bool Ellipsoid::VerticalChord(double x, double y, double* z0,
                              double* z1) const {
  // Points c + R diag(s) q with |q| = 1; solve for z on the line (x, y, z).
  // In local scaled coordinates the line is q(z) = q0 + z * qd.
  const Eigen::Matrix3d m =
      semi_axes.cwiseInverse().asDiagonal() * rotation.transpose();
  const Vec3 q0 = m * (Vec3(x, y, 0) - center);
  const Vec3 qd = m * Vec3::UnitZ();
  const double a = qd.squaredNorm(), b = 2 * q0.dot(qd),
               c = q0.squaredNorm() - 1;
  const double disc = b * b - 4 * a * c;
  if (disc <= 0) return false;
  const double r = std::sqrt(disc);
  *z0 = (-b - r) / (2 * a);
  *z1 = (-b + r) / (2 * a);
  return true;
}

Eigen::AlignedBox3d Ellipsoid::Bounds() const {
  // Half extent along world axis i: |row_i(R diag(s))|.
  const Eigen::Matrix3d m = rotation * semi_axes.asDiagonal();
  const Vec3 h(m.row(0).norm(), m.row(1).norm(), m.row(2).norm());
  return Eigen::AlignedBox3d(center - h, center + h);
}

// --- Ground ---------------------------------------------------------------

double GroundModel::Height(double x, double y) const {
  double z = slope_x * x + slope_y * y;
  for (const Wave& w : waves) {
    z += w.amplitude * std::sin(w.kx * x + w.ky * y + w.phase);
  }
  if (bump_amplitude > 0) {
    z += bump_amplitude * Fbm3(static_cast<float>(x * 2.5),
                               static_cast<float>(y * 2.5), 0.5f, 3, bump_seed);
  }
  return z;
}

Vec3 GroundModel::Normal(double x, double y) const {
  const double h = 1e-3;
  const double dx = (Height(x + h, y) - Height(x - h, y)) / (2 * h);
  const double dy = (Height(x, y + h) - Height(x, y - h)) / (2 * h);
  return Vec3(-dx, -dy, 1).normalized();
}

double Tree::RadiusAt(double s) const {
  const double g = (s - graft_s_m) / graft_sigma_m;
  return radius_reference_m * (1 - taper_per_m * (s - measurement_height_m)) *
         (1 + graft_bulge * std::exp(-0.5 * g * g));
}

// --- Ground-truth integrals -----------------------------------------------

Plane FitLocalGround(const GroundModel& ground, double cx, double cy,
                     double radius, double step, double* rms) {
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Vec3 atb = Vec3::Zero();
  std::vector<Vec3> samples;
  const int n = static_cast<int>(std::ceil(radius / step));
  for (int i = -n; i <= n; ++i) {
    for (int j = -n; j <= n; ++j) {
      const double dx = i * step, dy = j * step;
      if (dx * dx + dy * dy > radius * radius) continue;
      const double z = ground.Height(cx + dx, cy + dy);
      const Vec3 a(1, dx, dy);
      ata += a * a.transpose();
      atb += a * z;
      samples.emplace_back(dx, dy, z);
    }
  }
  const Vec3 abc = ata.ldlt().solve(atb);
  double sq = 0;
  for (const Vec3& s : samples) {
    const double r = s.z() - (abc[0] + abc[1] * s.x() + abc[2] * s.y());
    sq += r * r;
  }
  if (rms) *rms = std::sqrt(sq / samples.size());
  Plane p;
  p.point = Vec3(cx, cy, abc[0]);
  p.normal = Vec3(-abc[1], -abc[2], 1).normalized();
  return p;
}

namespace {

double ColumnIntegral(const std::vector<Ellipsoid>& blobs,
                      const Eigen::AlignedBox3d& box, double step) {
  const int nx =
      std::max(1, static_cast<int>(std::ceil(box.sizes().x() / step)));
  const int ny =
      std::max(1, static_cast<int>(std::ceil(box.sizes().y() / step)));
  const double hx = box.sizes().x() / nx, hy = box.sizes().y() / ny;
  double total = 0;
  std::vector<std::pair<double, double>> chords;
  for (int i = 0; i < nx; ++i) {
    const double x = box.min().x() + (i + 0.5) * hx;
    for (int j = 0; j < ny; ++j) {
      const double y = box.min().y() + (j + 0.5) * hy;
      chords.clear();
      for (const Ellipsoid& e : blobs) {
        double z0, z1;
        if (e.VerticalChord(x, y, &z0, &z1)) chords.emplace_back(z0, z1);
      }
      if (chords.empty()) continue;
      std::sort(chords.begin(), chords.end());
      double len = 0, lo = chords[0].first, hi = chords[0].second;
      for (size_t k = 1; k < chords.size(); ++k) {
        if (chords[k].first > hi) {
          len += hi - lo;
          lo = chords[k].first;
          hi = chords[k].second;
        } else {
          hi = std::max(hi, chords[k].second);
        }
      }
      len += hi - lo;
      total += len;
    }
  }
  return total * hx * hy;
}

Eigen::AlignedBox3d UnionBounds(const std::vector<Ellipsoid>& blobs) {
  Eigen::AlignedBox3d box;
  box.setEmpty();
  for (const Ellipsoid& e : blobs) box.extend(e.Bounds());
  return box;
}

}  // namespace

double UnionVolumeByColumns(const std::vector<Ellipsoid>& blobs, double step,
                            double* error) {
  if (blobs.empty()) {
    if (error) *error = 0;
    return 0;
  }
  const Eigen::AlignedBox3d box = UnionBounds(blobs);
  const double fine = ColumnIntegral(blobs, box, step);
  if (error) {
    const double coarse = ColumnIntegral(blobs, box, 2 * step);
    *error = std::abs(fine - coarse);
  }
  return fine;
}

double UnionVolumeMonteCarlo(const std::vector<Ellipsoid>& blobs, int n,
                             uint64_t seed, double* std_error) {
  const Eigen::AlignedBox3d box = UnionBounds(blobs);
  Rng rng(seed);
  int inside = 0;
  for (int i = 0; i < n; ++i) {
    const Vec3 p(rng.Uniform(box.min().x(), box.max().x()),
                 rng.Uniform(box.min().y(), box.max().y()),
                 rng.Uniform(box.min().z(), box.max().z()));
    if (MinNormalisedRadius(blobs, p) < 1) ++inside;
  }
  const double frac = static_cast<double>(inside) / n;
  const double vbox = box.volume();
  if (std_error) *std_error = vbox * std::sqrt(frac * (1 - frac) / n);
  return vbox * frac;
}

// --- Scene construction ---------------------------------------------------

namespace {

void BuildGroundMeshes(Scene* scene, const Eigen::AlignedBox2d& fine) {
  const GroundModel& g = scene->ground;
  const double step = 0.05;
  const double chunk = 1.0;
  const double x_lo = scene->x_min - 0.6, x_hi = scene->x_max + 0.6;
  for (double cx = fine.min().x(); cx < fine.max().x() - 1e-9; cx += chunk) {
    for (double cy = fine.min().y(); cy < fine.max().y() - 1e-9; cy += chunk) {
      Mesh m;
      m.material = Material::kGround;
      m.part = Part::kGround;
      const int n = static_cast<int>(std::lround(chunk / step));
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          const double x = cx + i * step, y = cy + j * step;
          m.positions.emplace_back(x, y, g.Height(x, y));
          m.normals.push_back(g.Normal(x, y).cast<float>());
          // Shade of the canopies on the row strip.
          const double along = (x > x_lo && x < x_hi) ? 1.0 : 0.0;
          m.ambient.push_back(
              static_cast<float>(1 - 0.35 * along * std::exp(-y * y / 0.5)));
        }
      }
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          const int a = i * (n + 1) + j, b = a + 1, c = a + n + 1, d = c + 1;
          m.triangles.emplace_back(a, c, d);
          m.triangles.emplace_back(a, d, b);
        }
      }
      FinishBounds(&m, 0.0f);
      scene->meshes.push_back(std::move(m));
    }
  }
  // Coarse far ground (lowered 3 cm so the fine ground covers it).
  const double r = scene->far_radius_m + 5, cell = 2.5;
  const Eigen::Vector2d c = scene->far_center;
  Mesh m;
  m.material = Material::kGround;
  m.part = Part::kGround;
  const int n = static_cast<int>(std::ceil(2 * r / cell));
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const double x0 = c.x() - r + i * cell, y0 = c.y() - r + j * cell;
      const double x1 = x0 + cell, y1 = y0 + cell;
      if (x0 >= fine.min().x() + cell && x1 <= fine.max().x() - cell &&
          y0 >= fine.min().y() + cell && y1 <= fine.max().y() - cell) {
        continue;
      }
      const int base = static_cast<int>(m.positions.size());
      for (const auto& [x, y] : {std::pair{x0, y0}, std::pair{x1, y0},
                                 std::pair{x1, y1}, std::pair{x0, y1}}) {
        m.positions.emplace_back(x, y, g.Height(x, y) - 0.03);
        m.normals.push_back(g.Normal(x, y).cast<float>());
      }
      m.triangles.emplace_back(base, base + 1, base + 2);
      m.triangles.emplace_back(base, base + 2, base + 3);
    }
  }
  FinishBounds(&m, 0.0f);
  scene->meshes.push_back(std::move(m));
}

void BuildFar(Scene* scene, Rng* rng) {
  Mesh m;
  m.material = Material::kFar;
  m.part = Part::kFar;
  m.variant = rng->U32();
  const int n = 240;
  const double r = scene->far_radius_m;
  const uint32_t s = rng->U32();
  for (int i = 0; i <= n; ++i) {
    const double a = 2 * M_PI * i / n;
    const double ca = std::cos(a), sa = std::sin(a);
    const double top =
        6 +
        5 * Fbm3(static_cast<float>(ca * 2 + 5), static_cast<float>(sa * 2), 0,
                 4, s) +
        2.5 * std::abs(Fbm3(static_cast<float>(ca * 12),
                            static_cast<float>(sa * 12), 1, 3, s + 7));
    const Vec3 p(scene->far_center.x() + r * ca, scene->far_center.y() + r * sa,
                 0);
    const float ground = static_cast<float>(scene->ground.Height(p.x(), p.y()));
    m.positions.emplace_back(p.x(), p.y(), ground - 4);
    m.positions.emplace_back(p.x(), p.y(), ground + top);
    m.normals.emplace_back(-ca, -sa, 0);
    m.normals.emplace_back(-ca, -sa, 0);
  }
  for (int i = 0; i < n; ++i) {
    const int a = 2 * i, b = a + 1, c = a + 2, d = a + 3;
    m.triangles.emplace_back(a, c, d);
    m.triangles.emplace_back(a, d, b);
  }
  FinishBounds(&m, 0.0f);
  scene->meshes.push_back(std::move(m));
}

void BuildTree(Scene* scene, int index, double x, double y, Rng* rng) {
  const SceneConfig& s = scene->config.scene;
  const GroundModel& g = scene->ground;
  Tree t;
  char id[16];
  std::snprintf(id, sizeof(id), "T-%02d", index + 1);
  t.id = id;
  const double tilt = rng->Uniform(0, s.trunk_tilt_max_deg) * M_PI / 180;
  const double tilt_az = rng->Uniform(0, 2 * M_PI);
  t.axis = Vec3(std::sin(tilt) * std::cos(tilt_az),
                std::sin(tilt) * std::sin(tilt_az), std::cos(tilt));
  t.axis_ground_point = Vec3(x, y, g.Height(x, y));
  t.local_ground_radius_m = s.local_ground_radius_m;
  t.local_ground = FitLocalGround(g, x, y, s.local_ground_radius_m, 0.01,
                                  &t.local_ground_rms_m);
  const Plane& pl = t.local_ground;
  const double s_base =
      pl.normal.dot(pl.point - t.axis_ground_point) / pl.normal.dot(t.axis);
  t.base = t.axis_ground_point + s_base * t.axis;
  t.measurement_height_m = s.measurement_height_m;
  t.radius_reference_m =
      0.5 * rng->Uniform(s.trunk_diameter_min_m, s.trunk_diameter_max_m);
  t.taper_per_m = s.trunk_taper_per_m * rng->Uniform(0.7, 1.3);
  t.graft_s_m = rng->Uniform(s.graft_height_min_m, s.graft_height_max_m);
  t.graft_bulge = s.graft_bulge * rng->Uniform(0.7, 1.3);
  const double height = rng->Uniform(s.tree_height_min_m, s.tree_height_max_m);
  t.canopy_bottom_m =
      rng->Uniform(s.canopy_bottom_min_m, s.canopy_bottom_max_m);
  t.lower_trunk_top_s_m = t.canopy_bottom_m + 0.05;
  t.leader_top_s_m = height - rng->Uniform(0.12, 0.3);
  const uint32_t bark_variant = rng->U32();

  // Lower trunk: 48-gon, area-equal, rings every cm up to 0.6 m.
  {
    Mesh m;
    m.material = Material::kBark;
    m.part = Part::kTrunk;
    m.tree = index;
    m.variant = bark_variant;
    std::vector<Vec3> centers;
    std::vector<double> radii;
    for (double sa = -0.08; sa < t.lower_trunk_top_s_m + 1e-9;
         sa += (sa < 0.6 ? 0.01 : 0.025)) {
      centers.push_back(t.AxisPoint(sa));
      radii.push_back(t.RadiusAt(sa));
    }
    AddTube(centers, radii, 48, true, false, &m);
    FinishBounds(&m, 0.0f);
    t.trunk_mesh = static_cast<int>(scene->meshes.size());
    scene->meshes.push_back(std::move(m));
  }
  // Leader (upper trunk) inside the canopy.
  const double r_join = t.RadiusAt(t.lower_trunk_top_s_m);
  auto leader_radius = [&](double sa) {
    const double f =
        (sa - t.canopy_bottom_m) / (t.leader_top_s_m - t.canopy_bottom_m);
    return r_join * 0.97 * (1 - f) + 0.005 * f;
  };
  Mesh wood;
  wood.material = Material::kBranch;
  wood.part = Part::kLeader;
  wood.tree = index;
  wood.variant = bark_variant;
  {
    std::vector<Vec3> centers;
    std::vector<double> radii;
    for (double sa = t.canopy_bottom_m; sa < t.leader_top_s_m + 1e-9;
         sa += 0.08) {
      centers.push_back(t.AxisPoint(sa));
      radii.push_back(leader_radius(sa));
    }
    if (centers.size() >= 2) AddTube(centers, radii, 12, true, true, &wood);
  }

  // Canopy blobs: a central spindle and a few lobes, between the canopy
  // bottom and the tree height (along z above the local ground).
  const double zb = t.base.z() + t.canopy_bottom_m;  // approx. canopy bottom
  const double zt = t.base.z() + height;
  const int nb = rng->Int(s.canopy_blobs_min, s.canopy_blobs_max);
  for (int b = 0; b < nb; ++b) {
    Ellipsoid e;
    double cz, c;
    if (b == 0) {
      c = 0.5 * (zt - zb) * rng->Uniform(0.88, 0.98);
      cz = zt - c - 0.02;
      e.semi_axes = Vec3(s.canopy_half_width_x_m * rng->Uniform(0.55, 0.8),
                         s.canopy_half_width_y_m * rng->Uniform(0.55, 0.8), c);
      e.center = t.AxisPoint((cz - t.base.z()) / t.axis.z());
    } else {
      c = rng->Uniform(0.18, 0.38) * std::min(1.0, (zt - zb) / 1.6);
      cz = rng->Uniform(zb + c, std::max(zb + c, zt - c - 0.1));
      const Vec3 on_axis = t.AxisPoint((cz - t.base.z()) / t.axis.z());
      const double side = rng->Uniform(0, 1) < 0.5 ? -1 : 1;
      e.center = on_axis +
                 Vec3(side * rng->Uniform(0.12, 0.7) * s.canopy_half_width_x_m,
                      rng->Normal(0.25) * s.canopy_half_width_y_m, 0);
      e.semi_axes = Vec3(s.canopy_half_width_x_m * rng->Uniform(0.35, 0.6),
                         s.canopy_half_width_y_m * rng->Uniform(0.45, 0.75), c);
      e.center.z() = cz;
    }
    const double yaw = rng->Uniform(-0.5, 0.5);
    e.rotation = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix();
    // Keep the lobe within the canopy across the row.
    const double max_y = s.canopy_half_width_y_m;
    const Eigen::AlignedBox3d bb = e.Bounds();
    if (bb.max().y() - t.base.y() > max_y)
      e.center.y() -= bb.max().y() - t.base.y() - max_y;
    if (t.base.y() - bb.min().y() > max_y)
      e.center.y() += t.base.y() - bb.min().y() - max_y;
    t.blobs.push_back(e);
  }
  t.canopy_volume_m3 =
      UnionVolumeByColumns(t.blobs, 0.004, &t.canopy_volume_error_m3);

  // Branches from the leader towards the lobes and along the row.
  const int nbr = rng->Int(s.branches_min, s.branches_max);
  for (int b = 0; b < nbr; ++b) {
    const double sa = rng->Uniform(
        t.canopy_bottom_m + 0.02,
        t.canopy_bottom_m + 0.8 * (t.leader_top_s_m - t.canopy_bottom_m));
    const Vec3 start = t.AxisPoint(sa);
    double az = rng->Uniform(0, 1) < 0.7
                    ? (rng->Uniform(0, 1) < 0.5 ? 0 : M_PI) + rng->Normal(0.5)
                    : rng->Uniform(0, 2 * M_PI);
    const double el = rng->Uniform(0.25, 0.9);
    const Vec3 dir(std::cos(el) * std::cos(az),
                   0.6 * std::cos(el) * std::sin(az), std::sin(el));
    const double len = rng->Uniform(0.3, 0.6) *
                       (1 - 0.5 * (sa - t.canopy_bottom_m) /
                                (t.leader_top_s_m - t.canopy_bottom_m));
    const double r0 = std::min(0.6 * leader_radius(sa), 0.016);
    std::vector<Vec3> centers;
    std::vector<double> radii;
    for (int k = 0; k <= 5; ++k) {
      const double f = k / 5.0;
      Vec3 p = start + f * len * dir.normalized();
      p.z() -= 0.18 * len * f * f;  // droop
      // Keep wood inside the canopy solid so the GT height stays foliage.
      centers.push_back(p);
      radii.push_back(r0 * (1 - f) + 0.003 * f);
    }
    AddTube(centers, radii, 6, true, true, &wood);
  }
  FinishBounds(&wood, 0.0f);

  // Leaves.
  Mesh leaves;
  leaves.material = Material::kLeaf;
  leaves.part = Part::kFoliage;
  leaves.tree = index;
  leaves.variant = rng->U32();
  leaves.two_sided_light = true;
  const Eigen::AlignedBox3d ub = UnionBounds(t.blobs);
  const uint32_t gap_seed = rng->U32();
  const int target = static_cast<int>(
      s.leaf_density_per_m3 * t.canopy_volume_m3 * (1 - s.canopy_gap_fraction));
  const double gap_threshold =
      -0.32 + 0.64 * s.canopy_gap_fraction;  // fbm is roughly in [-0.6, 0.6]
  int accepted = 0;
  std::vector<Vec3> leaf_vertices;
  for (int trial = 0; accepted < target && trial < 40 * target + 100; ++trial) {
    const Vec3 c(rng->Uniform(ub.min().x(), ub.max().x()),
                 rng->Uniform(ub.min().y(), ub.max().y()),
                 rng->Uniform(ub.min().z(), ub.max().z()));
    const double rho = MinNormalisedRadius(t.blobs, c);
    const double u = rng->Uniform(0, 1);
    if (rho >= 1) continue;
    const float gap =
        Fbm3(static_cast<float>(c.x() * 3.1), static_cast<float>(c.y() * 3.1),
             static_cast<float>(c.z() * 3.1), 3, gap_seed);
    if (gap < gap_threshold) continue;
    if (rho < 0.6 && u > 0.35) continue;  // leaves crowd the outer shell
    const double len = s.leaf_length_m * rng->Uniform(0.75, 1.25);
    const double wid = 0.55 * len;
    Vec3 outward = c - t.AxisPoint((c.z() - t.base.z()) / t.axis.z());
    outward.z() = 0;
    outward = outward.norm() > 1e-6 ? outward.normalized() : Vec3::UnitX();
    const Vec3 d =
        (rng->UnitVector() + 0.5 * outward + Vec3(0, 0, -0.35)).normalized();
    Vec3 n0 =
        (outward + Vec3(0, 0, 0.8) + 0.9 * rng->UnitVector()).normalized();
    Vec3 n = n0 - n0.dot(d) * d;
    if (n.norm() < 1e-3) continue;
    n.normalize();
    const Vec3 w = n.cross(d);
    const Vec3 p0 = c - 0.5 * len * d;
    const Vec3 v[4] = {p0, p0 + 0.42 * len * d + 0.5 * wid * w + 0.06 * len * n,
                       p0 + len * d - 0.12 * len * n,
                       p0 + 0.42 * len * d - 0.5 * wid * w + 0.06 * len * n};
    bool inside = true;
    for (const Vec3& q : v)
      inside = inside && MinNormalisedRadius(t.blobs, q) < 1;
    if (!inside) continue;
    const int first = static_cast<int>(leaves.positions.size());
    const double z_rel = std::clamp((c.z() - zb) / (zt - zb), 0.0, 1.0);
    const float ao = static_cast<float>(
        (0.3 + 0.7 * SmoothStep(0.35, 1.0, rho)) * (0.8 + 0.2 * z_rel));
    for (int k = 0; k < 4; ++k) {
      leaves.positions.push_back(v[k].cast<float>());
      leaves.ambient.push_back(ao);
      leaves.leaf_id.push_back(static_cast<uint32_t>(accepted));
      leaves.wind_weight.push_back(kLeafWindWeight[k]);
      leaf_vertices.push_back(v[k]);
    }
    leaves.triangles.emplace_back(first, first + 1, first + 2);
    leaves.triangles.emplace_back(first, first + 2, first + 3);
    ++accepted;
  }
  t.num_leaves = accepted;
  FinishBounds(&leaves, static_cast<float>(3 * s.wind_leaf_amplitude_m + 0.01));

  // Ground truth from the geometry.
  double top = -1e9;
  for (const Vec3& p : leaf_vertices) top = std::max(top, pl.SignedDistance(p));
  for (const Vec3f& p : wood.positions) {
    top = std::max(top, pl.SignedDistance(p.cast<double>()));
  }
  t.height_m = top;
  if (leaf_vertices.size() >= 4) {
    const ConvexHull hull = ComputeConvexHull(leaf_vertices);
    t.convex_hull_volume_m3 = hull.volume;
    t.convex_hull_vertices = static_cast<int>(hull.vertices.size());
  }
  {
    std::vector<Vec3> surface;
    const int ns = 1500;
    for (const Ellipsoid& e : t.blobs) {
      for (int k = 0; k < ns; ++k) {  // Fibonacci sphere
        const double z = 1 - (2 * k + 1.0) / ns;
        const double r = std::sqrt(1 - z * z);
        const double a = k * M_PI * (3 - std::sqrt(5.0));
        const Vec3 q(r * std::cos(a), r * std::sin(a), z);
        surface.push_back(e.center + e.rotation * q.cwiseProduct(e.semi_axes));
      }
    }
    t.canopy_blob_hull_volume_m3 = ComputeConvexHull(surface).volume;
  }

  scene->meshes.push_back(std::move(wood));
  scene->meshes.push_back(std::move(leaves));
  scene->trees.push_back(std::move(t));
}

void BuildPolesAndWires(Scene* scene, const std::vector<double>& xs, Rng* rng) {
  const SceneConfig& s = scene->config.scene;
  const GroundModel& g = scene->ground;
  std::vector<double> pole_x = {xs.front() - 0.6};
  if (s.pole_every_trees > 0) {
    for (size_t i = 0; i + 1 < xs.size(); ++i) {
      if ((i + 1) % s.pole_every_trees == 0) {
        pole_x.push_back(0.5 * (xs[i] + xs[i + 1]));
      }
    }
  }
  pole_x.push_back(xs.back() + 0.6);
  const uint32_t variant = rng->U32();
  for (size_t k = 0; k < pole_x.size(); ++k) {
    Pole p;
    const double y = rng->Normal(0.01);
    const double lean =
        (k == 0 ? -1 : (k + 1 == pole_x.size() ? 1 : 0)) * 4 * M_PI / 180;
    const double jitter_x = rng->Normal(0.012), jitter_y = rng->Normal(0.012);
    p.axis = Vec3(std::sin(lean) + jitter_x, jitter_y, 1).normalized();
    p.radius = 0.5 * s.pole_diameter_m * rng->Uniform(0.9, 1.1);
    p.bottom = Vec3(pole_x[k], y, g.Height(pole_x[k], y) - 0.2);
    p.length = s.pole_height_m + 0.2;
    Mesh m;
    m.material = Material::kPole;
    m.part = Part::kPole;
    m.variant = variant + static_cast<uint32_t>(k) * 7919u;
    AddTube({p.bottom, p.bottom + 0.5 * p.length * p.axis,
             p.bottom + p.length * p.axis},
            {p.radius, p.radius, p.radius * 0.97}, 20, true, true, &m);
    FinishBounds(&m, 0.0f);
    scene->meshes.push_back(std::move(m));
    scene->poles.push_back(p);
  }
  // Wires between consecutive poles, sagging.
  for (int w = 0; w < s.num_wires; ++w) {
    const double h = s.wire_lowest_m + w * s.wire_spacing_m;
    if (h > s.pole_height_m - 0.05) break;
    Mesh m;
    m.material = Material::kWire;
    m.part = Part::kWire;
    for (size_t k = 0; k + 1 < scene->poles.size(); ++k) {
      const Pole& a = scene->poles[k];
      const Pole& b = scene->poles[k + 1];
      const Vec3 pa = a.bottom + (h + 0.2) / a.axis.z() * a.axis;
      const Vec3 pb = b.bottom + (h + 0.2) / b.axis.z() * b.axis;
      const double span = (pb - pa).norm();
      const int n = std::max(2, static_cast<int>(span / 0.2));
      std::vector<Vec3> centers;
      std::vector<double> radii;
      for (int i = 0; i <= n; ++i) {
        const double f = static_cast<double>(i) / n;
        Vec3 p = pa + f * (pb - pa);
        p.z() -= 0.015 * span * 4 * f * (1 - f);
        centers.push_back(p);
        radii.push_back(0.0016);
      }
      AddTube(centers, radii, 4, false, false, &m);
    }
    FinishBounds(&m, 0.0f);
    scene->meshes.push_back(std::move(m));
  }
}

// Radius of the tree's wood (lower trunk or leader, whichever is wider) at
// s along its axis; 0 above the leader's top.
double WoodRadiusAt(const Tree& t, double s) {
  if (s > t.leader_top_s_m) return 0;
  double r = 0;
  if (s <= t.lower_trunk_top_s_m) r = t.RadiusAt(std::max(s, -0.08));
  if (s >= t.canopy_bottom_m) {  // the leader (as built in BuildTree)
    const double f =
        (s - t.canopy_bottom_m) / (t.leader_top_s_m - t.canopy_bottom_m);
    r = std::max(
        r, t.RadiusAt(t.lower_trunk_top_s_m) * 0.97 * (1 - f) + 0.005 * f);
  }
  return r;
}

// Smallest horizontal surface-to-surface gap between a stake (axis through
// `base` along `axis`, radius `r`, vertical extent `height`) and the tree's
// wood, sampled every centimetre of height.
double StakeMinGap(const Tree& t, const Vec3& base, const Vec3& axis, double r,
                   double height) {
  double best = 1e9;
  for (double dz = 0; dz <= height + 1e-9; dz += 0.01) {
    const double z = base.z() + dz;
    const Vec3 ps = base + dz / axis.z() * axis;
    const double st = (z - t.base.z()) / t.axis.z();
    const double rt = WoodRadiusAt(t, st);
    if (rt <= 0) continue;
    const Vec3 pt = t.base + st * t.axis;
    best = std::min(best, (ps - pt).head<2>().norm() - rt - r);
  }
  return best;
}

// Bamboo stakes (SceneConfig::stake_*). Drawn from their own random stream
// (one per tree), so that the rest of the scene is the same with or without
// them; nothing is drawn when stake_probability is 0.
void BuildStakes(Scene* scene) {
  const SceneConfig& s = scene->config.scene;
  if (s.stake_probability <= 0) return;
  const GroundModel& g = scene->ground;
  const uint64_t stream = SplitMix64(static_cast<uint64_t>(scene->config.seed) *
                                         0x9E3779B97F4A7C15ull +
                                     0x57A4E);
  const Vec3 directions[4] = {Vec3::UnitX(), -Vec3::UnitX(), Vec3::UnitY(),
                              -Vec3::UnitY()};
  const double min_gap = 0.005;  // never closer to the wood than 5 mm
  const double tilt_max = s.stake_tilt_max_deg * M_PI / 180;
  for (size_t i = 0; i < scene->trees.size(); ++i) {
    const Tree& t = scene->trees[i];
    Rng rng(Hash(stream, i));
    if (!(rng.Uniform(0, 1) < s.stake_probability)) continue;
    Stake k;
    k.tree = static_cast<int>(i);
    k.radius =
        0.5 * rng.Uniform(s.stake_diameter_min_m, s.stake_diameter_max_m);
    const double height =
        rng.Uniform(s.stake_height_min_m, s.stake_height_max_m);
    k.clearance = rng.Uniform(s.stake_offset_min_m, s.stake_offset_max_m);
    const int d0 = rng.Int(0, 3);
    const uint32_t variant = rng.U32();
    const Vec3 pm = t.AxisPoint(t.measurement_height_m);
    // Axis through the point at distance r_t + r + clearance from the trunk
    // axis (horizontally, at the measurement height); its base on the ground.
    auto place = [&](const Vec3& e, double clearance, const Vec3& axis,
                     Vec3* base) {
      const Vec3 q =
          pm + (t.RadiusAt(t.measurement_height_m) + k.radius + clearance) * e;
      double u = (g.Height(q.x(), q.y()) - q.z()) / axis.z();
      for (int it = 0; it < 12; ++it) {
        const Vec3 p = q + u * axis;
        u = (g.Height(p.x(), p.y()) - q.z()) / axis.z();
      }
      *base = q + u * axis;
    };
    // The drawn direction first, then the others: the first tilt (up to 40
    // draws per direction) that keeps the stake off the wood everywhere (a
    // trunk leaning towards the stake, the graft bulge).
    bool placed = false;
    double best_gap = -1e9;
    Vec3 best_axis = Vec3::UnitZ(), best_e = directions[d0];
    for (int dd = 0; dd < 4 && !placed; ++dd) {
      const Vec3 e = directions[(d0 + dd) % 4];
      for (int trial = 0; trial < 40 && !placed; ++trial) {
        const double tilt = rng.Uniform(0, tilt_max);
        const double az = rng.Uniform(0, 2 * M_PI);
        const Vec3 axis(std::sin(tilt) * std::cos(az),
                        std::sin(tilt) * std::sin(az), std::cos(tilt));
        Vec3 base;
        place(e, k.clearance, axis, &base);
        const double gap = StakeMinGap(t, base, axis, k.radius, height);
        if (gap > best_gap) {
          best_gap = gap;
          best_axis = axis;
          best_e = e;
        }
        placed = gap >= min_gap;
      }
    }
    k.axis = best_axis;
    place(best_e, k.clearance, k.axis, &k.base);
    // Small clearances against the graft bulge: move the stake out (the
    // ground truth holds the clearance actually used).
    for (int it = 0; it < 20 && !placed; ++it) {
      k.clearance += min_gap - best_gap + 1e-4;
      place(best_e, k.clearance, k.axis, &k.base);
      best_gap = StakeMinGap(t, k.base, k.axis, k.radius, height);
      placed = best_gap >= min_gap;
    }
    k.length = height / k.axis.z();
    Mesh m;
    m.material = Material::kStake;
    m.part = Part::kStake;
    m.variant = variant;
    AddTube({k.base - 0.1 * k.axis, k.base, k.Top()},
            {k.radius, k.radius, k.radius}, 16, true, true, &m);
    FinishBounds(&m, 0.0f);
    k.mesh = static_cast<int>(scene->meshes.size());
    scene->meshes.push_back(std::move(m));
    scene->stakes.push_back(k);
  }
}

void BuildWeeds(Scene* scene, const Eigen::AlignedBox2d& region, Rng* rng) {
  const SceneConfig& s = scene->config.scene;
  const GroundModel& g = scene->ground;
  const uint32_t patch_seed = rng->U32();
  const double cell = 0.1;
  const double chunk = 1.0;
  for (double cx = region.min().x(); cx < region.max().x() - 1e-9;
       cx += chunk) {
    for (double cy = region.min().y(); cy < region.max().y() - 1e-9;
         cy += chunk) {
      Mesh m;
      m.material = Material::kWeed;
      m.part = Part::kWeed;
      m.two_sided_light = true;
      m.variant = rng->U32();
      const int n = static_cast<int>(std::lround(chunk / cell));
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          const double x0 = cx + i * cell, y0 = cy + j * cell;
          const double patch = 0.5 + 0.5 * Fbm3(static_cast<float>(x0 * 0.9),
                                                static_cast<float>(y0 * 0.9),
                                                3.3f, 3, patch_seed);
          double density = s.weed_density_per_m2 * (0.2 + 1.6 * patch);
          if (std::abs(y0) < 0.45) density *= s.row_strip_weed_factor;
          const double expected = density * cell * cell;
          int count = static_cast<int>(expected);
          if (rng->Uniform(0, 1) < expected - count) ++count;
          for (int b = 0; b < count; ++b) {
            const double x = x0 + rng->Uniform(0, cell);
            const double y = y0 + rng->Uniform(0, cell);
            const Vec3 base(x, y, g.Height(x, y) - 0.005);
            const double h =
                s.weed_height_m * rng->Uniform(0.4, 1.4) * (0.6 + 0.8 * patch);
            const double lean = rng->Uniform(0, 0.6),
                         az = rng->Uniform(0, 2 * M_PI);
            const Vec3 up(std::sin(lean) * std::cos(az),
                          std::sin(lean) * std::sin(az), std::cos(lean));
            const double wa = rng->Uniform(0, 2 * M_PI);
            const Vec3 side = Vec3(std::cos(wa), std::sin(wa), 0) *
                              (0.5 * rng->Uniform(0.003, 0.009));
            const int first = static_cast<int>(m.positions.size());
            m.positions.push_back((base - side).cast<float>());
            m.positions.push_back((base + side).cast<float>());
            m.positions.push_back((base + h * up).cast<float>());
            m.ambient.push_back(0.55f);
            m.ambient.push_back(0.55f);
            m.ambient.push_back(1.0f);
            m.triangles.emplace_back(first, first + 1, first + 2);
          }
        }
      }
      if (m.triangles.empty()) continue;
      FinishBounds(&m, 0.0f);
      scene->meshes.push_back(std::move(m));
    }
  }
}

void BuildClutter(Scene* scene, Rng* rng) {
  const SceneConfig& s = scene->config.scene;
  const GroundModel& g = scene->ground;
  const int n = s.clutter_per_tree * static_cast<int>(scene->trees.size());
  for (int k = 0; k < n; ++k) {
    const double x = rng->Uniform(scene->x_min - 1.5, scene->x_max + 1.5);
    const double y = rng->Uniform(-1.8, 1.8);
    Mesh m;
    m.part = Part::kClutter;
    m.variant = rng->U32();
    if (rng->Uniform(0, 1) < 0.6) {  // a stone: displaced octahedron sphere
      m.material = Material::kStone;
      const double r = rng->Uniform(0.03, 0.09);
      const Vec3 c(x, y, g.Height(x, y) - 0.3 * r);
      const int nu = 10, nv = 6;
      for (int i = 0; i <= nv; ++i) {
        for (int j = 0; j < nu; ++j) {
          const double th = M_PI * i / nv, ph = 2 * M_PI * j / nu;
          const Vec3 d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
                       std::cos(th));
          const double rr = r * (1 + 0.25 * Fbm3(static_cast<float>(d.x() * 2),
                                                 static_cast<float>(d.y() * 2),
                                                 static_cast<float>(d.z() * 2),
                                                 2, m.variant));
          m.positions.push_back(
              (c + rr * Vec3(d.x(), d.y(), 0.6 * d.z())).cast<float>());
          m.normals.push_back(d.cast<float>());
        }
      }
      for (int i = 0; i < nv; ++i) {
        for (int j = 0; j < nu; ++j) {
          const int a = i * nu + j, b = i * nu + (j + 1) % nu;
          m.triangles.emplace_back(a, a + nu, b + nu);
          m.triangles.emplace_back(a, b + nu, b);
        }
      }
    } else {  // a fallen twig
      m.material = Material::kBranch;
      const double a = rng->Uniform(0, 2 * M_PI), len = rng->Uniform(0.2, 0.5);
      std::vector<Vec3> c;
      std::vector<double> r;
      for (int i = 0; i <= 4; ++i) {
        const double px = x + std::cos(a) * len * i / 4;
        const double py = y + std::sin(a) * len * i / 4;
        c.emplace_back(px, py, g.Height(px, py) + 0.006);
        r.push_back(0.008 - 0.001 * i);
      }
      AddTube(c, r, 6, false, true, &m);
    }
    FinishBounds(&m, 0.0f);
    scene->meshes.push_back(std::move(m));
  }
}

void BuildHedges(Scene* scene, Rng* rng) {
  const double d = scene->config.scene.neighbour_row_distance_m;
  if (d <= 0) return;
  const GroundModel& g = scene->ground;
  for (int side : {-1, 1}) {
    const uint32_t seed = rng->U32();
    const double x0 = scene->x_min - 6, x1 = scene->x_max + 6;
    for (double cx = x0; cx < x1 - 1e-9; cx += 2.0) {
      Mesh m;
      m.material = Material::kHedge;
      m.part = Part::kHedge;
      m.variant = seed;
      const double step = 0.08;
      const int nx = static_cast<int>(std::lround(2.0 / step));
      const int nz = 30;
      for (int i = 0; i <= nx; ++i) {
        const double x = cx + i * step;
        const float fx = static_cast<float>(x);
        const double top =
            2.3 + 0.45 * Fbm3(fx * 0.9f, 1.7f, side * 3.1f, 3, seed) +
            0.25 * Fbm3(fx * 4.0f, 2.9f, side * 1.3f, 2, seed + 1);
        for (int k = 0; k <= nz; ++k) {
          const double f = static_cast<double>(k) / nz;
          const double z_rel = 0.55 + f * (top - 0.55);
          const float fz = static_cast<float>(z_rel);
          const double bulge = 0.45 * std::sin(M_PI * f) *
                               (0.6 + 0.4 * Fbm3(fx * 1.5f, fz * 1.5f,
                                                 side * 7.0f, 3, seed + 2));
          const double y = side * (d - bulge * 0.6) +
                           0.12 * Fbm3(fx * 3, fz * 3, 0.5f, 2, seed + 3);
          m.positions.emplace_back(x, y, g.Height(x, y) + z_rel);
          m.normals.emplace_back(0, -side, 0.2);
          m.ambient.push_back(static_cast<float>(0.55 + 0.45 * f));
        }
      }
      for (int i = 0; i < nx; ++i) {
        for (int k = 0; k < nz; ++k) {
          const int a = i * (nz + 1) + k, b = a + 1, c = a + nz + 1, e = c + 1;
          m.triangles.emplace_back(a, c, e);
          m.triangles.emplace_back(a, e, b);
        }
      }
      // Trunks of the neighbouring row under the hedge.
      for (double tx = cx + rng->Uniform(0.2, 0.9); tx < cx + 2.0;
           tx += rng->Uniform(0.8, 1.2)) {
        const double ty = side * d;
        const double r = rng->Uniform(0.025, 0.04);
        AddTube({Vec3(tx, ty, g.Height(tx, ty) - 0.05),
                 Vec3(tx, ty, g.Height(tx, ty) + 0.8)},
                {r, r * 0.9}, 8, false, false, &m);
        while (m.ambient.size() < m.positions.size()) m.ambient.push_back(0.5f);
      }
      FinishBounds(&m, 0.0f);
      scene->meshes.push_back(std::move(m));
    }
  }
}

}  // namespace

Scene BuildScene(const SynthConfig& config) {
  config.Check();
  Scene scene;
  scene.config = config;
  const SceneConfig& s = config.scene;
  Rng rng(SplitMix64(
      static_cast<uint64_t>(config.seed) * 0x2545F4914F6CDD1Dull + 17));
  scene.ground = MakeGround(s, &rng);
  std::vector<double> xs = {0.0};
  for (int i = 1; i < s.num_trees; ++i) {
    xs.push_back(xs.back() +
                 rng.Uniform(s.tree_spacing_min_m, s.tree_spacing_max_m));
  }
  scene.x_min = xs.front();
  scene.x_max = xs.back();
  scene.far_center = Eigen::Vector2d(0.5 * (scene.x_min + scene.x_max), 0);
  for (int i = 0; i < s.num_trees; ++i) {
    const double y =
        std::clamp(rng.Normal(s.trunk_line_jitter_m),
                   -2.5 * s.trunk_line_jitter_m, 2.5 * s.trunk_line_jitter_m);
    BuildTree(&scene, i, xs[i], y, &rng);
  }
  BuildPolesAndWires(&scene, xs, &rng);
  BuildStakes(&scene);
  const double fx0 = std::floor(scene.x_min) - 6,
               fx1 = std::ceil(scene.x_max) + 6;
  BuildGroundMeshes(&scene, Eigen::AlignedBox2d(Eigen::Vector2d(fx0, -6),
                                                Eigen::Vector2d(fx1, 6)));
  const double hedge =
      s.neighbour_row_distance_m > 0 ? s.neighbour_row_distance_m - 0.3 : 3.5;
  BuildWeeds(&scene,
             Eigen::AlignedBox2d(Eigen::Vector2d(fx0 + 2, -std::floor(hedge)),
                                 Eigen::Vector2d(fx1 - 2, std::floor(hedge))),
             &rng);
  BuildClutter(&scene, &rng);
  BuildHedges(&scene, &rng);
  BuildFar(&scene, &rng);
  scene.shadow_bounds =
      Eigen::AlignedBox3d(Vec3(fx0 + 1, -(hedge + 1.2), -0.8),
                          Vec3(fx1 - 1, hedge + 1.2, s.pole_height_m + 0.5));
  return scene;
}

}  // namespace treemorph::synth
