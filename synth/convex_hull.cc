// Convex hulls with CGAL (kept in its own file: CGAL headers compile slowly).

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/convex_hull_3.h>

#include <algorithm>
#include <array>
#include <map>

#include "synth/scene.h"

namespace treemorph::synth {

ConvexHull ComputeConvexHull(const std::vector<Eigen::Vector3d>& points) {
  using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
  using Point = Kernel::Point_3;
  using SurfaceMesh = CGAL::Surface_mesh<Point>;
  ConvexHull hull;
  if (points.size() < 4) return hull;
  std::vector<Point> pts;
  pts.reserve(points.size());
  for (const Eigen::Vector3d& p : points) pts.emplace_back(p.x(), p.y(), p.z());
  SurfaceMesh mesh;
  CGAL::convex_hull_3(pts.begin(), pts.end(), mesh);
  // CGAL's output order depends on its global random state: put vertices
  // and facets in a canonical order so the volume is bit-for-bit the same
  // in every run (the row must be byte-identical for a seed).
  std::vector<SurfaceMesh::Vertex_index> vs(mesh.vertices().begin(),
                                            mesh.vertices().end());
  auto key = [&](SurfaceMesh::Vertex_index v) {
    const Point& p = mesh.point(v);
    return std::array<double, 3>{p.x(), p.y(), p.z()};
  };
  std::sort(vs.begin(), vs.end(),
            [&](auto a, auto b) { return key(a) < key(b); });
  std::map<SurfaceMesh::Vertex_index, int> index;
  for (SurfaceMesh::Vertex_index v : vs) {
    const Point& p = mesh.point(v);
    index[v] = static_cast<int>(hull.vertices.size());
    hull.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  for (SurfaceMesh::Face_index f : mesh.faces()) {
    std::vector<int> ids;
    for (SurfaceMesh::Vertex_index v :
         CGAL::vertices_around_face(mesh.halfedge(f), mesh)) {
      ids.push_back(index[v]);
    }
    for (size_t k = 1; k + 1 < ids.size(); ++k) {
      Eigen::Vector3i t(ids[0], ids[k], ids[k + 1]);
      // Rotate (orientation-preserving) so the smallest index comes first.
      while (t[0] > t[1] || t[0] > t[2]) t = Eigen::Vector3i(t[1], t[2], t[0]);
      hull.facets.push_back(t);
    }
  }
  std::sort(hull.facets.begin(), hull.facets.end(),
            [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
              return std::array<int, 3>{a[0], a[1], a[2]} <
                     std::array<int, 3>{b[0], b[1], b[2]};
            });
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& v : hull.vertices) centroid += v;
  if (!hull.vertices.empty())
    centroid /= static_cast<double>(hull.vertices.size());
  double volume = 0;
  for (const Eigen::Vector3i& t : hull.facets) {
    const Eigen::Vector3d a = hull.vertices[t[0]] - centroid;
    const Eigen::Vector3d b = hull.vertices[t[1]] - centroid;
    const Eigen::Vector3d c = hull.vertices[t[2]] - centroid;
    volume += a.dot(b.cross(c)) / 6.0;
  }
  hull.volume = std::abs(volume);
  return hull;
}

}  // namespace treemorph::synth
