#include "morphology/alpha_shape.h"

#include <CGAL/Alpha_shape_3.h>
#include <CGAL/Alpha_shape_cell_base_3.h>
#include <CGAL/Alpha_shape_vertex_base_3.h>
#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_cell_base_with_info_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>

#include <algorithm>
#include <numeric>
#include <unordered_map>
#include <utility>

namespace treemorph {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Vb0 = CGAL::Triangulation_vertex_base_with_info_3<size_t, K>;
using Vb = CGAL::Alpha_shape_vertex_base_3<K, Vb0>;
using Cb0 = CGAL::Triangulation_cell_base_with_info_3<
    int, K, CGAL::Delaunay_triangulation_cell_base_3<K>>;
using Cb = CGAL::Alpha_shape_cell_base_3<K, Cb0>;
using Tds = CGAL::Triangulation_data_structure_3<Vb, Cb>;
using Delaunay = CGAL::Delaunay_triangulation_3<K, Tds, CGAL::Fast_location>;
using CgalAlphaShape = CGAL::Alpha_shape_3<Delaunay>;

double TetVolume(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                 const Eigen::Vector3d& c, const Eigen::Vector3d& d) {
  return std::abs((b - a).dot((c - a).cross(d - a))) / 6.0;
}

// Union-find over cell indices.
struct DisjointSets {
  explicit DisjointSets(size_t n) : parent(n) {
    std::iota(parent.begin(), parent.end(), 0);
  }
  int Find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Join(int a, int b) { parent[Find(a)] = Find(b); }
  std::vector<int> parent;
};

}  // namespace

double TriangleMesh::SignedVolume() const {
  double v = 0.0;
  for (const Eigen::Vector3i& t : triangles) {
    v += vertices[t[0]].dot(vertices[t[1]].cross(vertices[t[2]]));
  }
  return v / 6.0;
}

double TriangleMesh::Area() const {
  double a = 0.0;
  for (const Eigen::Vector3i& t : triangles) {
    a += 0.5 * (vertices[t[1]] - vertices[t[0]])
                   .cross(vertices[t[2]] - vertices[t[0]])
                   .norm();
  }
  return a;
}

AlphaShape::AlphaShape(const std::vector<Eigen::Vector3d>& points)
    : num_points_(points.size()) {
  if (points.size() < 4) return;
  std::vector<std::pair<K::Point_3, size_t>> input;
  input.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    input.emplace_back(K::Point_3(points[i].x(), points[i].y(), points[i].z()),
                       i);
  }
  Delaunay dt(input.begin(), input.end());
  if (dt.dimension() < 3) return;
  // REGULARIZED mode; the alpha value itself is irrelevant here: only the
  // per-cell alpha values are read, and classification is done per query.
  CgalAlphaShape shape(dt, 0.0, CgalAlphaShape::REGULARIZED);

  std::unordered_map<CgalAlphaShape::Vertex_handle, int> vertex_id;
  vertex_id.reserve(shape.number_of_vertices());
  for (auto v = shape.finite_vertices_begin(); v != shape.finite_vertices_end();
       ++v) {
    vertex_id[v] = static_cast<int>(vertices_.size());
    vertices_.emplace_back(v->point().x(), v->point().y(), v->point().z());
    vertex_input_index_.push_back(v->info());
  }
  int next = 0;
  for (auto c = shape.all_cells_begin(); c != shape.all_cells_end(); ++c) {
    c->info() = shape.is_infinite(c) ? -1 : next++;
  }
  cells_.resize(next);
  for (auto c = shape.finite_cells_begin(); c != shape.finite_cells_end();
       ++c) {
    Cell& cell = cells_[c->info()];
    cell.alpha = CGAL::to_double(c->get_alpha());
    for (int i = 0; i < 4; ++i) {
      cell.vertex[i] = vertex_id.at(c->vertex(i));
      cell.neighbor[i] = c->neighbor(i)->info();
    }
    cell.volume =
        TetVolume(vertices_[cell.vertex[0]], vertices_[cell.vertex[1]],
                  vertices_[cell.vertex[2]], vertices_[cell.vertex[3]]);
  }

  std::vector<int> order(cells_.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return cells_[a].alpha < cells_[b].alpha; });
  sorted_alpha_.resize(order.size());
  volume_prefix_.resize(order.size() + 1, 0.0);
  for (size_t i = 0; i < order.size(); ++i) {
    sorted_alpha_[i] = cells_[order[i]].alpha;
    volume_prefix_[i + 1] = volume_prefix_[i] + cells_[order[i]].volume;
  }
  hull_volume_ = volume_prefix_.back();
}

AlphaShape::~AlphaShape() = default;
AlphaShape::AlphaShape(AlphaShape&&) noexcept = default;
AlphaShape& AlphaShape::operator=(AlphaShape&&) noexcept = default;

double AlphaShape::MaxCellAlpha() const {
  return sorted_alpha_.empty() ? 0.0 : sorted_alpha_.back();
}

