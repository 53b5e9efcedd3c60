#include "synth/generator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <future>
#include <map>
#include <nlohmann/json.hpp>
#include <random>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/ground_truth.h"
#include "colmap_ext/row_dataset.h"
#include "synth/noise.h"
#include "synth/render.h"
#include "synth/sensor.h"
#include "synth/trajectory.h"

namespace treemorph::synth {
namespace {

// Inside the x range walked by one side (with 0.3 m margin): false only for
// the trees a region-of-interest capture or that side's one-sided coverage
// leaves out (ground truth "synth.captured_front" / "synth.captured_back").
bool TreeCapturedOnSide(const Scene& scene, const Tree& tree, int side_sign) {
  double x0, x1;
  CapturedRange(scene, side_sign, &x0, &x1);
  const double x = tree.axis_ground_point.x();
  return x >= x0 - 0.3 && x <= x1 + 0.3;
}

using Vec3 = Eigen::Vector3d;
using Json = nlohmann::json;
namespace fs = std::filesystem;

std::string Stem(int index) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "%06d", index);
  return buf;
}

Json Vec(const Vec3& v) { return Json::array({v.x(), v.y(), v.z()}); }

const char* PassName(PassKind k) {
  switch (k) {
    case PassKind::kLow:
      return "low";
    case PassKind::kTransition:
      return "transition";
    case PassKind::kHigh:
      return "high";
    case PassKind::kTurn:
      return "turn";
  }
  return "low";
}

// Per-frame visibility of each tree's trunk band, from the render.
struct TrunkView {
  int frame = 0;
  double visible_fraction = 0;
  double u_center = 0;  // pixel column of the axis at measurement height
};

// Projects a world point with the pinhole view (OpenCV pixels).
bool Project(const PinholeView& v, const Vec3& x, Eigen::Vector2d* uv) {
  const Vec3 c = v.world_from_camera.Inverse() * x;
  if (c.z() <= 0.05) return false;
  *uv =
      Eigen::Vector2d(v.fx * c.x() / c.z() + v.cx, v.fy * c.y() / c.z() + v.cy);
  return true;
}

bool InsideConvex(const std::vector<Eigen::Vector2d>& poly,
                  const Eigen::Vector2d& p) {
  int sign = 0;
  for (size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d a = poly[i], b = poly[(i + 1) % poly.size()];
    const double cr = (b - a).x() * (p - a).y() - (b - a).y() * (p - a).x();
    const int s = cr > 0 ? 1 : (cr < 0 ? -1 : 0);
    if (s == 0) continue;
    if (sign == 0) sign = s;
    if (s != sign) return false;
  }
  return true;
}

// Band quad (pixel coords): left/right silhouette at s0 and s1.
bool BandQuad(const PinholeView& v, const Tree& t, double s0, double s1,
              std::vector<Eigen::Vector2d>* quad) {
  const Vec3 c = v.world_from_camera.translation;
  Vec3 l0, r0, l1, r1;
  if (!TrunkSilhouette(c, t.AxisPoint(s0), t.axis, t.RadiusAt(s0), &l0, &r0) ||
      !TrunkSilhouette(c, t.AxisPoint(s1), t.axis, t.RadiusAt(s1), &l1, &r1)) {
    return false;
  }
  Eigen::Vector2d p[4];
  if (!Project(v, l0, &p[0]) || !Project(v, r0, &p[1]) ||
      !Project(v, r1, &p[2]) || !Project(v, l1, &p[3])) {
    return false;
  }
  *quad = {p[0], p[1], p[2], p[3]};
  return true;
}

double BandVisibility(const PinholeView& v, const RenderResult& r,
                      const Tree& t) {
  std::vector<Eigen::Vector2d> quad;
  if (!BandQuad(v, t, t.measurement_height_m - 0.04,
                t.measurement_height_m + 0.04, &quad)) {
    return 0;
  }
  const int S = r.supersample;
  Eigen::AlignedBox2d box;
  box.setEmpty();
  for (auto& q : quad) box.extend(q);
  // Whole band must be inside the image.
  if (box.min().x() < 2 || box.min().y() < 2 || box.max().x() > v.width - 3 ||
      box.max().y() > v.height - 3) {
    return 0;
  }
  int inside = 0, hit = 0;
  const int x0 = static_cast<int>(std::floor((box.min().x() + 0.5) * S));
  const int x1 = static_cast<int>(std::ceil((box.max().x() + 0.5) * S));
  const int y0 = static_cast<int>(std::floor((box.min().y() + 0.5) * S));
  const int y1 = static_cast<int>(std::ceil((box.max().y() + 0.5) * S));
  for (int y = std::max(0, y0); y < std::min(r.height, y1); ++y) {
    for (int x = std::max(0, x0); x < std::min(r.width, x1); ++x) {
      const Eigen::Vector2d p((x + 0.5) / S - 0.5, (y + 0.5) / S - 0.5);
      if (!InsideConvex(quad, p)) continue;
      ++inside;
      if (r.mesh[r.Index(x, y)] == t.trunk_mesh) ++hit;
    }
  }
  return inside >= 8 ? static_cast<double>(hit) / inside : 0;
}

