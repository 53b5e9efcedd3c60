#include "colmap_ext/pixel_convention.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

#include "colmap_ext/camera_models.h"

namespace treemorph {
namespace {

TEST(PixelConvention, HalfPixelOffsetBothWays) {
  // The centre of the top-left pixel: (0, 0) in OpenCV, (0.5, 0.5) in COLMAP.
  EXPECT_EQ(ColmapFromOpenCvPixel(Eigen::Vector2d(0, 0)),
            Eigen::Vector2d(0.5, 0.5));
  EXPECT_EQ(OpenCvFromColmapPixel(Eigen::Vector2d(0.5, 0.5)),
            Eigen::Vector2d(0, 0));
  EXPECT_EQ(ColmapFromOpenCvPixel(Eigen::Vector2d(639, 479)),
            Eigen::Vector2d(639.5, 479.5));
  EXPECT_EQ(ColmapFromOpenCvCoordinate(10.25), 10.75);
  EXPECT_EQ(OpenCvFromColmapCoordinate(10.75), 10.25);
  const Eigen::Vector2d x(123.456, -7.5);
  EXPECT_EQ(OpenCvFromColmapPixel(ColmapFromOpenCvPixel(x)), x);
}

TEST(PixelConvention, CameraParamsMoveOnlyThePrincipalPoint) {
  for (int id = 0; id < kNumCameraModels; ++id) {
    const CameraModelInfo* info = FindCameraModel(id);
    SCOPED_TRACE(info->name);
    std::vector<double> opencv(info->num_params);
    for (int k = 0; k < info->num_params; ++k) opencv[k] = 100.0 + k;
    const std::vector<double> colmap =
        CameraParamsColmapFromOpenCv(info->id, opencv);
    ASSERT_EQ(colmap.size(), opencv.size());
    for (int k = 0; k < info->num_params; ++k) {
      const bool principal = k == info->cx_idx || k == info->cy_idx;
      EXPECT_EQ(colmap[k], opencv[k] + (principal ? 0.5 : 0.0)) << k;
    }
    EXPECT_EQ(CameraParamsOpenCvFromColmap(info->id, colmap), opencv);
    // A point projects to pixels that differ by exactly the offset.
    Eigen::Vector2d a, b;
    ImageFromNormalized(info->id, opencv.data(), 0.01, -0.02, &a.x(), &a.y());
    ImageFromNormalized(info->id, colmap.data(), 0.01, -0.02, &b.x(), &b.y());
    EXPECT_NEAR((ColmapFromOpenCvPixel(a) - b).norm(), 0, 1e-9);
    // Wrong parameter counts are rejected.
    std::vector<double> short_params(info->num_params - 1, 1.0);
    EXPECT_THROW(CameraParamsColmapFromOpenCv(info->id, short_params),
                 std::invalid_argument);
  }
  EXPECT_THROW(
      CameraParamsColmapFromOpenCv(static_cast<CameraModelId>(11), {1, 2, 3}),
      std::invalid_argument);
}

TEST(PixelConvention, PrincipalPointIndices) {
  // Single-focal models keep cx, cy at 1, 2; two-focal models at 2, 3.
  for (int id : {0, 2, 3, 8, 9}) {
    EXPECT_EQ(FindCameraModel(id)->cx_idx, 1);
    EXPECT_EQ(FindCameraModel(id)->cy_idx, 2);
  }
  for (int id : {1, 4, 5, 6, 7, 10}) {
    EXPECT_EQ(FindCameraModel(id)->cx_idx, 2);
    EXPECT_EQ(FindCameraModel(id)->cy_idx, 3);
  }
}

}  // namespace
}  // namespace treemorph