double AlphaShape::Volume(double radius_m) const {
  if (sorted_alpha_.empty()) return 0.0;
  const double alpha = CgalAlphaFromRadius(radius_m);
  const size_t n =
      std::upper_bound(sorted_alpha_.begin(), sorted_alpha_.end(), alpha) -
      sorted_alpha_.begin();
  return volume_prefix_[n];
}

AlphaShapeTopology AlphaShape::Topology(double radius_m) const {
  const double alpha = CgalAlphaFromRadius(radius_m);
  AlphaShapeTopology t;
  t.radius_m = radius_m;
  const int n = static_cast<int>(cells_.size());
  if (n == 0) return t;
  std::vector<char> interior(n);
  for (int i = 0; i < n; ++i) interior[i] = Interior(cells_[i], alpha);

  // Interior components (face connectivity) and exterior regions.
  DisjointSets sets(n);
  std::vector<char> outside(n, 0);  // exterior and reachable from infinity
  std::vector<int> stack;
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 4; ++k) {
      const int j = cells_[i].neighbor[k];
      if (j < 0) {
        if (!interior[i] && !outside[i]) {
          outside[i] = 1;
          stack.push_back(i);
        }
      } else if (j > i && interior[i] == interior[j]) {
        sets.Join(i, j);
      }
    }
  }
  while (!stack.empty()) {
    const int i = stack.back();
    stack.pop_back();
    for (int k = 0; k < 4; ++k) {
      const int j = cells_[i].neighbor[k];
      if (j >= 0 && !interior[j] && !outside[j]) {
        outside[j] = 1;
        stack.push_back(j);
      }
    }
  }
  std::unordered_map<int, double> component_volume;
  std::unordered_map<int, char> void_root;
  for (int i = 0; i < n; ++i) {
    if (interior[i]) {
      t.volume_m3 += cells_[i].volume;
      component_volume[sets.Find(i)] += cells_[i].volume;
    } else if (!outside[i]) {
      t.void_volume_m3 += cells_[i].volume;
      void_root[sets.Find(i)] = 1;
    }
  }
  t.num_components = static_cast<int>(component_volume.size());
  for (const auto& [root, v] : component_volume) {
    t.largest_component_volume_m3 = std::max(t.largest_component_volume_m3, v);
  }
  t.num_voids = static_cast<int>(void_root.size());

  std::vector<char> covered(vertices_.size(), 0);
  for (int i = 0; i < n; ++i) {
    if (!interior[i]) continue;
    for (int k = 0; k < 4; ++k) covered[cells_[i].vertex[k]] = 1;
  }
  // Duplicates merged by the triangulation count as covered with their
  // representative: coverage is over distinct positions.
  const double num_covered = std::count(covered.begin(), covered.end(), 1);
  t.point_coverage = vertices_.empty()
                         ? 0.0
                         : num_covered / static_cast<double>(vertices_.size());
  return t;
}

TriangleMesh AlphaShape::FacetsMesh(double alpha, bool hull) const {
  TriangleMesh mesh;
  std::vector<int> new_index(vertices_.size(), -1);
  auto add_vertex = [&](int v) {
    if (new_index[v] < 0) {
      new_index[v] = static_cast<int>(mesh.vertices.size());
      mesh.vertices.push_back(vertices_[v]);
    }
    return new_index[v];
  };
  for (const Cell& c : cells_) {
    if (!hull && !Interior(c, alpha)) continue;
    for (int k = 0; k < 4; ++k) {
      const int j = c.neighbor[k];
      const bool boundary =
          hull ? j < 0 : (j < 0 || !Interior(cells_[j], alpha));
      if (!boundary) continue;
      int f[3] = {c.vertex[(k + 1) & 3], c.vertex[(k + 2) & 3],
                  c.vertex[(k + 3) & 3]};
      const Eigen::Vector3d normal =
          (vertices_[f[1]] - vertices_[f[0]])
              .cross(vertices_[f[2]] - vertices_[f[0]]);
      // Outward: away from the cell's fourth vertex.
      if (normal.dot(vertices_[c.vertex[k]] - vertices_[f[0]]) > 0) {
        std::swap(f[1], f[2]);
      }
      mesh.triangles.emplace_back(add_vertex(f[0]), add_vertex(f[1]),
                                  add_vertex(f[2]));
    }
  }
  return mesh;
}

TriangleMesh AlphaShape::BoundaryMesh(double radius_m) const {
  return FacetsMesh(CgalAlphaFromRadius(radius_m), /*hull=*/false);
}

TriangleMesh AlphaShape::ConvexHullMesh() const {
  return FacetsMesh(0.0, /*hull=*/true);
}

std::vector<size_t> AlphaShape::ShapePointIndices(double radius_m) const {
  const double alpha = CgalAlphaFromRadius(radius_m);
  std::vector<char> used(vertices_.size(), 0);
  for (const Cell& c : cells_) {
    if (!Interior(c, alpha)) continue;
    for (int k = 0; k < 4; ++k) used[c.vertex[k]] = 1;
  }
  std::vector<size_t> indices;
  for (size_t v = 0; v < vertices_.size(); ++v) {
    if (used[v]) indices.push_back(vertex_input_index_[v]);
  }
  std::sort(indices.begin(), indices.end());
  return indices;
}

}  // namespace treemorph
