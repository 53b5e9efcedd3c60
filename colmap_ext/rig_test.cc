#include "colmap_ext/rig.h"

#include <gtest/gtest.h>

#include <cmath>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

const char kFullRig[] = R"({
  "color": {"model": "OPENCV", "width": 640, "height": 480,
            "params": [615.1, 616.2, 319.5, 239.5, 0.01, -0.002, 0.0003, 0.0001]},
  "ir":    {"model": "PINHOLE", "width": 848, "height": 480,
            "params": [590.0, 590.0, 423.5, 239.5]},
  "ir_from_color": {"rotation": [[0.9998476951563913, 0.0, 0.01745240643728351],
                                 [0.0, 1.0, 0.0],
                                 [-0.01745240643728351, 0.0, 0.9998476951563913]],
                    "translation": [-0.059, 0.001, 0.0002]},
  "depth_scale": 0.001,
  "stereo_baseline_m": 0.05,
  "fps": 15
})";

const char kMinimalRig[] = R"({
  "color": {"model": "PINHOLE", "width": 640, "height": 480,
            "params": [625.2214, 625.2214, 319.5, 239.5]},
  "depth_scale": 0.001
})";

// Expects ParseRig(text) to throw an InputError naming `path` and containing
// `needle`.
void ExpectRigError(const std::string& text, const std::string& needle) {
  const std::string path = "/some/row/rig.json";
  SCOPED_TRACE(text);
  test::ExpectInputError([&] { ParseRig(text, path); }, {path, needle});
}

std::string Replace(std::string s, const std::string& from,
                    const std::string& to) {
  const size_t pos = s.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) s.replace(pos, from.size(), to);
  return s;
}

TEST(Rig, ParsesAllFields) {
  const Rig rig = ParseRig(kFullRig, "rig.json");
  EXPECT_EQ(rig.color.model, CameraModelId::kOpenCv);
  EXPECT_EQ(rig.color.width, 640);
  EXPECT_EQ(rig.color.height, 480);
  ASSERT_EQ(rig.color.params.size(), 8u);
  EXPECT_EQ(rig.color.params[1], 616.2);
  EXPECT_TRUE(rig.has_ir);
  EXPECT_EQ(rig.ir.model, CameraModelId::kPinhole);
  EXPECT_EQ(rig.ir.width, 848);
  EXPECT_EQ(rig.ir_from_color.translation,
            Eigen::Vector3d(-0.059, 0.001, 0.0002));
  const Eigen::Matrix3d r = rig.ir_from_color.RotationMatrix();
  EXPECT_NEAR(r(0, 2), std::sin(M_PI / 180.0), 1e-15);
  EXPECT_EQ(rig.depth_scale, 0.001);
  ASSERT_TRUE(rig.stereo_baseline_m.has_value());
  EXPECT_EQ(*rig.stereo_baseline_m, 0.05);
  ASSERT_TRUE(rig.fps.has_value());
  EXPECT_EQ(*rig.fps, 15.0);
}

TEST(Rig, WithoutIrTheColourCameraStandsIn) {
  const Rig rig = ParseRig(kMinimalRig, "rig.json");
  EXPECT_FALSE(rig.has_ir);
  EXPECT_EQ(rig.ir.model, rig.color.model);
  EXPECT_EQ(rig.ir.params, rig.color.params);
  EXPECT_EQ(rig.ir.width, 640);
  EXPECT_TRUE(rig.ir_from_color.rotation.coeffs().isApprox(
      Eigen::Quaterniond::Identity().coeffs(), 0.0));
  EXPECT_TRUE(rig.ir_from_color.translation.isZero(0.0));
  EXPECT_FALSE(rig.stereo_baseline_m.has_value());
  EXPECT_FALSE(rig.fps.has_value());
  // Written back without ir / ir_from_color.
  const std::string text = RigToJson(rig);
  EXPECT_EQ(text.find("\"ir\""), std::string::npos);
  EXPECT_EQ(text.find("ir_from_color"), std::string::npos);
}