LabelMeShape TrunkPolygon(const PinholeView& v, const Tree& t,
                          std::mt19937_64* rng) {
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  const double s0 = t.measurement_height_m - (0.03 + 0.02 * u(*rng));
  const double s1 = t.measurement_height_m + (0.03 + 0.02 * u(*rng));
  std::vector<Eigen::Vector2d> q;
  BandQuad(v, t, s0, s1, &q);  // q: left0, right0, right1, left1
  // Sort each pair by image column so that "left" is left in the image.
  if (q[0].x() > q[1].x()) std::swap(q[0], q[1]);
  if (q[3].x() > q[2].x()) std::swap(q[3], q[2]);
  const double ml = 3 + 4 * u(*rng), mr = 3 + 4 * u(*rng);  // drawn margins
  q[0].x() -= ml;
  q[3].x() -= ml;
  q[1].x() += mr;
  q[2].x() += mr;
  // Bottom edge (s0) is lower in the image: order the ring clockwise in the
  // image: top-left, top-right, bottom-right, bottom-left.
  std::vector<Eigen::Vector2d> ring = {q[3], q[2], q[1], q[0]};
  std::vector<Eigen::Vector2d> pts;
  const int extra = static_cast<int>(u(*rng) * 5);  // 0..4 extra vertices
  for (int e = 0; e < 4; ++e) {
    pts.push_back(ring[e]);
    if (e < extra) {
      const double f = 0.35 + 0.3 * u(*rng);
      pts.push_back(ring[e] + f * (ring[(e + 1) % 4] - ring[e]));
    }
  }
  LabelMeShape s;
  s.label = "trunk:" + t.id;
  s.kind = AnnotationKind::kTrunk;
  s.tree_id = t.id;
  s.shape_type = "polygon";
  for (Eigen::Vector2d p : pts) {
    p += 1.2 * Eigen::Vector2d(n(*rng), n(*rng));
    p.x() = std::clamp(p.x(), 0.0, v.width - 1.0);
    p.y() = std::clamp(p.y(), 0.0, v.height - 1.0);
    // LabelMe stores what the tool clicked: round to 0.1 px like a zoomed view.
    s.points.emplace_back(std::round(p.x() * 10) / 10,
                          std::round(p.y() * 10) / 10);
  }
  return s;
}

// Ground rectangle over the local ground on the camera's side of the tree.
bool GroundRectangle(const PinholeView& v, const Tree& t, int side_sign,
                     std::mt19937_64* rng, LabelMeShape* s) {
  std::uniform_real_distribution<double> u(0, 1);
  const Vec3 nrm = t.local_ground.normal;
  const Vec3 ex = (Vec3::UnitX() - Vec3::UnitX().dot(nrm) * nrm).normalized();
  const Vec3 ey = nrm.cross(ex) * side_sign;  // towards the camera side
  Eigen::AlignedBox2d box;
  box.setEmpty();
  // Around the trunk base, mostly on the camera's side (the part a person
  // sees and marks; the rectangle may include the trunk).
  const double a = 0.3 + 0.15 * u(*rng), b0 = -0.45 + 0.15 * u(*rng),
               b1 = 0.25 + 0.2 * u(*rng);
  for (int i = 0; i <= 4; ++i) {
    for (int j = 0; j <= 4; ++j) {
      const Vec3 p =
          t.base + (-a + 2 * a * i / 4) * ex + (b0 + (b1 - b0) * j / 4) * ey;
      Eigen::Vector2d uv;
      if (!Project(v, p, &uv)) return false;
      box.extend(uv);
    }
  }
  const Eigen::Vector2d lo = box.min().cwiseMax(Eigen::Vector2d(0, 0));
  const Eigen::Vector2d hi =
      box.max().cwiseMin(Eigen::Vector2d(v.width - 1, v.height - 1));
  if ((hi - lo).minCoeff() < 20) return false;
  s->label = "ground:" + t.id;
  s->kind = AnnotationKind::kGround;
  s->tree_id = t.id;
  s->shape_type = "rectangle";
  s->points = {Eigen::Vector2d(std::round(lo.x()), std::round(lo.y())),
               Eigen::Vector2d(std::round(hi.x()), std::round(hi.y()))};
  return true;
}

