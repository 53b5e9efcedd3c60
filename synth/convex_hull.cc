// Convex hulls with CGAL (kept in its own file: CGAL headers compile slowly).

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/convex_hull_3.h>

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
  std::map<SurfaceMesh::Vertex_index, int> index;
  for (SurfaceMesh::Vertex_index v : mesh.vertices()) {
    const Point& p = mesh.point(v);
    index[v] = static_cast<int>(hull.vertices.size());
    hull.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& v : hull.vertices) centroid += v;
  if (!hull.vertices.empty()) centroid /= static_cast<double>(hull.vertices.size());
  double volume = 0;
  for (SurfaceMesh::Face_index f : mesh.faces()) {
    std::vector<int> ids;
    for (SurfaceMesh::Vertex_index v :
         CGAL::vertices_around_face(mesh.halfedge(f), mesh)) {
      ids.push_back(index[v]);
    }
    // Faces of a hull from convex_hull_3 are triangles; fan just in case.
    for (size_t k = 1; k + 1 < ids.size(); ++k) {
      hull.facets.emplace_back(ids[0], ids[k], ids[k + 1]);
      const Eigen::Vector3d a = hull.vertices[ids[0]] - centroid;
      const Eigen::Vector3d b = hull.vertices[ids[k]] - centroid;
      const Eigen::Vector3d c = hull.vertices[ids[k + 1]] - centroid;
      volume += a.dot(b.cross(c)) / 6.0;
    }
  }
  hull.volume = std::abs(volume);
  return hull;
}

}  // namespace treemorph::synth