TEST(Rig, WriteReadRoundTripIsExact) {
  test::TempDir dir;
  Rig rig = ParseRig(kFullRig, "rig.json");
  rig.color.params[0] = 0.1 + 0.2;  // needs 17 significant digits
  rig.depth_scale = 1.0 / 3.0;
  rig.stereo_baseline_m = 0.0499999999999999;
  const std::string path = dir / "rig.json";
  WriteRig(path, rig);
  const Rig back = ReadRig(path);
  EXPECT_EQ(back.color.params, rig.color.params);
  EXPECT_EQ(back.ir.params, rig.ir.params);
  EXPECT_EQ(back.color.width, rig.color.width);
  EXPECT_EQ(back.ir.height, rig.ir.height);
  EXPECT_EQ(back.has_ir, true);
  EXPECT_EQ(back.depth_scale, rig.depth_scale);
  EXPECT_EQ(*back.stereo_baseline_m, *rig.stereo_baseline_m);
  EXPECT_EQ(*back.fps, *rig.fps);
  EXPECT_EQ(back.ir_from_color.translation, rig.ir_from_color.translation);
  // The rotation goes through a quaternion: exact to rounding.
  EXPECT_LT(
      (back.ir_from_color.RotationMatrix() - rig.ir_from_color.RotationMatrix())
          .cwiseAbs()
          .maxCoeff(),
      1e-15);
  // A second write of what was read is byte-identical.
  WriteRig(dir / "rig2.json", back);
  EXPECT_EQ(ReadFileToString(path), ReadFileToString(dir / "rig2.json"));
}

TEST(Rig, RejectsMalformedJson) {
  ExpectRigError("{\"color\": {", "malformed JSON");
  ExpectRigError("[1, 2]", "object");
  ExpectRigError("{\"depth_scale\": 0.001}", "color");
}

TEST(Rig, RejectsFileOnDisk) {
  test::TempDir dir;
  const std::string path = dir / "rig.json";
  WriteStringAtomically(path, "{not json");
  try {
    ReadRig(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
  }
  EXPECT_THROW(ReadRig(dir / "missing.json"), InputError);
}

TEST(Rig, RejectsBadIntrinsics) {
  ExpectRigError(Replace(kMinimalRig, "PINHOLE", "PINHOLES"),
                 "unknown camera model");
  ExpectRigError(Replace(kMinimalRig, "[625.2214, 625.2214, 319.5, 239.5]",
                         "[625.2214, 319.5, 239.5]"),
                 "needs 4 parameters");
  ExpectRigError(
      Replace(kMinimalRig, "[625.2214, 625.2214,", "[0.0, 625.2214,"),
      "focal length");
  ExpectRigError(
      Replace(kMinimalRig, "[625.2214, 625.2214,", "[625.2214, -1.0,"),
      "focal length");
  ExpectRigError(Replace(kMinimalRig, "\"width\": 640", "\"width\": 0"),
                 "width and height must be positive");
  ExpectRigError(Replace(kMinimalRig, "\"height\": 480", "\"height\": -480"),
                 "width and height must be positive");
  ExpectRigError(Replace(kMinimalRig, "\"width\": 640", "\"width\": 64.5"),
                 "integer");
  ExpectRigError(Replace(kMinimalRig, "319.5, 239.5", "2000.0, 239.5"),
                 "principal point");
  ExpectRigError(Replace(kMinimalRig, "319.5, 239.5", "319.5, -300.0"),
                 "principal point");
  ExpectRigError(Replace(kFullRig, "[590.0, 590.0,", "[-590.0, 590.0,"),
                 "ir: focal length");
}

TEST(Rig, RejectsBadExtrinsicAndScales) {
  ExpectRigError(Replace(kFullRig, "[0.0, 1.0, 0.0]", "[0.0, 1.1, 0.0]"),
                 "not a rotation matrix");
  // A reflection is orthonormal but has det -1.
  ExpectRigError(Replace(kFullRig, "[0.0, 1.0, 0.0]", "[0.0, -1.0, 0.0]"),
                 "not a rotation matrix");
  ExpectRigError(Replace(kFullRig, "[0.0, 1.0, 0.0],", ""), "3x3");
  ExpectRigError(
      Replace(kFullRig, "[-0.059, 0.001, 0.0002]", "[-0.059, 0.001]"),
      "translation");
  ExpectRigError(
      Replace(kMinimalRig, "\"depth_scale\": 0.001", "\"depth_scale\": 0"),
      "depth_scale must be positive");
  ExpectRigError(
      Replace(kMinimalRig, "\"depth_scale\": 0.001", "\"depth_scale\": \"mm\""),
      "depth_scale must be a number");
  ExpectRigError(Replace(kFullRig, "\"stereo_baseline_m\": 0.05",
                         "\"stereo_baseline_m\": -0.05"),
                 "stereo_baseline_m must be positive");
  ExpectRigError(Replace(kFullRig, "\"fps\": 15", "\"fps\": 0"),
                 "fps must be positive");
}

TEST(Rig, CheckRejectsWhatWriteWouldWrite) {
  Rig rig = ParseRig(kMinimalRig, "rig.json");
  rig.color.params[0] = 0.0;
  test::TempDir dir;
  EXPECT_THROW(WriteRig(dir / "rig.json", rig), InputError);
}

}  // namespace
}  // namespace treemorph
