#pragma once

// The few ROS1 message types a camera recording holds, decoded from (and
// encoded to) their serialized bytes: sensor_msgs/Image, sensor_msgs/
// CameraInfo, geometry_msgs/Transform, tf2_msgs/TFMessage, std_msgs/Float32,
// UInt32 and String. No ROS message package is needed.
//
// Decoding is bounds-checked throughout: a message that is too short, has a
// length field pointing past its end, or an array / string longer than
// kMaxFieldBytes throws MessageError with what was wrong, never reads out of
// bounds and never allocates more than the message holds.
//
// ROS1 serialization: little-endian; strings and variable arrays are a
// uint32 length then the elements; fixed arrays are the elements alone; a
// `time` is uint32 sec then uint32 nsec.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace treemorph::recording {

class MessageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// No single field of a message may be longer than this (1 GiB).
inline constexpr uint64_t kMaxFieldBytes = uint64_t{1} << 30;

struct RosTime {
  uint32_t sec = 0;
  uint32_t nsec = 0;
  double Seconds() const { return sec + 1e-9 * nsec; }
  bool IsZero() const { return sec == 0 && nsec == 0; }
  static RosTime FromSeconds(double s);
};

struct RosHeader {
  uint32_t seq = 0;
  RosTime stamp;
  std::string frame_id;
};

struct RosImage {
  RosHeader header;
  uint32_t height = 0;
  uint32_t width = 0;
  std::string encoding;
  uint8_t is_bigendian = 0;
  uint32_t step = 0;  // bytes per row
  std::vector<uint8_t> data;
};

struct RosCameraInfo {
  RosHeader header;
  uint32_t height = 0;
  uint32_t width = 0;
  std::string distortion_model;
  std::vector<double> D;
  double K[9] = {0, 0, 0, 0, 0, 0, 0, 0, 1};  // row-major
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  double P[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0};
  uint32_t binning_x = 0, binning_y = 0;
  uint32_t roi_x_offset = 0, roi_y_offset = 0, roi_height = 0, roi_width = 0;
  uint8_t roi_do_rectify = 0;
};

struct RosTransform {
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // x y z w
};

struct RosTransformStamped {
  RosHeader header;            // header.frame_id: the parent frame
  std::string child_frame_id;  // transform = parent_from_child
  RosTransform transform;
};

// Decoders: `bytes` is one whole serialized message. Trailing bytes after
// the last field are an error (a sign of a wrong type or a corrupt length).
RosHeader DecodeHeaderPrefix(const uint8_t* bytes,
                             size_t size);  // only the header
RosImage DecodeImage(const uint8_t* bytes, size_t size);
RosCameraInfo DecodeCameraInfo(const uint8_t* bytes, size_t size);
RosTransform DecodeTransform(const uint8_t* bytes, size_t size);
std::vector<RosTransformStamped> DecodeTfMessage(const uint8_t* bytes,
                                                 size_t size);
float DecodeFloat32(const uint8_t* bytes, size_t size);
uint32_t DecodeUInt32(const uint8_t* bytes, size_t size);
std::string DecodeString(const uint8_t* bytes, size_t size);

std::vector<uint8_t> EncodeImage(const RosImage& m);
std::vector<uint8_t> EncodeCameraInfo(const RosCameraInfo& m);
std::vector<uint8_t> EncodeTransform(const RosTransform& m);
std::vector<uint8_t> EncodeTfMessage(const std::vector<RosTransformStamped>& m);
std::vector<uint8_t> EncodeFloat32(float v);
std::vector<uint8_t> EncodeUInt32(uint32_t v);
std::vector<uint8_t> EncodeString(const std::string& v);

// A ROS message type as a bag's connection record names it.
struct MessageType {
  const char* datatype;    // "sensor_msgs/Image"
  const char* md5sum;      // of the message definition, as ROS computes it
  const char* definition;  // the .msg text with its dependencies
};
extern const MessageType kImageType, kCameraInfoType, kTransformType,
    kTfMessageType, kFloat32Type, kUInt32Type, kStringType;

// Serialized bytes with their type, writable with rosbag::Bag::write (the
// traits are in ros_raw_message.h, which includes the ROS headers).
struct RawMessage {
  const MessageType* type = nullptr;
  std::vector<uint8_t> bytes;
};

}  // namespace treemorph::recording