PinholeView ViewFor(const Rig& rig, const Rigid3d& pose) {
  PinholeView v;
  v.fx = rig.color.params[0];
  v.fy = rig.color.params[1];
  v.cx = rig.color.params[2];
  v.cy = rig.color.params[3];
  v.width = rig.color.width;
  v.height = rig.color.height;
  v.world_from_camera = pose;
  return v;
}

struct SideJob {
  std::string name;  // "front" / "back"
  int side_sign = 1;
  std::vector<CameraSample> samples;
  int first_index = 0;  // stem numbering (continuous for a loop)
  double time_offset = 0;
  const LightConfig* light = nullptr;
};

}  // namespace

bool TrunkSilhouette(const Vec3& c, const Vec3& p, const Vec3& a, double r,
                     Vec3* left, Vec3* right) {
  Vec3 w = c - p;
  w -= w.dot(a) * a;
  const double d = w.norm();
  if (d <= r) return false;
  const Vec3 wh = w / d;
  const Vec3 e = a.cross(wh);
  const Vec3 mid = p + (r * r / d) * wh;
  const double h = r * std::sqrt(1 - r * r / (d * d));
  *left = mid + h * e;
  *right = mid - h * e;
  return true;
}

Rig MakeRig(const SynthConfig& config) {
  const CaptureConfig& c = config.capture;
  const SensorConfig& s = config.sensor;
  Rig rig;
  const double f =
      0.5 * c.height / std::tan(0.5 * c.vertical_fov_deg * M_PI / 180);
  const double k = c.width / 640.0;
  rig.color.model = CameraModelId::kPinhole;
  rig.color.width = c.width;
  rig.color.height = c.height;
  rig.color.params = {f, f * 1.0008, 0.5 * (c.width - 1) + 1.7 * k,
                      0.5 * (c.height - 1) - 1.1 * k};
  rig.ir.model = CameraModelId::kPinhole;
  rig.ir.width = c.width;
  rig.ir.height = c.height;
  const double fi = f * s.ir_focal_ratio;
  rig.ir.params = {fi, fi, 0.5 * (c.width - 1) - 0.8 * k,
                   0.5 * (c.height - 1) + 0.6 * k};
  rig.has_ir = true;
  rig.ir_from_color =
      Rigid3d(Eigen::Quaterniond::Identity(), Vec3(s.ir_offset_x_m, 0, 0));
  rig.depth_scale = s.depth_scale;
  rig.stereo_baseline_m = s.stereo_baseline_m;
  rig.fps = c.fps;
  return rig;
}

