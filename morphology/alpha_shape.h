#pragma once

// 3D alpha shapes of a point set (Sec. "Canopy Volume": "We build an alpha
// shape enclosing all 3D points of each segmented tree ... The canopy volume
// is automatically calculated by the alpha-shape algorithm").
//
// The paper speaks of an alpha RADIUS (0.8 m in its experiments). CGAL's
// Alpha_shape_3 is parameterised by alpha = the SQUARED radius: a Delaunay
// cell belongs to the alpha shape (is INTERIOR) iff the squared radius of its
// circumsphere is <= alpha. So the paper's "alpha radius 0.8 m" is CGAL
// alpha = 0.8^2 = 0.64 m^2. Every function of this library takes the radius
// in metres (`radius_m`) and converts with CgalAlphaFromRadius in one place;
// morphology/alpha_shape_test.cc checks the mapping on two clusters with a
// gap d, which join iff radius > d / 2 (+ the sampling term).
//
// Mode: REGULARIZED (CGAL's default): the alpha shape is the union of the
// INTERIOR cells; its volume is the sum of their volumes; its boundary is the
// set of facets between an INTERIOR and a non-INTERIOR cell. As the radius
// grows to infinity every finite Delaunay cell becomes INTERIOR, and the alpha
// shape becomes the convex hull, so the volume-vs-radius curve is monotone
// non-decreasing and converges to the convex-hull volume.
//
// All coordinates are in the caller's frame (metres); meshes are returned in
// that frame.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <memory>
#include <vector>

namespace treemorph {

// CGAL's alpha (squared radius, m^2) for an alpha radius in metres.
inline double CgalAlphaFromRadius(double radius_m) {
  return radius_m * radius_m;
}

// A triangle mesh; triangles are ordered counter-clockwise seen from outside
// (normals (b - a) x (c - a) point out of the enclosed solid).
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> triangles;

  // Enclosed volume by the divergence theorem (signed tetrahedra from the
  // origin); positive for an outward-oriented closed mesh.
  double SignedVolume() const;
  double Area() const;
};

// Connectivity of the alpha shape at one radius.
struct AlphaShapeTopology {
  double radius_m = 0.0;
  double volume_m3 = 0.0;  // sum of the INTERIOR cells
  int num_components = 0;  // face-connected groups of INTERIOR cells
  double largest_component_volume_m3 = 0.0;
  // Voids: non-INTERIOR finite cells not face-connected to the outside (the
  // infinite cells); enclosed cavities of the solid.
  int num_voids = 0;
  double void_volume_m3 = 0.0;
  // Share of the input points that are vertices of an INTERIOR cell.
  double point_coverage = 0.0;
};

// The Delaunay triangulation of a point set with CGAL's alpha value of each
// cell, computed once (CGAL::Alpha_shape_3, REGULARIZED, exact predicates /
// inexact constructions kernel); every query at any radius is then a pass
// over the cells. Duplicate points are merged (the first index is kept).
class AlphaShape {
 public:
  explicit AlphaShape(const std::vector<Eigen::Vector3d>& points);
  ~AlphaShape();
  AlphaShape(AlphaShape&&) noexcept;
  AlphaShape& operator=(AlphaShape&&) noexcept;

  size_t num_points() const { return num_points_; }
  size_t num_cells() const { return cells_.size(); }
  // False when the points span less than 3 dimensions (fewer than 4 points,
  // or all coplanar): then every volume is 0 and every mesh is empty.
  bool is_solid() const { return !cells_.empty(); }

  // Volume of the alpha shape at `radius_m` (CGAL alpha = radius_m^2).
  double Volume(double radius_m) const;
  // Volume of the convex hull = all finite Delaunay cells.
  double ConvexHullVolume() const { return hull_volume_; }
  AlphaShapeTopology Topology(double radius_m) const;

  // Boundary of the alpha shape at `radius_m`, oriented outward.
  TriangleMesh BoundaryMesh(double radius_m) const;
  TriangleMesh ConvexHullMesh() const;
  // Input indices of the points that are vertices of INTERIOR cells (the
  // points of the alpha shape), ascending.
  std::vector<size_t> ShapePointIndices(double radius_m) const;

  // Largest CGAL alpha (squared circumradius) of a finite cell: from radius
  // sqrt(MaxCellAlpha()) on, the alpha shape is the convex hull.
  double MaxCellAlpha() const;

 private:
  struct Cell {
    double alpha = 0.0;            // squared circumradius (CGAL alpha value)
    double volume = 0.0;           // > 0
    int vertex[4] = {0, 0, 0, 0};  // into vertices_
    int neighbor[4] = {-1, -1, -1, -1};  // opposite vertex i; -1 = infinite
  };
  bool Interior(const Cell& c, double alpha) const { return c.alpha <= alpha; }
  TriangleMesh FacetsMesh(double alpha, bool hull) const;

  size_t num_points_ = 0;
  std::vector<Eigen::Vector3d> vertices_;
  std::vector<size_t> vertex_input_index_;
  std::vector<Cell> cells_;
  // Cell alphas sorted ascending with the prefix sums of their volumes.
  std::vector<double> sorted_alpha_;
  std::vector<double> volume_prefix_;
  double hull_volume_ = 0.0;
};

}  // namespace treemorph
