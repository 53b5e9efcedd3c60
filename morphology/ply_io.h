#pragma once

// PLY files of the morphology stage: the merged coloured point cloud (read
// and written) and the per-tree alpha-shape / convex-hull meshes (written).
//
// Reading accepts `format ascii 1.0` and `format binary_little_endian 1.0`,
// an `element vertex N` with float/double (or any scalar type) x, y, z, and
// optionally red, green, blue (uchar) and `side` (integer: 0 front, 1 back);
// other vertex properties and other elements (faces, ...) after the
// vertices are ignored. Anything else (big-endian, no vertices, missing x/y/z,
// a truncated body, a list property inside the vertex element) is an
// InputError naming the file.
//
// Writing is binary little endian, atomic (temp file + rename): vertices as
// float x y z (+ uchar red green blue, + int tree label when given); meshes as
// float vertices and uchar-counted int triangles, counter-clockwise seen from
// outside (outward normals).

#include <string>
#include <vector>

#include "morphology/alpha_shape.h"
#include "morphology/segmentation.h"

namespace treemorph {

PointCloud ReadPointCloudPly(const std::string& path);

// `labels` (optional, one per point): written as the int property "tree".
void WritePointCloudPly(const std::string& path, const PointCloud& cloud,
                        const std::vector<int>* labels = nullptr);

void WriteMeshPly(const std::string& path, const TriangleMesh& mesh);

// For tests and tools: reads a mesh written by WriteMeshPly (or any
// binary/ascii PLY with a vertex and a face element of triangles).
TriangleMesh ReadMeshPly(const std::string& path);

}  // namespace treemorph
