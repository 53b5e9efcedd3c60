#include "recording/ros_messages.h"

#include <cmath>
#include <cstring>

namespace treemorph::recording {
namespace {

class Reader {
 public:
  Reader(const uint8_t* bytes, size_t size) : p_(bytes), size_(size) {}

  void Need(uint64_t n, const char* what) const {
    if (n > size_ - pos_) {
      throw MessageError(std::string("truncated at ") + what + ": needs " +
                         std::to_string(n) + " bytes at offset " +
                         std::to_string(pos_) + ", the message has " +
                         std::to_string(size_) + " bytes");
    }
  }
  template <typename T>
  T Pod(const char* what) {
    Need(sizeof(T), what);
    T v;
    std::memcpy(&v, p_ + pos_, sizeof(T));  // x86/ARM little-endian hosts
    pos_ += sizeof(T);
    return v;
  }
  uint32_t Length(uint64_t element_size, const char* what) {
    const uint32_t n = Pod<uint32_t>(what);
    const uint64_t bytes = uint64_t{n} * element_size;
    if (bytes > kMaxFieldBytes) {
      throw MessageError(std::string(what) + " claims " + std::to_string(n) +
                         " elements, more than any message may hold");
    }
    Need(bytes, what);  // before anything is allocated
    return n;
  }
  std::string String(const char* what) {
    const uint32_t n = Length(1, what);
    std::string s(reinterpret_cast<const char*>(p_ + pos_), n);
    pos_ += n;
    return s;
  }
  std::vector<uint8_t> Bytes(const char* what) {
    const uint32_t n = Length(1, what);
    std::vector<uint8_t> v(p_ + pos_, p_ + pos_ + n);
    pos_ += n;
    return v;
  }
  RosTime Time(const char* what) {
    RosTime t;
    t.sec = Pod<uint32_t>(what);
    t.nsec = Pod<uint32_t>(what);
    return t;
  }
  RosHeader Header() {
    RosHeader h;
    h.seq = Pod<uint32_t>("header.seq");
    h.stamp = Time("header.stamp");
    h.frame_id = String("header.frame_id");
    return h;
  }
  void Doubles(double* out, int n, const char* what) {
    for (int i = 0; i < n; ++i) out[i] = Pod<double>(what);
  }
  void End(const char* type) const {
    if (pos_ != size_) {
      throw MessageError(std::string("not a ") + type + ": " +
                         std::to_string(size_ - pos_) +
                         " bytes left after the last field");
    }
  }

