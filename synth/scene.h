#pragma once

// The synthetic orchard row: geometry (triangle meshes for the renderer) and
// the exact per-tree quantities the ground truth is computed from.
//
// World frame: x along the row, y across (front side at +y), z up, metres.
// Every random choice is drawn from std::mt19937_64 seeded from the config
// seed, in a fixed order, so a seed defines the scene.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "synth/synth_config.h"

namespace treemorph::synth {

enum class Material : uint8_t {
  kGround,
  kBark,
  kBranch,
  kLeaf,
  kPole,
  kWire,
  kWeed,
  kStone,
  kHedge,
  kFar,
  kStake,  // bamboo
};

// Which part of the scene a mesh belongs to (for masks and annotations).
enum class Part : uint8_t {
  kGround,
  kTrunk,   // lower trunk of a tree (the measured part)
  kLeader,  // upper trunk inside the canopy
  kBranch,
  kFoliage,
  kPole,
  kWire,
  kWeed,
  kClutter,
  kHedge,
  kFar,
  kStake,  // a bamboo stake beside a trunk (Mesh::tree -1: not the tree)
};

struct Mesh {
  Material material = Material::kGround;
  Part part = Part::kGround;
  int tree = -1;                 // index into Scene::trees, -1 if none
  uint32_t variant = 0;          // colour variation seed of the object
  bool two_sided_light = false;  // thin surfaces (leaves, grass)
  std::vector<Eigen::Vector3f> positions;  // rest positions, world frame
  std::vector<Eigen::Vector3f> normals;    // per vertex; empty = faceted
  std::vector<float> ambient;              // per vertex; empty = 1
  std::vector<Eigen::Vector3i> triangles;
  // Wind (foliage only): vertex v moves by wind_weight[v] * W(leaf_id[v], t).
  std::vector<uint32_t> leaf_id;
  std::vector<float> wind_weight;
  Eigen::AlignedBox3f bounds;  // of the rest positions, grown by the wind
};

// A solid ellipsoid: world_from_local maps the unit-ball coordinates scaled
// by semi_axes (|R^T (x - c) ./ semi_axes| <= 1).
struct Ellipsoid {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d semi_axes = Eigen::Vector3d::Ones();
  // |R^T (x - c) ./ semi_axes|: < 1 inside.
  double NormalisedRadius(const Eigen::Vector3d& x) const;
  double Volume() const;
  // Interval of z where the vertical line through (x, y) is inside; false
  // when it misses.
  bool VerticalChord(double x, double y, double* z0, double* z1) const;
  Eigen::AlignedBox3d Bounds() const;
};

struct GroundModel {
  double slope_x = 0, slope_y = 0;  // dz/dx, dz/dy
  struct Wave {
    double kx, ky, amplitude, phase;
  };
  std::vector<Wave> waves;
  double bump_amplitude = 0;
  uint32_t bump_seed = 0;
  double Height(double x, double y) const;
  Eigen::Vector3d Normal(double x, double y) const;
};

struct Tree {
  std::string id;  // "T-01", ...
  // Trunk axis: the straight line through axis_ground_point (on the
  // heightfield) with unit direction axis (tilted from +z).
  Eigen::Vector3d axis_ground_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  // Local ground: least-squares plane of the heightfield sampled on a 1 cm
  // grid in the disc of radius local_ground_radius_m around the trunk
  // (horizontal distance), normal up; point = plane point below/above
  // axis_ground_point. rms: residual of that fit.
  Plane local_ground;
  double local_ground_rms_m = 0;
  double local_ground_radius_m = 0;
  // Trunk base: intersection of the axis with the local ground plane. The
  // radius profile r(s) is a function of s, the distance along the axis from
  // the base (s < 0 below the ground).
  Eigen::Vector3d base = Eigen::Vector3d::Zero();
  double radius_reference_m = 0;  // r at s = measurement height, no bulge
  double taper_per_m = 0;
  double graft_s_m = 0;  // centre of the graft-union bulge
  double graft_sigma_m = 0.025;
  double graft_bulge = 0;
  double measurement_height_m = 0.3;
  double canopy_bottom_m = 0.7;  // along the axis
  double leader_top_s_m = 2.0;
  double lower_trunk_top_s_m = 0.7;
  double RadiusAt(double s) const;  // exact radius of the trunk surface
  double DiameterAtMeasurementHeight() const {
    return 2.0 * RadiusAt(measurement_height_m);
  }
  Eigen::Vector3d AxisPoint(double s) const { return base + s * axis; }
  int trunk_mesh = -1;  // index of the lower-trunk mesh in Scene::meshes

