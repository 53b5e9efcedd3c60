#include "recording/ros_messages.h"

#include <gtest/gtest.h>

#include <cstring>

namespace treemorph::recording {
namespace {

RosImage SampleImage() {
  RosImage m;
  m.header.seq = 7;
  m.header.stamp = {1700000000u, 123456789u};
  m.header.frame_id = "camera_color_optical_frame";
  m.height = 2;
  m.width = 3;
  m.encoding = "rgb8";
  m.step = 9;
  for (int i = 0; i < 18; ++i) m.data.push_back(static_cast<uint8_t>(i * 7));
  return m;
}

TEST(RosMessages, ImageRoundTripsAndHasTheRosLayout) {
  const RosImage m = SampleImage();
  const std::vector<uint8_t> b = EncodeImage(m);
  // header 4+8+4+26, height, width, encoding 4+4, is_bigendian, step, data
  // 4+18.
  EXPECT_EQ(b.size(), 4u + 8 + 4 + 26 + 4 + 4 + 8 + 1 + 4 + 4 + 18);
  uint32_t sec;
  std::memcpy(&sec, b.data() + 4, 4);
  EXPECT_EQ(sec, 1700000000u);
  const RosImage d = DecodeImage(b.data(), b.size());
  EXPECT_EQ(d.header.seq, 7u);
  EXPECT_EQ(d.header.stamp.nsec, 123456789u);
  EXPECT_EQ(d.header.frame_id, m.header.frame_id);
  EXPECT_EQ(d.width, 3u);
  EXPECT_EQ(d.height, 2u);
  EXPECT_EQ(d.encoding, "rgb8");
  EXPECT_EQ(d.step, 9u);
  EXPECT_EQ(d.data, m.data);
  const RosHeader h = DecodeHeaderPrefix(b.data(), b.size());
  EXPECT_EQ(h.frame_id, m.header.frame_id);
}

TEST(RosMessages, EveryTruncationOfAnImageIsAnErrorNotACrash) {
  const std::vector<uint8_t> b = EncodeImage(SampleImage());
  for (size_t n = 0; n < b.size(); ++n) {
    EXPECT_THROW(DecodeImage(b.data(), n), MessageError) << n;
  }
  std::vector<uint8_t> longer = b;
  longer.push_back(0);
  EXPECT_THROW(DecodeImage(longer.data(), longer.size()), MessageError);
}

TEST(RosMessages, AHugeLengthFieldIsRejectedBeforeAllocating) {
  std::vector<uint8_t> b = EncodeImage(SampleImage());
  // The data length field sits 4 + 18 bytes before the end.
  const uint32_t huge = 0xfffffff0u;
  std::memcpy(b.data() + b.size() - 22, &huge, 4);
  try {
    DecodeImage(b.data(), b.size());
    FAIL() << "no error";
  } catch (const MessageError& e) {
    EXPECT_NE(std::string(e.what()).find("data"), std::string::npos)
        << e.what();
  }
  // A frame_id claiming 3 GB.
  std::vector<uint8_t> c = EncodeImage(SampleImage());
  const uint32_t big = 3000000000u;
  std::memcpy(c.data() + 12, &big, 4);
  EXPECT_THROW(DecodeImage(c.data(), c.size()), MessageError);
}

TEST(RosMessages, CameraInfoRoundTrips) {
  RosCameraInfo m;
  m.header.frame_id = "f";
  m.width = 640;
  m.height = 480;
  m.distortion_model = "plumb_bob";
  m.D = {0.1, -0.2, 0.001, 0.002, 0.0};
  const double K[9] = {615, 0, 319.5, 0, 616, 239.5, 0, 0, 1};
  std::copy(K, K + 9, m.K);
  m.P[3] = -30.0;
  m.roi_do_rectify = 1;
  const std::vector<uint8_t> b = EncodeCameraInfo(m);
  const RosCameraInfo d = DecodeCameraInfo(b.data(), b.size());
  EXPECT_EQ(d.width, 640u);
  EXPECT_EQ(d.distortion_model, "plumb_bob");
  EXPECT_EQ(d.D, m.D);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(d.K[i], K[i]);
  EXPECT_EQ(d.P[3], -30.0);
  EXPECT_EQ(d.roi_do_rectify, 1);
  for (size_t n = 0; n < b.size(); ++n)
    EXPECT_THROW(DecodeCameraInfo(b.data(), n), MessageError);
}

TEST(RosMessages, TransformsAndScalarsRoundTrip) {
  RosTransform t;
  t.translation = Eigen::Vector3d(0.015, -0.0002, 0.0004);
  t.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitY()));
  std::vector<uint8_t> b = EncodeTransform(t);
  ASSERT_EQ(b.size(), 56u);
  const RosTransform d = DecodeTransform(b.data(), b.size());
  EXPECT_EQ(d.translation, t.translation);
  EXPECT_NEAR(d.rotation.angularDistance(t.rotation), 0.0, 1e-15);

  std::vector<RosTransformStamped> tfs(2);
  tfs[0].header.frame_id = "camera_link";
  tfs[0].child_frame_id = "a";
  tfs[1].header.frame_id = "camera_link";
  tfs[1].child_frame_id = "b";
  tfs[1].transform = t;
  b = EncodeTfMessage(tfs);
  const auto dt = DecodeTfMessage(b.data(), b.size());
  ASSERT_EQ(dt.size(), 2u);
  EXPECT_EQ(dt[1].child_frame_id, "b");
  EXPECT_EQ(dt[1].transform.translation, t.translation);
  for (size_t n = 0; n < b.size(); ++n)
    EXPECT_THROW(DecodeTfMessage(b.data(), n), MessageError);

  b = EncodeFloat32(0.0001f);
  EXPECT_EQ(DecodeFloat32(b.data(), b.size()), 0.0001f);
  b = EncodeUInt32(3);
  EXPECT_EQ(DecodeUInt32(b.data(), b.size()), 3u);
  b = EncodeString("Depth Units");
  EXPECT_EQ(DecodeString(b.data(), b.size()), "Depth Units");
  EXPECT_THROW(DecodeFloat32(b.data(), 3), MessageError);
}

TEST(RosMessages, TypesCarryTheRosMd5Sums) {
  EXPECT_STREQ(kImageType.md5sum, "060021388200f6f0f447d0fcd9c64743");
  EXPECT_STREQ(kCameraInfoType.md5sum, "c9a58c1b0b154e0e6da7578cb991d214");
  EXPECT_STREQ(kTransformType.datatype, "geometry_msgs/Transform");
  EXPECT_NE(std::string(kImageType.definition).find("MSG: std_msgs/Header"),
            std::string::npos);
}

}  // namespace
}  // namespace treemorph::recording
