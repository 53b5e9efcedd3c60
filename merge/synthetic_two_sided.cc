#include "merge/synthetic_two_sided.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/pixel_convention.h"

namespace treemorph {

namespace {

constexpr double kDeg = M_PI / 180.0;

double GroundHeight(double x, double y) {
  return 0.02 * x + 0.01 * y + 0.015 * std::sin(1.3 * x);
}

Eigen::Vector3d GroundNormal(double x, double y) {
  const double dzdx = 0.02 + 0.015 * 1.3 * std::cos(1.3 * x);
  const double dzdy = 0.01;
  return Eigen::Vector3d(-dzdx, -dzdy, 1.0).normalized();
}

// Dense surface samples of every frame of both sides (see the header).
void AddSurfaceSamples(const SyntheticTwoSidedOptions& o, std::mt19937_64* rng,
                       SyntheticTwoSidedScene* scene) {
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  auto u = [&](double a, double b) { return a + (b - a) * uni(*rng); };
  // Leaves: uniform in an ellipsoid above each trunk.
  std::vector<std::vector<Eigen::Vector3d>> leaves(scene->trees.size());
  for (size_t i = 0; i < scene->trees.size(); ++i) {
    const Eigen::Vector3d centre =
        scene->trees[i].base + Eigen::Vector3d(0, 0, 1.25);
    while (static_cast<int>(leaves[i].size()) < o.canopy_leaves_per_tree) {
      const Eigen::Vector3d e(u(-1, 1), u(-1, 1), u(-1, 1));
      if (e.squaredNorm() > 1) continue;
      leaves[i].push_back(
          centre + Eigen::Vector3d(0.45 * e.x(), 0.35 * e.y(), 0.35 * e.z()));
    }
  }
  CameraIntrinsics intr = scene->rig.color;
  intr.params = scene->front.cameras.front().params;
  const double x_lo = scene->trees.front().base.x() - 1.5;
  const double x_hi = scene->trees.back().base.x() + 1.5;
  for (int side = 0; side < 2; ++side) {
    const Reconstruction& rec = side == 0 ? scene->front : scene->back;
    const Rigid3d side_from_world =
        side == 0 ? Rigid3d() : scene->back_from_world;
    std::vector<ObjectObservation>& out =
        side == 0 ? scene->front_surface : scene->back_surface;
    for (const auto& im : rec.images) {
      const Rigid3d cam_from_world = im.cam_from_world * side_from_world;
      const Eigen::Vector3d c = cam_from_world.Inverse().translation;
      ObjectObservation ob;
      ob.image_name = im.name;
      const int wanted = o.surface_points_per_frame;
      for (int attempt = 0;
           attempt < 30 * wanted &&
           static_cast<int>(ob.points_in_camera.size()) < wanted;
           ++attempt) {
        const double pick = uni(*rng);
        Eigen::Vector3d x;
        if (pick < 0.45) {  // ground of the row strip
          const double gx = std::clamp(c.x() + u(-3, 3), x_lo, x_hi);
          const double gy = u(-1.5, 1.5);
          x = Eigen::Vector3d(gx, gy, GroundHeight(gx, gy));
        } else {
          // A tree near the frame.
          const size_t i = static_cast<size_t>(std::min<double>(
              scene->trees.size() - 1, uni(*rng) * scene->trees.size()));
          const SyntheticTree& t = scene->trees[i];
          if (std::abs(t.base.x() - c.x()) > 3.0) continue;
          if (pick < 0.7) {  // trunk, the half facing the camera
            const Eigen::Vector3d e1 =
                t.axis.cross(Eigen::Vector3d::UnitX()).normalized();
            const Eigen::Vector3d e2 = t.axis.cross(e1).normalized();
            const double phi = u(0, 2 * M_PI);
            const Eigen::Vector3d radial =
                std::cos(phi) * e1 + std::sin(phi) * e2;
            x = t.base + u(0.0, 0.8) * t.axis + t.radius * radial;
            if (radial.dot(c - x) <= 0) continue;
          } else {  // canopy leaf
            x = leaves[i][static_cast<size_t>(uni(*rng) * leaves[i].size()) %
                          leaves[i].size()];
          }
        }
        const Eigen::Vector3d xc = cam_from_world * x;
        if (xc.z() < 0.3 || xc.z() > 6.0) continue;
        Eigen::Vector2d uv;
        if (!intr.ImageFromCamera(xc, &uv)) continue;
        if (uv.x() < 0 || uv.y() < 0 || uv.x() > intr.width ||
            uv.y() > intr.height)
          continue;
        const double z = xc.z() + o.depth_noise_m * gauss(*rng);
        ob.points_in_camera.push_back(xc * (z / xc.z()));
      }
      out.push_back(std::move(ob));
    }
  }
}

}  // namespace

void SyntheticTwoSidedOptions::Check() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0)) {
      throw std::invalid_argument(std::string("SyntheticTwoSidedOptions.") +
                                  name + " must be positive");
    }
  };
  if (num_trees < 2) {
    throw std::invalid_argument(
        "SyntheticTwoSidedOptions.num_trees must be at least 2");
  }
  positive(tree_spacing_m, "tree_spacing_m");
  positive(camera_distance_m, "camera_distance_m");
  positive(camera_step_m, "camera_step_m");
  positive(annotate_within_m, "annotate_within_m");
  positive(ground_t_s_m, "ground_t_s_m");
  if (!(trunk_band_min_m >= 0 && trunk_band_max_m > trunk_band_min_m)) {
    throw std::invalid_argument(
        "SyntheticTwoSidedOptions.trunk_band_min_m / trunk_band_max_m must "
        "satisfy 0 <= min < max");
  }
  if (!(semantic_frame_noise_m >= 0)) {
    throw std::invalid_argument(
        "SyntheticTwoSidedOptions.semantic_frame_noise_m must be >= 0");
  }
  if (!(semantic_noise_along_ray_m >= 0)) {
    throw std::invalid_argument(
        "SyntheticTwoSidedOptions.semantic_noise_along_ray_m must be >= 0");
  }
  if (surface_points_per_frame < 0 || canopy_leaves_per_tree < 1) {
    throw std::invalid_argument(
        "SyntheticTwoSidedOptions.surface_points_per_frame must be >= 0 and "
        "canopy_leaves_per_tree at least 1");
  }
  if (feature_points_per_tree < 1 || semantic_points_per_frame < 1) {
    throw std::invalid_argument(
        "SyntheticTwoSidedOptions point counts must be at least 1");
  }
}