 private:
  const uint8_t* p_;
  size_t size_;
  size_t pos_ = 0;
};

class Writer {
 public:
  template <typename T>
  void Pod(T v) {
    const size_t at = out.size();
    out.resize(at + sizeof(T));
    std::memcpy(out.data() + at, &v, sizeof(T));
  }
  void String(const std::string& s) {
    Pod<uint32_t>(static_cast<uint32_t>(s.size()));
    out.insert(out.end(), s.begin(), s.end());
  }
  void Bytes(const std::vector<uint8_t>& b) {
    Pod<uint32_t>(static_cast<uint32_t>(b.size()));
    out.insert(out.end(), b.begin(), b.end());
  }
  void Header(const RosHeader& h) {
    Pod<uint32_t>(h.seq);
    Pod<uint32_t>(h.stamp.sec);
    Pod<uint32_t>(h.stamp.nsec);
    String(h.frame_id);
  }
  void Transform(const RosTransform& t) {
    for (int i = 0; i < 3; ++i) Pod<double>(t.translation[i]);
    Pod<double>(t.rotation.x());
    Pod<double>(t.rotation.y());
    Pod<double>(t.rotation.z());
    Pod<double>(t.rotation.w());
  }
  std::vector<uint8_t> out;
};

RosTransform ReadTransform(Reader& r) {
  RosTransform t;
  for (int i = 0; i < 3; ++i) t.translation[i] = r.Pod<double>("translation");
  const double x = r.Pod<double>("rotation.x");
  const double y = r.Pod<double>("rotation.y");
  const double z = r.Pod<double>("rotation.z");
  const double w = r.Pod<double>("rotation.w");
  t.rotation = Eigen::Quaterniond(w, x, y, z);
  return t;
}

}  // namespace

RosTime RosTime::FromSeconds(double s) {
  RosTime t;
  const double whole = std::floor(s);
  t.sec = static_cast<uint32_t>(whole);
  t.nsec = static_cast<uint32_t>(std::llround((s - whole) * 1e9));
  if (t.nsec >= 1000000000u) {
    ++t.sec;
    t.nsec -= 1000000000u;
  }
  return t;
}

RosHeader DecodeHeaderPrefix(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  return r.Header();
}

RosImage DecodeImage(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  RosImage m;
  m.header = r.Header();
  m.height = r.Pod<uint32_t>("height");
  m.width = r.Pod<uint32_t>("width");
  m.encoding = r.String("encoding");
  m.is_bigendian = r.Pod<uint8_t>("is_bigendian");
  m.step = r.Pod<uint32_t>("step");
  m.data = r.Bytes("data");
  r.End("sensor_msgs/Image");
  return m;
}

RosCameraInfo DecodeCameraInfo(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  RosCameraInfo m;
  m.header = r.Header();
  m.height = r.Pod<uint32_t>("height");
  m.width = r.Pod<uint32_t>("width");
  m.distortion_model = r.String("distortion_model");
  const uint32_t nd = r.Length(8, "D");
  m.D.resize(nd);
  r.Doubles(m.D.data(), static_cast<int>(nd), "D");
  r.Doubles(m.K, 9, "K");
  r.Doubles(m.R, 9, "R");
  r.Doubles(m.P, 12, "P");
  m.binning_x = r.Pod<uint32_t>("binning_x");
  m.binning_y = r.Pod<uint32_t>("binning_y");
  m.roi_x_offset = r.Pod<uint32_t>("roi.x_offset");
  m.roi_y_offset = r.Pod<uint32_t>("roi.y_offset");
  m.roi_height = r.Pod<uint32_t>("roi.height");
  m.roi_width = r.Pod<uint32_t>("roi.width");
  m.roi_do_rectify = r.Pod<uint8_t>("roi.do_rectify");
  r.End("sensor_msgs/CameraInfo");
  return m;
}

RosTransform DecodeTransform(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  RosTransform t = ReadTransform(r);
  r.End("geometry_msgs/Transform");
  return t;
}

std::vector<RosTransformStamped> DecodeTfMessage(const uint8_t* bytes,
                                                 size_t size) {
  Reader r(bytes, size);
  // Each element is at least 4+8+4 + 4 + 56 bytes.
  const uint32_t n = r.Length(76, "transforms");
  std::vector<RosTransformStamped> out(n);
  for (auto& t : out) {
    t.header = r.Header();
    t.child_frame_id = r.String("child_frame_id");
    t.transform = ReadTransform(r);
  }
  r.End("tf2_msgs/TFMessage");
  return out;
}

float DecodeFloat32(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  const float v = r.Pod<float>("data");
  r.End("std_msgs/Float32");
  return v;
}

uint32_t DecodeUInt32(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  const uint32_t v = r.Pod<uint32_t>("data");
  r.End("std_msgs/UInt32");
  return v;
}

std::string DecodeString(const uint8_t* bytes, size_t size) {
  Reader r(bytes, size);
  std::string v = r.String("data");
  r.End("std_msgs/String");
  return v;
}

std::vector<uint8_t> EncodeImage(const RosImage& m) {
  Writer w;
  w.out.reserve(m.data.size() + 64 + m.encoding.size() +
                m.header.frame_id.size());
  w.Header(m.header);
  w.Pod<uint32_t>(m.height);
  w.Pod<uint32_t>(m.width);
  w.String(m.encoding);
  w.Pod<uint8_t>(m.is_bigendian);
  w.Pod<uint32_t>(m.step);
  w.Bytes(m.data);
  return std::move(w.out);
}

std::vector<uint8_t> EncodeCameraInfo(const RosCameraInfo& m) {
  Writer w;
  w.Header(m.header);
  w.Pod<uint32_t>(m.height);
  w.Pod<uint32_t>(m.width);
  w.String(m.distortion_model);
  w.Pod<uint32_t>(static_cast<uint32_t>(m.D.size()));
  for (double d : m.D) w.Pod<double>(d);
  for (double d : m.K) w.Pod<double>(d);
  for (double d : m.R) w.Pod<double>(d);
  for (double d : m.P) w.Pod<double>(d);
  w.Pod<uint32_t>(m.binning_x);
  w.Pod<uint32_t>(m.binning_y);
  w.Pod<uint32_t>(m.roi_x_offset);
  w.Pod<uint32_t>(m.roi_y_offset);
  w.Pod<uint32_t>(m.roi_height);
  w.Pod<uint32_t>(m.roi_width);
  w.Pod<uint8_t>(m.roi_do_rectify);
  return std::move(w.out);
}

std::vector<uint8_t> EncodeTransform(const RosTransform& m) {
  Writer w;
  w.Transform(m);
  return std::move(w.out);
}

std::vector<uint8_t> EncodeTfMessage(
    const std::vector<RosTransformStamped>& m) {
  Writer w;
  w.Pod<uint32_t>(static_cast<uint32_t>(m.size()));
  for (const auto& t : m) {
    w.Header(t.header);
    w.String(t.child_frame_id);
    w.Transform(t.transform);
  }
  return std::move(w.out);
}

std::vector<uint8_t> EncodeFloat32(float v) {
  Writer w;
  w.Pod<float>(v);
  return std::move(w.out);
}

std::vector<uint8_t> EncodeUInt32(uint32_t v) {
  Writer w;
  w.Pod<uint32_t>(v);
  return std::move(w.out);
}

std::vector<uint8_t> EncodeString(const std::string& v) {
  Writer w;
  w.String(v);
  return std::move(w.out);
}

// Definitions as `gendeps --cat` lays them out (the type's fields, then
// each dependency after a line of '='); md5sums are those of the ROS
// packages (std_msgs 0.5, sensor_msgs 1.13, geometry_msgs 1.13, tf2_msgs).
namespace {
constexpr const char* kSep =
    "=========================================================================="
    "======\n";
const std::string kHeaderDef = std::string(kSep) +
                               "MSG: std_msgs/Header\n"
                               "uint32 seq\ntime stamp\nstring frame_id\n";
const std::string kImageDef =
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
    "uint8 is_bigendian\nuint32 step\nuint8[] data\n" +
    kHeaderDef;
const std::string kCameraInfoDef =
    "std_msgs/Header header\nuint32 height\nuint32 width\n"
    "string distortion_model\nfloat64[] D\nfloat64[9] K\nfloat64[9] R\n"
    "float64[12] P\nuint32 binning_x\nuint32 binning_y\n"
    "RegionOfInterest roi\n" +
    kHeaderDef + kSep +
    "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\n"
    "uint32 height\nuint32 width\nbool do_rectify\n";
const std::string kVectorQuatDef =
    std::string(kSep) +
    "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + kSep +
    "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 "
    "w\n";
const std::string kTransformDef =
    "Vector3 translation\nQuaternion rotation\n" + kVectorQuatDef;
const std::string kTfMessageDef =
    "geometry_msgs/TransformStamped[] transforms\n" + std::string(kSep) +
    "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\n"
    "string child_frame_id\nTransform transform\n" +
    kHeaderDef + kSep + "MSG: geometry_msgs/Transform\n" + kTransformDef;
}  // namespace

const MessageType kImageType{
    "sensor_msgs/Image", "060021388200f6f0f447d0fcd9c64743", kImageDef.c_str()};
const MessageType kCameraInfoType{"sensor_msgs/CameraInfo",
                                  "c9a58c1b0b154e0e6da7578cb991d214",
                                  kCameraInfoDef.c_str()};
const MessageType kTransformType{"geometry_msgs/Transform",
                                 "ac9eff44abf714214112b05d54a3cf9b",
                                 kTransformDef.c_str()};
const MessageType kTfMessageType{"tf2_msgs/TFMessage",
                                 "94810edda583a504dfda3829e70d7eec",
                                 kTfMessageDef.c_str()};
const MessageType kFloat32Type{
    "std_msgs/Float32", "73fcbf46b49191e672908e50842a83d4", "float32 data\n"};
const MessageType kUInt32Type{
    "std_msgs/UInt32", "304a39449588c7f8ce2df6e8001c5fce", "uint32 data\n"};
const MessageType kStringType{
    "std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n"};

}  // namespace treemorph::recording