GenerateReport GenerateRow(
    const SynthConfig& config, const std::string& output_dir, bool overwrite,
    const std::function<void(const std::string&)>& progress) {
  const auto start = std::chrono::steady_clock::now();
  config.Check();
  auto say = [&](const std::string& m) {
    if (progress) progress(m);
  };
  if (output_dir.empty()) throw InputError("--output", "is empty");
  {
    std::error_code ec;
    if (fs::exists(output_dir, ec)) {
      RequireInput(fs::is_directory(output_dir, ec), output_dir,
                   "exists and is not a folder");
      RequireInput(
          overwrite || fs::is_empty(output_dir, ec), output_dir,
          "exists and is not empty (pass --overwrite 1 to replace it)");
    }
  }
  const Scene scene = BuildScene(config);
  const Rig rig = MakeRig(config);
  const CaptureConfig& cap = config.capture;
  say("scene: " + std::to_string(scene.trees.size()) + " trees, " +
      std::to_string(scene.meshes.size()) + " meshes");

  std::vector<SideJob> jobs(2);
  jobs[0].name = "front";
  jobs[0].side_sign = 1;
  jobs[1].name = "back";
  jobs[1].side_sign = -1;
  if (cap.loop) {
    const std::vector<CameraSample> loop = MakeLoopTrajectory(scene);
    const size_t n = cap.frames_per_side;
    jobs[0].samples.assign(loop.begin(), loop.begin() + n);
    jobs[1].samples.assign(loop.begin() + n, loop.end());
    jobs[1].first_index = static_cast<int>(n);
    jobs[0].light = jobs[1].light = &cap.front_light;
  } else {
    jobs[0].samples = MakeSideTrajectory(scene, 1);
    jobs[1].samples = MakeSideTrajectory(scene, -1);
    jobs[1].time_offset = 1000.0;  // another recording: other wind phases
    jobs[0].light = &cap.front_light;
    jobs[1].light = &cap.back_light;
  }

  GenerateReport report;
  GroundTruth gt;
  const double ir_focal = rig.ir.params[0];
  const uint64_t seed = static_cast<uint64_t>(config.seed);

  WriteFolderAtomically(output_dir, [&](const std::string& root) {
    WriteRig(root + "/rig.json", rig);
    Json frames_info = Json::object();
    for (SideJob& job : jobs) {
      const std::string side_dir = root + "/" + job.name;
      fs::create_directories(side_dir + "/color");
      fs::create_directories(side_dir + "/depth");
      fs::create_directories(side_dir + "/annotations");
      const Lighting lighting0 =
          MakeLighting(*job.light, static_cast<uint32_t>(Hash(seed, 0xC10D)));
      ShadowMap shadow;
      Lighting lighting = lighting0;
      if (job.light->shadows) {
        shadow = RenderShadowMap(scene, lighting0, config.threads);
        lighting.shadow = &shadow;
      }
      std::vector<std::vector<TrunkView>> trunk_views(scene.trees.size());
      std::vector<GroundTruthCamera>& cams = gt.cameras[job.name];
      std::future<void> pending;
      Json passes = Json::object();
      const uint64_t side_seed = Hash(seed, job.side_sign > 0 ? 1 : 2);
      for (size_t k = 0; k < job.samples.size(); ++k) {
        const CameraSample& cs = job.samples[k];
        const int index = job.first_index + static_cast<int>(k);
        const std::string stem = Stem(index);
        const PinholeView view = ViewFor(rig, cs.world_from_camera);
        const double t = cs.time_s + job.time_offset;
        const RenderResult render =
            RenderFrame(scene, view, t, lighting, config.sensor.supersample,
                        config.threads);
        const double exposure =
            1.25 *
            (1 + cap.exposure_variation * (0.7 * std::sin(0.37 * t + 1.3) +
                                           0.3 * std::sin(1.9 * t)));
        const uint64_t frame_seed =
            Hash(side_seed, static_cast<uint64_t>(index));
        cv::Mat color =
            ColorFromRender(render, exposure, config.sensor.color_noise_sigma,
                            Hash(frame_seed, 1));
        cv::Mat depth = DepthFromRender(render, config.sensor, ir_focal,
                                        Hash(frame_seed, 2));
        if (cs.pass == PassKind::kLow || cs.pass == PassKind::kTurn) {
          for (size_t ti = 0; ti < scene.trees.size(); ++ti) {
            const Tree& tree = scene.trees[ti];
            Eigen::Vector2d uv;
            if (!Project(view, tree.AxisPoint(tree.measurement_height_m), &uv))
              continue;
            if (uv.x() < 0.12 * view.width || uv.x() > 0.88 * view.width ||
                uv.y() < 0.08 * view.height || uv.y() > 0.95 * view.height) {
              continue;
            }
            TrunkView tv;
            tv.frame = static_cast<int>(k);
            tv.u_center = uv.x();
            tv.visible_fraction = BandVisibility(view, render, tree);
            trunk_views[ti].push_back(tv);
          }
        }
        if (pending.valid()) pending.get();
        pending = std::async(
            std::launch::async, [side_dir, stem, color = std::move(color),
                                 depth = std::move(depth), &config]() {
              WriteColorImage(side_dir + "/color/" + stem + ".png", color);
              WriteDepthPng(side_dir + "/depth/" + stem + ".png", depth,
                            config.sensor.depth_scale);
            });
        GroundTruthCamera cam;
        cam.frame = stem;
        cam.world_from_camera = cs.world_from_camera;
        cams.push_back(cam);
        const char* pass = PassName(cs.pass);
        if (!passes.contains(pass)) passes[pass] = Json::array({stem, stem});
        passes[pass][1] = stem;
        if ((k + 1) % 25 == 0 || k + 1 == job.samples.size()) {
          say(job.name + ": " + std::to_string(k + 1) + "/" +
              std::to_string(job.samples.size()) + " frames");
        }
      }
      if (pending.valid()) pending.get();
      frames_info[job.name] = passes;
      if (job.side_sign > 0) {
        report.frames_front = static_cast<int>(job.samples.size());
      } else {
        report.frames_back = static_cast<int>(job.samples.size());
      }

      // Annotations, as a person would draw them.
      std::map<int, LabelMeFile> files;
      for (size_t ti = 0; ti < scene.trees.size(); ++ti) {
        const Tree& tree = scene.trees[ti];
        // Trees outside a region-of-interest capture or outside this side's
        // stretch are not annotated on this side, even where they show at
        // the edge of its first or last frames.
        if (!TreeCapturedOnSide(scene, tree, job.side_sign)) continue;
        std::mt19937_64 rng(Hash(side_seed, 0xA770 + ti));
        std::uniform_real_distribution<double> u(0, 1);
        std::vector<TrunkView> cand;
        for (const TrunkView& tv : trunk_views[ti]) {
          if (tv.visible_fraction >= 0.97) cand.push_back(tv);
        }
        std::sort(
            cand.begin(), cand.end(),
            [&](const TrunkView& a, const TrunkView& b) {
              const double da = std::abs(a.u_center - 0.5 * rig.color.width);
              const double db = std::abs(b.u_center - 0.5 * rig.color.width);
              return da != db ? da < db : a.frame < b.frame;
            });
        const int want = u(rng) < 0.5 ? 3 : 4;
        std::vector<int> chosen;
        for (const TrunkView& tv : cand) {
          bool far_enough = true;
          for (int c : chosen)
            far_enough = far_enough && std::abs(c - tv.frame) >= 2;
          if (!far_enough) continue;
          chosen.push_back(tv.frame);
          if (static_cast<int>(chosen.size()) == want) break;
        }
        std::sort(chosen.begin(), chosen.end());
        const bool captured = !trunk_views[ti].empty();
        if (captured && chosen.size() < 3) {
          report.warnings.push_back(job.name + " " + tree.id + ": only " +
                                    std::to_string(chosen.size()) +
                                    " frames with the trunk band unoccluded");
        }
        for (int f : chosen) {
          const PinholeView view =
              ViewFor(rig, job.samples[f].world_from_camera);
          files[f].shapes.push_back(TrunkPolygon(view, tree, &rng));
          ++report.trunk_annotations;
        }
        // Ground: 1-2 frames with the tree near the image centre.
        if (!captured) continue;
        std::vector<TrunkView> gc = trunk_views[ti];
        std::sort(
            gc.begin(), gc.end(), [&](const TrunkView& a, const TrunkView& b) {
              const double da = std::abs(a.u_center - 0.5 * rig.color.width);
              const double db = std::abs(b.u_center - 0.5 * rig.color.width);
              return da != db ? da < db : a.frame < b.frame;
            });
        const int want_ground = u(rng) < 0.5 ? 1 : 2;
        int got = 0;
        int last = -100;
        for (const TrunkView& tv : gc) {
          if (got == want_ground) break;
          if (std::abs(tv.frame - last) < 3) continue;
          const PinholeView view =
              ViewFor(rig, job.samples[tv.frame].world_from_camera);
          LabelMeShape s;
          if (!GroundRectangle(view, tree, job.side_sign, &rng, &s)) continue;
          files[tv.frame].shapes.push_back(s);
          ++report.ground_annotations;
          ++got;
          last = tv.frame;
        }
      }
      for (auto& [f, file] : files) {
        const std::string stem = Stem(job.first_index + f);
        file.image_path = "../color/" + stem + ".png";
        file.image_width = rig.color.width;
        file.image_height = rig.color.height;
        WriteLabelMe(side_dir + "/annotations/" + stem + ".json", file);
      }
    }

    // Ground truth.
    for (const Tree& t : scene.trees) {
      GroundTruthTree g;
      g.id = t.id;
      GroundTruthTrunk trunk;
      trunk.base = t.base;
      trunk.axis = t.axis;
      trunk.diameter_m = t.DiameterAtMeasurementHeight();
      trunk.measurement_height_m = t.measurement_height_m;
      g.trunk = trunk;
      g.height_m = t.height_m;
      g.canopy_volume_m3 = t.canopy_volume_m3;
      g.canopy_convex_hull_volume_m3 = t.convex_hull_volume_m3;
      Plane plane = t.local_ground;
      plane.point = t.base;
      g.ground = plane;
      Json blobs = Json::array();
      for (const Ellipsoid& e : t.blobs) {
        Json r = Json::array();
        for (int i = 0; i < 3; ++i) {
          r.push_back(Json::array(
              {e.rotation(i, 0), e.rotation(i, 1), e.rotation(i, 2)}));
        }
        blobs.push_back({{"center", Vec(e.center)},
                         {"semi_axes", Vec(e.semi_axes)},
                         {"rotation", r}});
      }
      Json extra = {
          {"synth",
           {{"captured", TreeCapturedOnSide(scene, t, 1) ||
                             TreeCapturedOnSide(scene, t, -1)},
            {"captured_front", TreeCapturedOnSide(scene, t, 1)},
            {"captured_back", TreeCapturedOnSide(scene, t, -1)},
            {"trunk_radius_at_measurement_m",
             t.RadiusAt(t.measurement_height_m)},
            {"trunk_taper_per_m", t.taper_per_m},
            {"graft_union_height_m", t.graft_s_m},
            {"graft_union_diameter_m", 2 * t.RadiusAt(t.graft_s_m)},
            {"canopy_bottom_m", t.canopy_bottom_m},
            {"canopy_volume_integration_error_m3", t.canopy_volume_error_m3},
            {"canopy_blob_hull_volume_m3", t.canopy_blob_hull_volume_m3},
            {"convex_hull_vertices", t.convex_hull_vertices},
            {"num_leaves", t.num_leaves},
            {"local_ground_fit_radius_m", t.local_ground_radius_m},
            {"local_ground_fit_rms_m", t.local_ground_rms_m},
            {"canopy_blobs", blobs}}}};
      g.extra_json = extra.dump();
      gt.trees.push_back(g);
    }
    Json poles = Json::array();
    for (const Pole& p : scene.poles) {
      poles.push_back({{"bottom", Vec(p.bottom)},
                       {"axis", Vec(p.axis)},
                       {"diameter_m", 2 * p.radius},
                       {"length_m", p.length}});
    }
    Json stakes = Json::array();
    for (const Stake& k : scene.stakes) {
      stakes.push_back({{"tree", scene.trees[k.tree].id},
                        {"base", Vec(k.base)},
                        {"top", Vec(k.Top())},
                        {"diameter_m", 2 * k.radius},
                        {"clearance_m", k.clearance}});
    }
    // The thread count does not change a byte of the output: leave it out.
    Json config_json = Json::parse(ConfigToJson(config));
    config_json.erase("threads");
    Json top = {{"synth",
                 {{"generator", "treemorph synth"},
                  {"config", config_json},
                  {"passes", frames_info},
                  {"depth_noise",
                   "sigma_z = z^2 * sensor.disparity_sigma_px / (ir.fx * "
                   "stereo_baseline_m)"},
                  {"poles", poles},
                  {"stakes", stakes}}}};
    gt.extra_json = top.dump();
    WriteGroundTruth(root + "/ground_truth.json", gt);
  });
  report.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return report;
}

