#include "morphology/ply_io.h"

#include <gtest/gtest.h>

#include <string>

#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

// Fuzzing findings (fuzz/corpus/ply/regress_*): an element count larger
// than the body (a huge allocation), list lengths and colours / face
// indices outside their type's range (undefined conversions), a face row
// shorter than a triangle (read past the row). Each one is an InputError
// naming the file as a mesh; as a point cloud (faces are ignored there) it
// is read or refused with InputError, nothing else.
TEST(Ply, FuzzRegressionInputsAreRefused) {
  const auto inputs = test::FuzzRegressionInputs("ply");
  ASSERT_GE(inputs.size(), 5u);
  int clouds_refused = 0;
  for (const std::string& path : inputs) {
    SCOPED_TRACE(path);
    test::ExpectInputErrorAt(path, [&] { ReadMeshPly(path); }, {});
    try {
      ReadPointCloudPly(path);
    } catch (const InputError& e) {
      EXPECT_EQ(e.path(), path);
      ++clouds_refused;
    }
  }
  EXPECT_GE(clouds_refused, 2);  // the vertex count and the colour
}

TEST(Ply, ValidCloudAndMeshStillRead) {
  test::TempDir dir;
  PointCloud cloud;
  cloud.positions = {{0, 0, 0}, {1, 2, 3}};
  cloud.colors = {{255, 0, 10}, {0, 128, 255}};
  cloud.sides = {0, 1};
  const std::string path = dir / "c.ply";
  WritePointCloudPly(path, cloud);
  const PointCloud back = ReadPointCloudPly(path);
  ASSERT_EQ(back.positions.size(), 2u);
  EXPECT_EQ(back.colors[1], cloud.colors[1]);
  EXPECT_EQ(back.sides[1], 1);
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.triangles = {{0, 1, 2}};
  WriteMeshPly(dir / "m.ply", mesh);
  const TriangleMesh m = ReadMeshPly(dir / "m.ply");
  ASSERT_EQ(m.triangles.size(), 1u);
  EXPECT_EQ(m.triangles[0], mesh.triangles[0]);
}

}  // namespace
}  // namespace treemorph