  std::vector<Ellipsoid> blobs;  // canopy solid = union of the blobs
  int num_leaves = 0;
  // Ground-truth numbers (see synth/README.md for their exact meaning).
  double height_m = 0;                // max foliage/wood point above plane
  double canopy_volume_m3 = 0;        // union of blobs (column integration)
  double canopy_volume_error_m3 = 0;  // bound on its integration error
  double convex_hull_volume_m3 = 0;   // hull of all leaf vertices
  int convex_hull_vertices = 0;
  double canopy_blob_hull_volume_m3 = 0;  // hull of the union of blobs
};

struct Pole {
  Eigen::Vector3d bottom, axis;
  double radius = 0, length = 0;
};

// A bamboo stake: a rigid straight cylinder from the ground up beside a
// trunk (the rendered mesh is a 16-gon at the area-equal radius and reaches
// 0.1 m below base into the ground).
struct Stake {
  int tree = -1;  // index into Scene::trees of the trunk it stands beside
  Eigen::Vector3d base = Eigen::Vector3d::Zero();   // axis meets the ground
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // unit, up
  double radius = 0;
  double length = 0;     // along the axis from base to the top (capped)
  double clearance = 0;  // surface to surface, horizontal, at the trunk's
                         // measurement height
  Eigen::Vector3d Top() const { return base + length * axis; }
  int mesh = -1;  // index in Scene::meshes
};

struct Scene {
  SynthConfig config;
  GroundModel ground;
  std::vector<Tree> trees;
  std::vector<Pole> poles;
  std::vector<Stake> stakes;  // in tree order, at most one per tree
  std::vector<Mesh> meshes;
  double x_min = 0, x_max = 0;  // first / last trunk x
  double far_radius_m = 70;
  Eigen::Vector2d far_center = Eigen::Vector2d::Zero();
  // Region holding everything that casts shadows (for the shadow map).
  Eigen::AlignedBox3d shadow_bounds;
};

Scene BuildScene(const SynthConfig& config);

// --- Ground-truth integrals (exposed for tests) ---------------------------

// Least-squares plane z = a + b (x - cx) + c (y - cy) of `ground` sampled on
// a regular grid of `step` inside the disc of radius `radius` around
// (cx, cy); returned with a unit upward normal and the point (cx, cy, a).
Plane FitLocalGround(const GroundModel& ground, double cx, double cy,
                     double radius, double step, double* rms);

// Volume of the union of ellipsoids by integrating the union of the vertical
// chords over a 2D grid of cell `step` (midpoint rule). `error` receives an
// estimate of the quadrature error (difference to the half-step result).
double UnionVolumeByColumns(const std::vector<Ellipsoid>& blobs, double step,
                            double* error);
// Independent estimate by Monte Carlo over the bounding box with n samples;
// `std_error` receives the one-sigma error.
double UnionVolumeMonteCarlo(const std::vector<Ellipsoid>& blobs, int n,
                             uint64_t seed, double* std_error);

struct ConvexHull {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> facets;  // outward-oriented (ccw from outside)
  double volume = 0;
};
// Convex hull of a point set (CGAL) and its volume.
ConvexHull ComputeConvexHull(const std::vector<Eigen::Vector3d>& points);

}  // namespace treemorph::synth