int WriteTruthClouds(const SynthConfig& config, const std::string& dir) {
  const Scene scene = BuildScene(config);
  std::error_code ec;
  fs::create_directories(dir, ec);
  RequireInput(!ec && fs::is_directory(dir), dir, "cannot create the folder");
  for (size_t i = 0; i < scene.trees.size(); ++i) {
    std::vector<std::pair<Eigen::Vector3f, uint8_t>> points;
    for (const Mesh& mesh : scene.meshes) {
      if (mesh.tree != static_cast<int>(i)) continue;
      if (mesh.part != Part::kTrunk && mesh.part != Part::kLeader &&
          mesh.part != Part::kBranch && mesh.part != Part::kFoliage) {
        continue;
      }
      for (const Eigen::Vector3f& p : mesh.positions) {
        points.emplace_back(p, static_cast<uint8_t>(mesh.part));
      }
    }
    WriteFileAtomically(
        dir + "/" + scene.trees[i].id + ".ply", [&](std::ostream& out) {
          out << "ply\nformat binary_little_endian 1.0\n"
              << "comment treemorph synth truth cloud of " << scene.trees[i].id
              << " (world frame, rest positions; part: 1 trunk, 2 leader, "
                 "3 branch, 4 foliage)\n"
              << "element vertex " << points.size() << "\n"
              << "property float x\nproperty float y\nproperty float z\n"
              << "property uchar part\nend_header\n";
          for (const auto& [p, part] : points) {
            out.write(reinterpret_cast<const char*>(p.data()), 12);
            out.write(reinterpret_cast<const char*>(&part), 1);
          }
        });
  }
  return static_cast<int>(scene.trees.size());
}

}  // namespace treemorph::synth