SyntheticTwoSidedScene MakeSyntheticTwoSidedScene(
    const SyntheticTwoSidedOptions& o) {
  o.Check();
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  auto u = [&](double a, double b) { return a + (b - a) * uni(rng); };

  SyntheticTwoSidedScene scene;
  Rig& rig = scene.rig;
  rig.color.model = CameraModelId::kPinhole;
  rig.color.width = 640;
  rig.color.height = 480;
  rig.color.params = {500.0, 500.0, 319.5, 239.5};
  rig.ir = rig.color;
  rig.ir_from_color.translation = Eigen::Vector3d(-0.05, 0, 0);
  rig.has_ir = true;
  rig.stereo_baseline_m = 0.05;

  ModelCamera camera;
  camera.camera_id = 1;
  camera.model_id = static_cast<int>(CameraModelId::kPinhole);
  camera.width = 640;
  camera.height = 480;
  camera.params =
      CameraParamsColmapFromOpenCv(CameraModelId::kPinhole, rig.color.params);
  CameraIntrinsics colmap_intr = rig.color;
  colmap_intr.params = camera.params;

  // Trees.
  for (int i = 0; i < o.num_trees; ++i) {
    SyntheticTree t;
    char id[16];
    std::snprintf(id, sizeof(id), "T-%02d", i + 1);
    t.id = id;
    const double x = i * o.tree_spacing_m + u(-0.1, 0.1);
    const double y = u(-0.03, 0.03);
    t.base = Eigen::Vector3d(x, y, GroundHeight(x, y));
    const double tilt = u(0, o.max_tilt_deg) * kDeg, dir = u(0, 2 * M_PI);
    t.axis = Eigen::Vector3d(std::sin(tilt) * std::cos(dir),
                             std::sin(tilt) * std::sin(dir), std::cos(tilt));
    t.radius = u(0.025, 0.04);
    t.ground.point = t.base;
    t.ground.normal = GroundNormal(x, y);
    scene.trees.push_back(t);
  }

  // Back frame: an arbitrary rigid transform (turned around, shifted).
  scene.back_from_world =
      Rigid3d(Eigen::Matrix3d(
                  Eigen::AngleAxisd(u(2.5, 3.5), Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(u(-0.2, 0.2), Eigen::Vector3d::UnitX())),
              Eigen::Vector3d(u(-5, 5), u(-5, 5), u(-2, 2)));

  const double x_min = -o.margin_m;
  const double x_max = (o.num_trees - 1) * o.tree_spacing_m + o.margin_m;
  for (int side = 0; side < 2; ++side) {
    const double sy = side == 0 ? 1.0 : -1.0;  // cameras at y = sy * d
    Reconstruction& rec = side == 0 ? scene.front : scene.back;
    SideSemantics& sem =
        side == 0 ? scene.front_semantics : scene.back_semantics;
    std::vector<DepthObservation>& depth =
        side == 0 ? scene.front_depth : scene.back_depth;
    const Rigid3d side_from_world =
        side == 0 ? Rigid3d() : scene.back_from_world;
    sem.side = side == 0 ? "front" : "back";
    rec.cameras.push_back(camera);

    // Cameras (true poses, world).
    std::vector<Rigid3d> cam_from_world;
    const Eigen::Vector3d forward =
        Eigen::Vector3d(0, -sy * std::cos(o.camera_pitch_deg * kDeg),
                        -std::sin(o.camera_pitch_deg * kDeg));
    const Eigen::Vector3d right = Eigen::Vector3d(-sy, 0, 0);
    const Eigen::Vector3d down = forward.cross(right);
    Eigen::Matrix3d world_r_cam;
    world_r_cam << right, down, forward;
    int k = 0;
    for (double x = x_min; x <= x_max + 1e-9; x += o.camera_step_m, ++k) {
      const Eigen::Vector3d c(x, sy * o.camera_distance_m, o.camera_height_m);
      const Rigid3d world_from_cam(world_r_cam, c);
      cam_from_world.push_back(world_from_cam.Inverse());
      ModelImage im;
      im.image_id = static_cast<image_t>(k + 1);
      im.camera_id = 1;
      char name[32];
      std::snprintf(name, sizeof(name), "%06d.png", k);
      im.name = name;
      im.cam_from_world = cam_from_world.back() * side_from_world.Inverse();
      rec.images.push_back(im);
    }

    // Feature points: trunk, ground and canopy on this side of each tree.
    point3D_t next_id = 1;
    for (const auto& t : scene.trees) {
      const Eigen::Vector3d e1 =
          t.axis.cross(Eigen::Vector3d::UnitX()).normalized();
      const Eigen::Vector3d e2 = t.axis.cross(e1).normalized();
      for (int n = 0; n < o.feature_points_per_tree; ++n) {
        Eigen::Vector3d x;
        const int kind = n % 3;
        if (kind == 0) {  // trunk surface facing this side
          Eigen::Vector3d radial;
          do {
            const double phi = u(0, 2 * M_PI);
            radial = std::cos(phi) * e1 + std::sin(phi) * e2;
          } while (radial.y() * sy < 0.4);
          x = t.base + u(0.05, 0.7) * t.axis + t.radius * radial;
        } else if (kind == 1) {  // ground on this side
          const double gx = t.base.x() + u(-0.5, 0.5), gy = sy * u(0.1, 1.0);
          x = Eigen::Vector3d(gx, gy, GroundHeight(gx, gy));
        } else {  // canopy
          x = t.base +
              Eigen::Vector3d(u(-0.4, 0.4), sy * u(0.0, 0.4), u(0.9, 1.6));
        }
        ModelPoint3D p;
        p.point3D_id = next_id;
        p.xyz = side_from_world * x;
        p.rgb[0] = 120;
        p.rgb[1] = 100;
        p.rgb[2] = 80;
        p.error = o.pixel_noise_px;
        std::vector<std::pair<size_t, Eigen::Vector2d>> obs;
        for (size_t c = 0; c < cam_from_world.size(); ++c) {
          const Eigen::Vector3d xc = cam_from_world[c] * x;
          if (xc.z() < 0.3 || xc.z() > 6.0) continue;
          Eigen::Vector2d uv;
          if (!colmap_intr.ImageFromCamera(xc, &uv)) continue;
          if (uv.x() < 2 || uv.y() < 2 || uv.x() > 638 || uv.y() > 478)
            continue;
          obs.emplace_back(c, uv);
        }
        if (obs.size() < 2) continue;
        for (const auto& [c, uv_true] : obs) {
          const Eigen::Vector2d uv =
              uv_true +
              o.pixel_noise_px * Eigen::Vector2d(gauss(rng), gauss(rng));
          ModelImage& im = rec.images[c];
          ModelPoint2D p2;
          p2.xy = uv;
          p2.point3D_id = next_id;
          const point2D_t idx = static_cast<point2D_t>(im.points2D.size());
          im.points2D.push_back(p2);
          p.track.push_back({im.image_id, idx});
          // Depth: the keypoint back-projected with the measured depth.
          const Eigen::Vector3d xc = cam_from_world[c] * x;
          const double z = xc.z() + o.depth_noise_m * gauss(rng);
          DepthObservation d;
          d.image_index = c;
          d.point2D_idx = idx;
          d.point3D_id = next_id;
          d.uv_opencv = OpenCvFromColmapPixel(uv);
          d.depth_m = z;
          const Eigen::Vector2d xy = colmap_intr.CameraFromImage(uv);
          d.x_color = Eigen::Vector3d(xy.x() * z, xy.y() * z, z);
          depth.push_back(d);
        }
        rec.points3D.push_back(p);
        ++next_id;
      }
    }

    // Semantic objects: fits (exact, in the side frame) and annotated depth
    // points (camera coordinates, noisy) of the frames near each tree.
    for (const auto& t : scene.trees) {
      TrunkObject trunk;
      trunk.tree_id = t.id;
      trunk.measurement_height_m = t.measurement_height_m;
      Cylinder cyl;
      cyl.point = t.base + t.measurement_height_m * t.axis;
      cyl.axis = t.axis;
      cyl.radius = t.radius;
      trunk.cylinder = cyl;
      trunk.cylinder.point = side_from_world * cyl.point;
      trunk.cylinder.axis = side_from_world.RotationMatrix() * cyl.axis;
      GroundObject ground;
      ground.tree_id = t.id;
      ground.plane.point = side_from_world * t.ground.point;
      ground.plane.normal = side_from_world.RotationMatrix() * t.ground.normal;
      ground.t_s = o.ground_t_s_m;  // default: 3 sigma of the semantic noise
      const Eigen::Vector3d e1 =
          t.axis.cross(Eigen::Vector3d::UnitX()).normalized();
      const Eigen::Vector3d e2 = t.axis.cross(e1).normalized();
      const Eigen::Vector3d g1 = t.ground.normal.unitOrthogonal();
      const Eigen::Vector3d g2 = t.ground.normal.cross(g1);
      for (size_t c = 0; c < cam_from_world.size(); ++c) {
        const Eigen::Vector3d centre = cam_from_world[c].Inverse().translation;
        if (std::abs(centre.x() - t.base.x()) > o.annotate_within_m) continue;
        ObjectObservation to, go;
        to.image_name = go.image_name = rec.images[c].name;
        // The frame's error common to its points (a depth offset along the
        // rays), drawn only when asked for (other scenes stay unchanged).
        const double frame_offset = o.semantic_frame_noise_m > 0
                                        ? o.semantic_frame_noise_m * gauss(rng)
                                        : 0.0;
        for (int n = 0; n < o.semantic_points_per_frame; ++n) {
          Eigen::Vector3d radial;
          do {
            const double phi = u(0, 2 * M_PI);
            radial = std::cos(phi) * e1 + std::sin(phi) * e2;
          } while (radial.y() * sy < 0.3);
          const double h = u(o.trunk_band_min_m, o.trunk_band_max_m);
          const bool ray = o.semantic_noise_along_ray_m > 0;
          const Eigen::Vector3d x =
              t.base + h * t.axis +
              (t.radius + (ray ? 0.0 : o.semantic_noise_m * gauss(rng))) *
                  radial;
          Eigen::Vector3d xc = cam_from_world[c] * x;
          if (ray) {
            xc *= 1 + o.semantic_noise_along_ray_m * gauss(rng) / xc.norm();
          }
          xc *= 1 + frame_offset / xc.norm();
          to.points_in_camera.push_back(xc);
          Eigen::Vector3d gp;
          do {
            const double a = u(-0.5, 0.5), b = u(-0.5, 0.5);
            gp = t.ground.point + a * g1 + b * g2;
          } while ((gp - t.base).y() * sy < 0.05);
          gp += o.semantic_noise_m * gauss(rng) * t.ground.normal;
          Eigen::Vector3d gc = cam_from_world[c] * gp;
          gc *= 1 + frame_offset / gc.norm();
          go.points_in_camera.push_back(gc);
        }
        trunk.observations.push_back(std::move(to));
        ground.observations.push_back(std::move(go));
      }
      sem.trunks.push_back(std::move(trunk));
      sem.grounds.push_back(std::move(ground));
    }
    rec.Reindex();
  }
  if (o.surface_points_per_frame > 0) AddSurfaceSamples(o, &rng, &scene);
  return scene;
}

}  // namespace treemorph
