#include "recording/bag_import.h"

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <console_bridge/console.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <queue>
#include <regex>
#include <set>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/row_dataset.h"
#include "recording/depth_registration.h"
#include "recording/ros_messages.h"

namespace treemorph::recording {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

// A message may not claim more bytes than this (a 4K RGBA frame is 33 MB).
constexpr uint32_t kMaxMessageBytes = 256u << 20;

std::string Lower(std::string s) {
  for (char& c : s)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string Fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

// rosbag_storage does not check every offset of a bag's index against the
// chunk it points into: some corrupt files crash it (SIGSEGV) rather than
// throw. So the bag is first read end to end in a child process; when the
// child dies of a signal, the parent reports the file as corrupt, naming the
// message the child was reading. The child only looks for crashes; every
// other problem is found and reported by the parent's own reading.
void ProbeBagInChild(const std::string& path) {
  int fds[2];
  if (::pipe(fds) != 0) return;  // no probe; the import itself still runs
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return;
  }
  if (pid == 0) {
    ::close(fds[0]);
    console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_NONE);
    auto say = [&](const std::string& line) {
      const char* p = line.data();
      size_t left = line.size();
      while (left > 0) {
        const ssize_t n = ::write(fds[1], p, left);
        if (n <= 0) return;
        p += n;
        left -= static_cast<size_t>(n);
      }
    };
    try {
      rosbag::Bag bag;
      bag.open(path, rosbag::bagmode::Read);
      rosbag::View view(bag);
      std::vector<uint8_t> buffer;
      for (const rosbag::MessageInstance& m : view) {
        char t[48];
        std::snprintf(t, sizeof(t), "%.9f", m.getTime().toSec());
        say(m.getTopic() + "\t" + t + "\n");
        const uint32_t n = m.size();
        if (n > kMaxMessageBytes) continue;
        buffer.resize(n);
        ros::serialization::OStream stream(buffer.data(), n);
        m.write(stream);
      }
    } catch (...) {
    }
    ::close(fds[1]);
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string last, pending;
  double t0 = -1;
  char chunk[4096];
  for (;;) {
    const ssize_t n = ::read(fds[0], chunk, sizeof(chunk));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    pending.append(chunk, static_cast<size_t>(n));
    size_t nl;
    while ((nl = pending.find('\n')) != std::string::npos) {
      last = pending.substr(0, nl);
      pending.erase(0, nl + 1);
      const size_t tab = last.find('\t');
      if (t0 < 0 && tab != std::string::npos) {
        const double t = std::atof(last.c_str() + tab + 1);
        if (t >= 1.0) t0 = t;
      }
    }
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFSIGNALED(status)) return;
  const std::string signal = std::to_string(WTERMSIG(status));
  const size_t tab = last.find('\t');
  if (tab == std::string::npos) {
    throw InputError(path, "corrupt bag: the ROS bag library crashed (signal " +
                               signal + ") opening it (damaged index?)");
  }
  const double t = std::atof(last.c_str() + tab + 1);
  const std::string when =
      t < 1.0 ? "at the start (static information)"
              : "at t=" + Fixed(t - (t0 < 0 ? t : t0), 3) + " s";
  throw InputError(path, "topic " + last.substr(0, tab) + " " + when +
                             ": corrupt bag: the ROS bag library crashed "
                             "(signal " + signal +
                             ") reading this message (damaged chunk or index)");
}

// Reads messages of the bag, turning every failure into
// InputError(bag, "topic T at t=... s: problem").
class BagReader {
 public:
  explicit BagReader(const std::string& path) : path_(path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) {
      throw InputError(path, fs::exists(path, ec) ? "not a regular file"
                                                  : "file does not exist");
    }
    console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_NONE);
    ProbeBagInChild(path);
    try {
      bag_.open(path, rosbag::bagmode::Read);
    } catch (const rosbag::BagUnindexedException&) {
      throw InputError(
          path,
          "the bag has no index (a recording that was cut off "
          "before it was closed?); `rosbag reindex` can repair it");
    } catch (const std::exception& e) {
      throw InputError(
          path,
          std::string(
              "cannot be read as a ROS1 bag (truncated, or not a bag?): ") +
              e.what());
    }
    try {
      rosbag::View all(bag_);
      for (const rosbag::ConnectionInfo* c : all.getConnections()) {
        types_[c->topic] = c->datatype;
      }
    } catch (const std::exception& e) {
      throw InputError(
          path, std::string("cannot list the bag's topics: ") + e.what());
    }
  }

  const std::string& path() const { return path_; }
  rosbag::Bag& bag() { return bag_; }
  const std::map<std::string, std::string>& types() const { return types_; }
  bool Has(const std::string& topic) const { return types_.count(topic) > 0; }
  void set_time_origin(double t) { t0_ = t; }

  std::string When(const ros::Time& t) const {
    if (t.toSec() < 1.0) return "at the start (static information)";
    return "at t=" + Fixed(t.toSec() - t0_, 3) + " s";
  }
  [[noreturn]] void Fail(const std::string& topic, const ros::Time& t,
                         const std::string& problem) const {
    throw InputError(path_, "topic " + topic + " " + When(t) + ": " + problem);
  }
  [[noreturn]] void Fail(const std::string& topic,
                         const std::string& problem) const {
    throw InputError(path_, "topic " + topic + ": " + problem);
  }

  void RequireType(const std::string& topic, const MessageType& type) const {
    auto it = types_.find(topic);
    if (it == types_.end()) Fail(topic, "not in the bag");
    if (it->second != type.datatype) {
      Fail(topic,
           std::string("holds ") + it->second + ", expected " + type.datatype);
    }
  }

  // The message's serialized bytes.
  std::vector<uint8_t> Bytes(const rosbag::MessageInstance& m) const {
    try {
      const uint32_t n = m.size();
      if (n > kMaxMessageBytes) {
        Fail(m.getTopic(), m.getTime(),
             "message claims " + std::to_string(n) + " bytes (corrupt bag?)");
      }
      std::vector<uint8_t> buffer(n);
      ros::serialization::OStream stream(buffer.data(), n);
      m.write(stream);
      return buffer;
    } catch (const InputError&) {
      throw;
    } catch (const std::exception& e) {
      Fail(m.getTopic(), m.getTime(),
           std::string("cannot read the message (corrupt bag?): ") + e.what());
    }
  }

  // Runs decode(bytes) and names topic and time on failure.
  template <typename F>
  auto Decode(const rosbag::MessageInstance& m, F decode) const {
    const std::vector<uint8_t> bytes = Bytes(m);
    try {
      return decode(bytes.data(), bytes.size());
    } catch (const MessageError& e) {
      Fail(m.getTopic(), m.getTime(),
           std::string("corrupt ") + m.getDataType() + ": " + e.what());
    }
  }

  // First message of a topic, or nullopt.
  template <typename F>
  auto First(const std::string& topic, const MessageType& type, F decode)
      -> std::optional<decltype(decode(nullptr, 0))> {
    if (!Has(topic)) return std::nullopt;
    RequireType(topic, type);
    try {
      rosbag::View view(bag_, rosbag::TopicQuery(topic));
      for (const rosbag::MessageInstance& m : view) return Decode(m, decode);
    } catch (const InputError&) {
      throw;
    } catch (const std::exception& e) {
      Fail(topic, std::string("cannot read (corrupt bag?): ") + e.what());
    }
    return std::nullopt;
  }

 private:
  std::string path_;
  rosbag::Bag bag_;
  std::map<std::string, std::string> types_;
  double t0_ = 0;
};

struct Streams {
  std::string layout;
  std::string color_topic, depth_topic, color_info_topic, depth_info_topic;
  bool depth_aligned = false;
  // librealsense: stream prefixes (/device_0/sensor_1/Color_0) and the depth
  // sensor's prefix (/device_0/sensor_0).
  std::string rs_color_prefix, rs_depth_prefix, rs_depth_sensor;
  // realsense-ros: the namespace (/camera).
  std::string ros_namespace;
};

std::string Parent(const std::string& topic) {
  const size_t slash = topic.find_last_of('/');
  return slash == std::string::npos ? "" : topic.substr(0, slash);
}

const std::regex kRsImage(
    R"(^(/device_\d+/sensor_\d+)/(Color|Depth)_(\d+)/image/data$)");

std::string InfoTopicFor(const std::string& image_topic) {
  std::smatch m;
  if (std::regex_match(image_topic, m, kRsImage)) {
    return Parent(Parent(image_topic)) + "/info/camera_info";
  }
  return Parent(image_topic) + "/camera_info";
}

std::string ListTopics(const std::map<std::string, std::string>& types,
                       const std::string& type) {
  std::string s;
  for (const auto& [t, ty] : types) {
    if (ty == type) s += (s.empty() ? "" : ", ") + t;
  }
  return s.empty() ? "none" : s;
}

Streams FindStreams(const BagReader& reader, const ImportBagOptions& options) {
  Streams s;
  const auto& types = reader.types();
  // librealsense: the first Color and Depth streams.
  std::vector<std::smatch> rs_color, rs_depth;
  std::vector<std::string> keep;  // smatch refers into the strings
  for (const auto& [topic, type] : types) keep.push_back(topic);
  for (const std::string& topic : keep) {
    std::smatch m;
    if (!std::regex_match(topic, m, kRsImage)) continue;
    (m[2] == "Color" ? rs_color : rs_depth).push_back(m);
  }
  const std::string image_list = ListTopics(types, "sensor_msgs/Image");
  if (!options.color_topic.empty() || !options.depth_topic.empty()) {
    if (options.color_topic.empty() || options.depth_topic.empty()) {
      throw InputError("--color_topic/--depth_topic", "give both or neither");
    }
    s.layout = "topics given";
    s.color_topic = options.color_topic;
    s.depth_topic = options.depth_topic;
    s.depth_aligned =
        s.depth_topic.find("aligned_depth_to_color") != std::string::npos;
  } else if (!rs_color.empty() || !rs_depth.empty()) {
    s.layout = "librealsense";
    if (rs_color.empty()) {
      throw InputError(
          reader.path(),
          "no colour stream (no /device_N/sensor_N/Color_K/image/data topic; "
          "image topics: " +
              image_list + ")");
    }
    if (rs_depth.empty()) {
      throw InputError(
          reader.path(),
          "no depth stream (no /device_N/sensor_N/Depth_K/image/data topic; "
          "image topics: " +
              image_list + ")");
    }
    s.color_topic = rs_color.front().str(0);
    s.depth_topic = rs_depth.front().str(0);
  } else {
    s.layout = "realsense-ros";
    std::vector<std::string> colors;
    for (const auto& [topic, type] : types) {
      if (type != "sensor_msgs/Image") continue;
      if (topic.size() >= 16 &&
          topic.compare(topic.size() - 16, 16, "/color/image_raw") == 0) {
        colors.push_back(topic);
      }
    }
    if (colors.empty()) {
      throw InputError(reader.path(),
                       "no colour topic (neither librealsense's "
                       "/device_N/sensor_N/Color_K/image/data nor "
                       "realsense-ros' NS/color/image_raw; image topics: " +
                           image_list + "); name it with --color_topic");
    }
    if (colors.size() > 1) {
      throw InputError(
          reader.path(),
          "several colour topics (" + ListTopics(types, "sensor_msgs/Image") +
              "); choose one with --color_topic and --depth_topic");
    }
    s.color_topic = colors.front();
    s.ros_namespace = Parent(Parent(s.color_topic));
    for (const char* name : {"/aligned_depth_to_color/image_raw",
                             "/depth/image_rect_raw", "/depth/image_raw"}) {
      if (reader.Has(s.ros_namespace + name)) {
        s.depth_topic = s.ros_namespace + name;
        s.depth_aligned =
            std::string(name).find("aligned") != std::string::npos;
        break;
      }
    }
    if (s.depth_topic.empty()) {
      throw InputError(
          reader.path(),
          "no depth topic beside " + s.color_topic + " (" + s.ros_namespace +
              "/aligned_depth_to_color/image_raw or " + s.ros_namespace +
              "/depth/image_rect_raw; image topics: " + image_list +
              "); name it with --depth_topic");
    }
  }
  reader.RequireType(s.color_topic, kImageType);
  reader.RequireType(s.depth_topic, kImageType);
  s.color_info_topic = InfoTopicFor(s.color_topic);
  s.depth_info_topic = InfoTopicFor(s.depth_topic);
  std::smatch m;
  if (std::regex_match(s.color_topic, m, kRsImage))
    s.rs_color_prefix = Parent(Parent(s.color_topic));
  if (std::regex_match(s.depth_topic, m, kRsImage)) {
    s.rs_depth_prefix = Parent(Parent(s.depth_topic));
    s.rs_depth_sensor = m.str(1);
  }
  if (s.ros_namespace.empty() && s.rs_color_prefix.empty()) {
    s.ros_namespace = Parent(Parent(s.color_topic));
  }
  return s;
}

// CameraInfo -> COLMAP model in rig.json's (OpenCV) pixel convention, which
// is also that of ROS's K and of librealsense's ppx / ppy.
CameraIntrinsics FromCameraInfo(const RosCameraInfo& info,
                                const BagReader& reader,
                                const std::string& topic) {
  auto fail = [&](const std::string& problem) { reader.Fail(topic, problem); };
  const double fx = info.K[0], fy = info.K[4], cx = info.K[2], cy = info.K[5];
  if (info.width == 0 || info.height == 0 || info.width > 100000 ||
      info.height > 100000) {
    fail("camera_info has an image size of " + std::to_string(info.width) +
         "x" + std::to_string(info.height));
  }
  if (!(fx > 0) || !(fy > 0) || !std::isfinite(fx) || !std::isfinite(fy) ||
      !std::isfinite(cx) || !std::isfinite(cy)) {
    fail("camera_info has no valid focal length / principal point in K");
  }
  CameraIntrinsics c;
  c.width = static_cast<int>(info.width);
  c.height = static_cast<int>(info.height);
  std::vector<double> d = info.D;
  for (double v : d) {
    if (!std::isfinite(v))
      fail("camera_info distortion coefficient is not finite");
  }
  const bool zero =
      std::all_of(d.begin(), d.end(), [](double v) { return v == 0.0; });
  const std::string model = Lower(info.distortion_model);
  if (zero || model == "none") {
    c.model = CameraModelId::kPinhole;
    c.params = {fx, fy, cx, cy};
    return c;
  }
  d.resize(std::max<size_t>(d.size(), 8), 0.0);
  if (model == "plumb_bob" || model == "brown conrady" ||
      model == "modified brown conrady" || model == "rational_polynomial") {
    if (d[4] == 0 && d[5] == 0 && d[6] == 0 && d[7] == 0) {
      c.model = CameraModelId::kOpenCv;
      c.params = {fx, fy, cx, cy, d[0], d[1], d[2], d[3]};
    } else {
      c.model = CameraModelId::kFullOpenCv;
      c.params = {fx,   fy,   cx,   cy,   d[0], d[1],
                  d[2], d[3], d[4], d[5], d[6], d[7]};
    }
    return c;
  }
  if (model == "equidistant" || model == "kannala brandt4" ||
      model == "fisheye") {
    c.model = CameraModelId::kOpenCvFisheye;
    c.params = {fx, fy, cx, cy, d[0], d[1], d[2], d[3]};
    return c;
  }
  fail("distortion model \"" + info.distortion_model +
       "\" with non-zero coefficients has no COLMAP equivalent (supported: "
       "plumb_bob / Brown Conrady / Modified Brown Conrady, "
       "rational_polynomial, equidistant / Kannala Brandt4, or zero "
       "coefficients)");
  return c;
}

// Transforms between frames from /tf_static and /tf (first value of each edge).
class TfGraph {
 public:
  void Add(const RosTransformStamped& t) {
    const Rigid3d parent_from_child(t.transform.rotation.normalized(),
                                    t.transform.translation);
    Edge(t.header.frame_id, t.child_frame_id, parent_from_child);
    Edge(t.child_frame_id, t.header.frame_id, parent_from_child.Inverse());
  }
  // to_from_from, by breadth-first search.
  std::optional<Rigid3d> Find(const std::string& to,
                              const std::string& from) const {
    if (to == from) return Rigid3d();
    std::map<std::string, Rigid3d> seen;  // frame X -> X_from_from
    std::queue<std::string> queue;
    seen[from] = Rigid3d();
    queue.push(from);
    while (!queue.empty()) {
      const std::string a = queue.front();
      queue.pop();
      auto it = edges_.find(a);
      if (it == edges_.end()) continue;
      for (const auto& [b, b_from_a] : it->second) {
        if (seen.count(b)) continue;
        seen[b] = b_from_a * seen[a];
        if (b == to) return seen[b];
        queue.push(b);
      }
    }
    return std::nullopt;
  }
  bool empty() const { return edges_.empty(); }

 private:
  void Edge(const std::string& a, const std::string& b,
            const Rigid3d& a_from_b) {
    // edges_[b][a] = a_from_b: from b one reaches a.
    edges_[b].emplace(a, a_from_b);
  }
  std::map<std::string, std::map<std::string, Rigid3d>> edges_;
};

struct Stamped {
  double t = 0;      // seconds (header stamp, or bag time when 0)
  size_t index = 0;  // into the instances
};

cv::Mat ColorToBgr(const RosImage& img, const BagReader& reader,
                   const rosbag::MessageInstance& m) {
  const std::string enc = Lower(img.encoding);
  int channels = 0, code = -1;
  if (enc == "rgb8")
    channels = 3, code = cv::COLOR_RGB2BGR;
  else if (enc == "bgr8")
    channels = 3;
  else if (enc == "rgba8")
    channels = 4, code = cv::COLOR_RGBA2BGR;
  else if (enc == "bgra8")
    channels = 4, code = cv::COLOR_BGRA2BGR;
  else if (enc == "yuyv" || enc == "yuy2" || enc == "yuv422_yuy2")
    channels = 2, code = cv::COLOR_YUV2BGR_YUYV;
  else if (enc == "yuv422" || enc == "uyvy")
    channels = 2, code = cv::COLOR_YUV2BGR_UYVY;
  else if (enc == "mono8" || enc == "8uc1")
    channels = 1, code = cv::COLOR_GRAY2BGR;
  else {
    reader.Fail(m.getTopic(), m.getTime(),
                "colour encoding \"" + img.encoding +
                    "\" is not supported (rgb8, bgr8, rgba8, bgra8, yuyv, "
                    "yuv422, mono8)");
  }
  if (channels == 2 && img.width % 2 != 0) {
    reader.Fail(m.getTopic(), m.getTime(),
                "4:2:2 image of odd width " + std::to_string(img.width));
  }
  const uint64_t row = uint64_t{img.width} * channels;
  if (img.step < row || uint64_t{img.step} * img.height > img.data.size()) {
    reader.Fail(m.getTopic(), m.getTime(),
                "image data (" + std::to_string(img.data.size()) +
                    " bytes, step " + std::to_string(img.step) +
                    ") too short for " + std::to_string(img.width) + "x" +
                    std::to_string(img.height) + " " + img.encoding);
  }
  cv::Mat wrapped(static_cast<int>(img.height), static_cast<int>(img.width),
                  CV_8UC(channels), const_cast<uint8_t*>(img.data.data()),
                  img.step);
  cv::Mat bgr;
  if (code < 0)
    bgr = wrapped.clone();
  else
    cv::cvtColor(wrapped, bgr, code);
  return bgr;
}

cv::Mat DepthToUnits(const RosImage& img, const BagReader& reader,
                     const rosbag::MessageInstance& m) {
  const std::string enc = Lower(img.encoding);
  if (enc != "16uc1" && enc != "mono16" && enc != "z16") {
    reader.Fail(m.getTopic(), m.getTime(),
                "depth encoding \"" + img.encoding +
                    "\" is not supported (16UC1, mono16, z16)");
  }
  const uint64_t row = uint64_t{img.width} * 2;
  if (img.step < row || uint64_t{img.step} * img.height > img.data.size()) {
    reader.Fail(m.getTopic(), m.getTime(),
                "depth data (" + std::to_string(img.data.size()) +
                    " bytes, step " + std::to_string(img.step) +
                    ") too short for " + std::to_string(img.width) + "x" +
                    std::to_string(img.height) + " 16-bit");
  }
  cv::Mat out(static_cast<int>(img.height), static_cast<int>(img.width),
              CV_16UC1);
  for (int r = 0; r < out.rows; ++r) {
    const uint8_t* in = img.data.data() + static_cast<size_t>(r) * img.step;
    uint16_t* o = out.ptr<uint16_t>(r);
    for (int c = 0; c < out.cols; ++c) {
      const uint16_t lo = in[2 * c], hi = in[2 * c + 1];
      o[c] = img.is_bigendian ? static_cast<uint16_t>((lo << 8) | hi)
                              : static_cast<uint16_t>((hi << 8) | lo);
    }
  }
  return out;
}

void WritePng(const std::string& path, const cv::Mat& image) {
  std::vector<uchar> buffer;
  if (!cv::imencode(".png", image, buffer))
    throw InputError(path, "cannot encode PNG");
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(buffer.data()),
              static_cast<std::streamsize>(buffer.size()));
  });
}

// Camera motion between two colour frames: ORB features of the reference
// (with 3D points from its registered depth) matched into the candidate,
// P3P RANSAC. Returns the distance between the camera centres.
class MotionEstimator {
 public:
  explicit MotionEstimator(const CameraIntrinsics& color, double depth_scale)
      : orb_(cv::ORB::create(1500)), color_(color), scale_(depth_scale) {
    K_ = (cv::Mat_<double>(3, 3) << color.FocalX(), 0, color.PrincipalX(), 0,
          color.FocalY(), color.PrincipalY(), 0, 0, 1);
  }
  void SetReference(const cv::Mat& bgr, const cv::Mat& depth_units) {
    cv::Mat grey;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    std::vector<cv::KeyPoint> kps;
    cv::Mat desc;
    orb_->detectAndCompute(grey, cv::noArray(), kps, desc);
    ref_points_.clear();
    ref_desc_ = cv::Mat();
    for (size_t i = 0; i < kps.size(); ++i) {
      const int u = static_cast<int>(std::lround(kps[i].pt.x));
      const int v = static_cast<int>(std::lround(kps[i].pt.y));
      if (u < 0 || v < 0 || u >= depth_units.cols || v >= depth_units.rows)
        continue;
      const uint16_t d = depth_units.at<uint16_t>(v, u);
      if (d == 0) continue;
      const double z = d * scale_;
      const Eigen::Vector2d n =
          color_.CameraFromImage(Eigen::Vector2d(kps[i].pt.x, kps[i].pt.y));
      ref_points_.emplace_back(static_cast<float>(n.x() * z),
                               static_cast<float>(n.y() * z),
                               static_cast<float>(z));
      ref_desc_.push_back(desc.row(static_cast<int>(i)));
    }
  }
  std::optional<double> Distance(const cv::Mat& bgr) {
    if (ref_points_.size() < 12) return std::nullopt;
    cv::Mat grey;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    std::vector<cv::KeyPoint> kps;
    cv::Mat desc;
    orb_->detectAndCompute(grey, cv::noArray(), kps, desc);
    if (desc.empty()) return std::nullopt;
    cv::BFMatcher matcher(cv::NORM_HAMMING, true);
    std::vector<cv::DMatch> matches;
    matcher.match(ref_desc_, desc, matches);
    std::vector<cv::Point3f> obj;
    std::vector<cv::Point2f> img;
    for (const cv::DMatch& m : matches) {
      if (m.distance > 64) continue;
      obj.push_back(ref_points_[m.queryIdx]);
      img.push_back(kps[m.trainIdx].pt);
    }
    if (obj.size() < 12) return std::nullopt;
    cv::Mat rvec, tvec;
    std::vector<int> inliers;
    const bool ok =
        cv::solvePnPRansac(obj, img, K_, cv::noArray(), rvec, tvec, false, 200,
                           2.0f, 0.999, inliers, cv::SOLVEPNP_EPNP);
    if (!ok || inliers.size() < 12) return std::nullopt;
    return cv::norm(tvec);
  }

 private:
  cv::Ptr<cv::ORB> orb_;
  CameraIntrinsics color_;
  double scale_;
  cv::Mat K_;
  std::vector<cv::Point3f> ref_points_;
  cv::Mat ref_desc_;
};

bool SameCamera(const CameraIntrinsics& a, const CameraIntrinsics& b) {
  if (a.model != b.model || a.width != b.width || a.height != b.height ||
      a.params.size() != b.params.size()) {
    return false;
  }
  for (size_t i = 0; i < a.params.size(); ++i) {
    if (std::abs(a.params[i] - b.params[i]) >
        1e-6 * std::max(1.0, std::abs(a.params[i])))
      return false;
  }
  return true;
}

std::string RigDifference(const Rig& a, const Rig& b) {
  if (!SameCamera(a.color, b.color)) return "the colour camera";
  if (a.has_ir != b.has_ir || (a.has_ir && !SameCamera(a.ir, b.ir)))
    return "the IR camera";
  if ((a.ir_from_color.translation - b.ir_from_color.translation).norm() >
          1e-6 ||
      a.ir_from_color.rotation.angularDistance(b.ir_from_color.rotation) >
          1e-6) {
    return "ir_from_color";
  }
  if (std::abs(a.depth_scale - b.depth_scale) > 1e-12) return "depth_scale";
  if (a.stereo_baseline_m.has_value() != b.stereo_baseline_m.has_value() ||
      (a.stereo_baseline_m &&
       std::abs(*a.stereo_baseline_m - *b.stereo_baseline_m) > 1e-6)) {
    return "stereo_baseline_m";
  }
  return "";
}

bool HasEntries(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return false;
  return fs::directory_iterator(dir, ec) != fs::directory_iterator();
}

bool HasJson(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return false;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.path().extension() == ".json") return true;
  }
  return false;
}

// The checks validate_row runs on one side: frame listing and pairing, every
// header, every depth frame decoded.
int CheckSideFrames(const std::string& dir, const Rig& rig) {
  const std::vector<Frame> frames = ListFrames(dir, rig);
  for (const Frame& f : frames) {
    ReadDepthPng(f.depth_path, rig.depth_scale,
                 cv::Size(rig.color.width, rig.color.height));
  }
  return static_cast<int>(frames.size());
}

}  // namespace

void ImportBagOptions::Check() const {
  RequireOption(!bag_path.empty(), "ImportBagOptions", "bag_path",
                "is required");
  RequireOption(!row_path.empty(), "ImportBagOptions", "row_path",
                "is required");
  RequireOption(side == "front" || side == "back", "ImportBagOptions", "side",
                "must be front or back");
  RequireOption(every >= 1, "ImportBagOptions", "every", "must be >= 1");
  RequireOption(min_motion_m >= 0 && std::isfinite(min_motion_m),
                "ImportBagOptions", "min_motion_m", "must be >= 0");
  RequireOption(!(min_motion_m > 0 && every > 1), "ImportBagOptions", "every",
                "and min_motion_m exclude each other");
  RequireOption(start_s >= 0, "ImportBagOptions", "start_s", "must be >= 0");
  RequireOption(end_s < 0 || end_s > start_s, "ImportBagOptions", "end_s",
                "must be > start_s (or < 0 for the end of the bag)");
  RequireOption(max_pair_gap_s > 0, "ImportBagOptions", "max_pair_gap_s",
                "must be > 0");
  RequireOption(depth_scale >= 0, "ImportBagOptions", "depth_scale",
                "must be >= 0 (0 = from the bag)");
  RequireOption(progress_interval_s > 0, "ImportBagOptions",
                "progress_interval_s", "must be > 0");
}

ImportBagReport ImportBag(const ImportBagOptions& options) {
  options.Check();
  const auto wall_start = Clock::now();
  ImportBagReport report;
  auto progress = [&](const std::string& line) {
    if (options.progress) options.progress(line);
  };
  auto last_progress = Clock::now();
  auto maybe_progress = [&](const std::function<std::string()>& line) {
    const auto now = Clock::now();
    if (std::chrono::duration<double>(now - last_progress).count() >=
        options.progress_interval_s) {
      last_progress = now;
      progress(line());
    }
  };

  // --- The output: refuse before reading anything.
  const fs::path row = fs::absolute(options.row_path).lexically_normal();
  const fs::path side_dir = row / options.side;
  const std::string other_side = options.side == "front" ? "back" : "front";
  const fs::path rig_path = row / "rig.json";
  if (HasEntries(side_dir / "color") || HasEntries(side_dir / "depth")) {
    if (!options.overwrite) {
      throw InputError(side_dir.string(),
                       "already holds frames; pass --overwrite 1 to replace "
                       "its color/ and depth/");
    }
    if (HasJson(side_dir / "annotations")) {
      throw InputError(
          (side_dir / "annotations").string(),
          "holds annotations of the frames that --overwrite would replace "
          "(their stems would name other images); move them away first");
    }
  }

  // --- The bag: streams, camera infos, extrinsics, depth units.
  BagReader reader(options.bag_path);
  const Streams s = FindStreams(reader, options);
  report.layout = s.layout;
  report.color_topic = s.color_topic;
  report.depth_topic = s.depth_topic;

  // Pass 1: stamps of every colour and depth frame.
  auto since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  auto phase = Clock::now();
  std::vector<rosbag::MessageInstance> instances;
  std::vector<Stamped> color_times, depth_times;
  try {
    rosbag::View view(reader.bag(), rosbag::TopicQuery(std::vector<std::string>{
                                        s.color_topic, s.depth_topic}));
    const size_t total = view.size();
    size_t done = 0;
    for (const rosbag::MessageInstance& m : view) {
      if (instances.empty()) reader.set_time_origin(m.getTime().toSec());
      const RosHeader h = reader.Decode(m, [](const uint8_t* b, size_t n) {
        return DecodeHeaderPrefix(b, n);
      });
      Stamped st;
      st.t = h.stamp.IsZero() ? m.getTime().toSec() : h.stamp.Seconds();
      st.index = instances.size();
      instances.push_back(m);
      (m.getTopic() == s.color_topic ? color_times : depth_times).push_back(st);
      ++done;
      maybe_progress([&] {
        return "import_bag: scanning " + std::to_string(done) + "/" +
               std::to_string(total) + " messages (" +
               std::to_string(100 * done / std::max<size_t>(total, 1)) + " %)";
      });
    }
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(
        reader.path(),
        std::string("cannot read the frames (corrupt bag?): ") + e.what());
  }
  report.seconds_scan = since(phase);
  report.color_frames = static_cast<int>(color_times.size());
  report.depth_frames = static_cast<int>(depth_times.size());
  if (color_times.empty()) reader.Fail(s.color_topic, "holds no messages");
  if (depth_times.empty()) reader.Fail(s.depth_topic, "holds no messages");
  auto by_time = [](const Stamped& a, const Stamped& b) { return a.t < b.t; };
  std::stable_sort(color_times.begin(), color_times.end(), by_time);
  std::stable_sort(depth_times.begin(), depth_times.end(), by_time);
  const double t0 = color_times.front().t;
  reader.set_time_origin(t0);

  auto info_of = [&](const std::string& topic, const std::string& image_topic) {
    auto info = reader.First(
        topic, kCameraInfoType,
        [](const uint8_t* b, size_t n) { return DecodeCameraInfo(b, n); });
    if (!info)
      reader.Fail(image_topic, "no camera_info (expected on " + topic + ")");
    return *info;
  };
  const RosCameraInfo color_info = info_of(s.color_info_topic, s.color_topic);
  const RosCameraInfo depth_info = info_of(s.depth_info_topic, s.depth_topic);
  const CameraIntrinsics color_cam =
      FromCameraInfo(color_info, reader, s.color_info_topic);
  const CameraIntrinsics depth_cam =
      FromCameraInfo(depth_info, reader, s.depth_info_topic);
  if (s.depth_aligned && (depth_cam.width != color_cam.width ||
                          depth_cam.height != color_cam.height)) {
    reader.Fail(s.depth_topic, "aligned depth is " +
                                   std::to_string(depth_cam.width) + "x" +
                                   std::to_string(depth_cam.height) +
                                   " but the colour frames are " +
                                   std::to_string(color_cam.width) + "x" +
                                   std::to_string(color_cam.height));
  }

  // Extrinsics: depth_from_color.
  std::optional<Rigid3d> depth_from_color;
  std::optional<CameraIntrinsics> ir_cam;
  std::optional<double> baseline;
  auto transform_of = [&](const std::string& topic) {
    return reader.First(topic, kTransformType, [](const uint8_t* b, size_t n) {
      return DecodeTransform(b, n);
    });
  };
  auto rigid = [](const RosTransform& t) {
    return Rigid3d(t.rotation.normalized(), t.translation);
  };
  if (!s.rs_color_prefix.empty() && !s.rs_depth_prefix.empty()) {
    // tf/<group>: the group's reference stream into the stream.
    const auto color_tf = transform_of(s.rs_color_prefix + "/tf/0");
    const auto depth_tf = transform_of(s.rs_depth_prefix + "/tf/0");
    if (color_tf) {
      const Rigid3d depth_from_ref = depth_tf ? rigid(*depth_tf) : Rigid3d();
      if (!depth_tf)
        report.notes.push_back(
            s.rs_depth_prefix +
            "/tf/0 missing: the depth stream taken as the extrinsic reference");
      depth_from_color = depth_from_ref * rigid(*color_tf).Inverse();
    }
    // Left IR intrinsics (on D4xx the depth stream has the left IR's geometry).
    if (auto ir =
            reader.First(s.rs_depth_sensor + "/Infrared_1/info/camera_info",
                         kCameraInfoType, [](const uint8_t* b, size_t n) {
                           return DecodeCameraInfo(b, n);
                         })) {
      ir_cam = FromCameraInfo(
          *ir, reader, s.rs_depth_sensor + "/Infrared_1/info/camera_info");
    } else {
      ir_cam = depth_cam;
      report.notes.push_back(
          "ir = the depth stream's intrinsics (no Infrared_1 stream in the "
          "bag; on D4xx depth has the left IR camera's geometry)");
    }
    const auto ir2 = transform_of(s.rs_depth_sensor + "/Infrared_2/tf/0");
    const auto ir1 = transform_of(s.rs_depth_sensor + "/Infrared_1/tf/0");
    if (ir2) {
      const Rigid3d ir1_from_ref = ir1 ? rigid(*ir1) : Rigid3d();
      const double b =
          (rigid(*ir2) * ir1_from_ref.Inverse()).translation.norm();
      if (b > 0) baseline = b;
    }
    if (!baseline) {
      if (auto mm = reader.First(
              s.rs_depth_sensor + "/option/Stereo Baseline/value", kFloat32Type,
              [](const uint8_t* b, size_t n) { return DecodeFloat32(b, n); })) {
        if (*mm > 0 && std::isfinite(*mm)) baseline = *mm * 1e-3;
      }
    }
  } else {
    // realsense-ros: TF between the camera_infos' frames.
    TfGraph tf;
    for (const char* topic : {"/tf_static", "/tf"}) {
      if (!reader.Has(topic)) continue;
      reader.RequireType(topic, kTfMessageType);
      try {
        rosbag::View view(reader.bag(), rosbag::TopicQuery(topic));
        for (const rosbag::MessageInstance& m : view) {
          for (const auto& t : reader.Decode(m, [](const uint8_t*b, size_t n) {
                 return DecodeTfMessage(b, n);
               })) {
            tf.Add(t);
          }
        }
      } catch (const InputError&) {
        throw;
      } catch (const std::exception& e) {
        reader.Fail(topic,
                    std::string("cannot read (corrupt bag?): ") + e.what());
      }
    }
    // The unaligned depth's camera_info names the IR (depth) frame.
    std::optional<RosCameraInfo> raw_depth_info;
    std::string raw_depth_topic;
    if (!s.depth_aligned) {
      raw_depth_info = depth_info;
      raw_depth_topic = s.depth_info_topic;
    } else {
      for (const std::string& t : {s.ros_namespace + "/depth/camera_info",
                                   s.ros_namespace + "/infra1/camera_info"}) {
        raw_depth_info = reader.First(
            t, kCameraInfoType,
            [](const uint8_t* b, size_t n) { return DecodeCameraInfo(b, n); });
        if (raw_depth_info) {
          raw_depth_topic = t;
          break;
        }
      }
    }
    if (raw_depth_info) {
      ir_cam = FromCameraInfo(*raw_depth_info, reader, raw_depth_topic);
      depth_from_color =
          tf.Find(raw_depth_info->header.frame_id, color_info.header.frame_id);
      if (!depth_from_color && s.depth_aligned) {
        report.notes.push_back(
            "ir_from_color unknown: no /tf_static path between " +
            color_info.header.frame_id + " and " +
            raw_depth_info->header.frame_id);
      }
    }
    if (auto ir2 =
            reader.First(s.ros_namespace + "/infra2/camera_info",
                         kCameraInfoType, [](const uint8_t* b, size_t n) {
                           return DecodeCameraInfo(b, n);
                         })) {
      if (ir2->P[0] > 0 && ir2->P[3] < 0) baseline = -ir2->P[3] / ir2->P[0];
    }
  }
  if (!s.depth_aligned && !depth_from_color) {
    reader.Fail(
        s.depth_topic,
        s.rs_color_prefix.empty()
            ? "depth is not aligned to colour and /tf_static holds no "
              "transform between the frames " +
                  color_info.header.frame_id + " and " +
                  depth_info.header.frame_id
            : "depth is not aligned to colour and the bag has no extrinsics " +
                  s.rs_color_prefix + "/tf/0");
  }

  // Depth units.
  double depth_scale = 0.001;
  if (options.depth_scale > 0) {
    depth_scale = options.depth_scale;
    report.notes.push_back("depth_scale " + Fixed(depth_scale, 6) +
                           " m from --depth_scale");
  } else if (!s.rs_depth_sensor.empty()) {
    const std::string topic = s.rs_depth_sensor + "/option/Depth Units/value";
    auto units = reader.First(
        topic, kFloat32Type,
        [](const uint8_t* b, size_t n) { return DecodeFloat32(b, n); });
    if (units) {
      if (!(*units > 0) || !std::isfinite(*units))
        reader.Fail(topic, "depth units " + std::to_string(*units) +
                               " are not positive");
      // A float32 in the bag: 0.001f is 0.0010000000475; keep 7 digits.
      char digits[32];
      std::snprintf(digits, sizeof(digits), "%.7g",
                    static_cast<double>(*units));
      depth_scale = std::stod(digits);
    } else {
      report.notes.push_back("depth units not in the bag (" + topic +
                             "): 0.001 m assumed");
    }
  } else {
    report.notes.push_back(
        "depth units not in the bag: 0.001 m assumed (ROS 16UC1 depth is in "
        "millimetres; --depth_scale overrides)");
  }

  // fps from the colour stamps.
  std::optional<double> fps;
  if (color_times.size() >= 2) {
    std::vector<double> dt;
    for (size_t i = 1; i < color_times.size(); ++i)
      dt.push_back(color_times[i].t - color_times[i - 1].t);
    std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
    if (dt[dt.size() / 2] > 0)
      fps = std::round(100.0 / dt[dt.size() / 2]) / 100.0;
  }

  Rig rig;
  rig.color = color_cam;
  rig.depth_scale = depth_scale;
  rig.fps = fps;
  rig.stereo_baseline_m = baseline;
  if (ir_cam) {
    rig.ir = *ir_cam;
    rig.has_ir = true;
  } else {
    rig.ir = rig.color;
    report.notes.push_back(
        "no IR camera intrinsics in the bag: rig.json has no \"ir\"");
  }
  if (depth_from_color) rig.ir_from_color = *depth_from_color;
  if (!baseline)
    report.notes.push_back(
        "stereo baseline not in the bag: rig.json has no stereo_baseline_m");
  try {
    rig.Check(rig_path.string());
  } catch (const InputError& e) {
    throw InputError(
        reader.path(),
        "the bag's cameras do not make a valid rig.json: " + e.problem());
  }
  report.rig = rig;
  report.registered = !s.depth_aligned;

  // A row has one rig: the other side's must match.
  const bool other_has_frames = HasEntries(row / other_side / "color");
  if (fs::exists(rig_path) && other_has_frames) {
    const Rig existing = ReadRig(rig_path.string());
    const std::string diff = RigDifference(existing, rig);
    if (!diff.empty()) {
      throw InputError(rig_path.string(),
                       "describes another camera than " + reader.path() + " (" +
                           diff + " differs), and " + other_side +
                           "/ was recorded with it; a row has one rig.json: "
                           "record both sides with the same camera settings");
    }
    rig.fps = existing.fps;  // keep the file as the other side wrote it
  }

  // --- Pairing.
  struct Pair {
    size_t color = 0, depth = 0;  // into color_times / depth_times
    double gap = 0;
  };
  std::vector<Pair> pairs;
  std::vector<double> gaps;
  for (size_t i = 0; i < color_times.size(); ++i) {
    const double rel = color_times[i].t - t0;
    if (rel < options.start_s - 1e-9) continue;
    if (options.end_s >= 0 && rel > options.end_s + 1e-9) continue;
    ++report.candidates;
    auto it = std::lower_bound(
        depth_times.begin(), depth_times.end(), color_times[i],
        [](const Stamped& a, const Stamped& b) { return a.t < b.t; });
    size_t best = it == depth_times.end()
                      ? depth_times.size() - 1
                      : static_cast<size_t>(it - depth_times.begin());
    if (best > 0 && std::abs(depth_times[best - 1].t - color_times[i].t) <=
                        std::abs(depth_times[best].t - color_times[i].t)) {
      --best;
    }
    const double gap = std::abs(depth_times[best].t - color_times[i].t);
    gaps.push_back(gap);
    if (gap > options.max_pair_gap_s) {
      ++report.skipped_gap;
      continue;
    }
    pairs.push_back({i, best, gap});
  }
  if (report.candidates == 0) {
    throw InputError(reader.path(),
                     "no colour frame between --start_s " +
                         Fixed(options.start_s, 3) + " and --end_s " +
                         Fixed(options.end_s, 3) +
                         " (the colour stream lasts " +
                         Fixed(color_times.back().t - t0, 3) + " s)");
  }
  if (!gaps.empty()) {
    double sum = 0;
    for (double g : gaps) sum += g;
    report.gap_mean_s = sum / gaps.size();
    report.gap_max_s = *std::max_element(gaps.begin(), gaps.end());
    std::vector<double> sorted = gaps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2,
                     sorted.end());
    report.gap_median_s = sorted[sorted.size() / 2];
  }
  if (pairs.empty()) {
    throw InputError(reader.path(),
                     "no colour frame of " + s.color_topic +
                         " has a depth frame within --max_pair_gap_s " +
                         Fixed(options.max_pair_gap_s, 3) +
                         " s (nearest depth: median " +
                         Fixed(report.gap_median_s, 3) + " s, max " +
                         Fixed(report.gap_max_s, 3) + " s away)");
  }

  // --- Frames into a temporary folder beside SIDE.
  const std::string tmp_prefix = "." + options.side + ".import.";
  const fs::path tmp = row / (tmp_prefix + std::to_string(::getpid()));
  std::error_code ec;
  fs::create_directories(row, ec);
  if (ec)
    throw InputError(row.string(), "cannot create the folder: " + ec.message());
  // Temporary folders of killed runs (their process is gone).
  for (const auto& e : fs::directory_iterator(row, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(tmp_prefix, 0) != 0) continue;
    const long pid = std::strtol(name.c_str() + tmp_prefix.size(), nullptr, 10);
    if (pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) {
      std::error_code ignored;
      fs::remove_all(e.path(), ignored);
    }
  }
  fs::remove_all(tmp, ec);
  struct TmpGuard {
    fs::path p;
    bool keep = false;
    ~TmpGuard() {
      std::error_code e;
      if (!keep) fs::remove_all(p, e);
    }
  } guard{tmp};
  fs::create_directories(tmp / "color", ec);
  fs::create_directories(tmp / "depth", ec);
  if (ec)
    throw InputError(tmp.string(), "cannot create the folder: " + ec.message());

  std::optional<DepthRegistration> registration;
  if (!s.depth_aligned) {
    registration.emplace(depth_cam, color_cam, depth_from_color->Inverse(),
                         depth_scale);
  }
  std::optional<MotionEstimator> motion;
  if (options.min_motion_m > 0) motion.emplace(color_cam, depth_scale);

  auto decode_image = [&](const rosbag::MessageInstance& m) {
    return reader.Decode(
        m, [](const uint8_t* b, size_t n) { return DecodeImage(b, n); });
  };
  auto check_size = [&](const RosImage& img, const rosbag::MessageInstance& m,
                        const CameraIntrinsics& cam,
                        const std::string& info_topic) {
    if (static_cast<int>(img.width) != cam.width ||
        static_cast<int>(img.height) != cam.height) {
      reader.Fail(m.getTopic(), m.getTime(),
                  "image is " + std::to_string(img.width) + "x" +
                      std::to_string(img.height) + " but " + info_topic +
                      " says " + std::to_string(cam.width) + "x" +
                      std::to_string(cam.height));
    }
  };
  int written = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    const Pair& p = pairs[k];
    if (!motion && k % options.every != 0) continue;
    const rosbag::MessageInstance& cm = instances[color_times[p.color].index];
    const rosbag::MessageInstance& dm = instances[depth_times[p.depth].index];
    phase = Clock::now();
    const RosImage cimg = decode_image(cm);
    check_size(cimg, cm, color_cam, s.color_info_topic);
    const cv::Mat bgr = ColorToBgr(cimg, reader, cm);
    report.seconds_decode += since(phase);
    if (motion && written > 0) {
      phase = Clock::now();
      const std::optional<double> d = motion->Distance(bgr);
      report.seconds_motion += since(phase);
      if (d && *d < options.min_motion_m) continue;
      if (!d) ++report.motion_failures;
    }
    phase = Clock::now();
    const RosImage dimg = decode_image(dm);
    check_size(dimg, dm, depth_cam, s.depth_info_topic);
    cv::Mat depth = DepthToUnits(dimg, reader, dm);
    report.seconds_decode += since(phase);
    phase = Clock::now();
    if (registration) depth = registration->Register(depth);
    report.seconds_register += since(phase);
    phase = Clock::now();
    char stem[32];
    std::snprintf(stem, sizeof(stem), "%06d", written);
    WritePng((tmp / "color" / (std::string(stem) + ".png")).string(), bgr);
    WritePng((tmp / "depth" / (std::string(stem) + ".png")).string(), depth);
    report.seconds_write += since(phase);
    if (motion) {
      phase = Clock::now();
      motion->SetReference(bgr, depth);
      report.seconds_motion += since(phase);
    }
    report.kept_times_s.push_back(color_times[p.color].t - t0);
    ++written;
    maybe_progress([&] {
      return "import_bag: " + std::to_string(k + 1) + "/" +
             std::to_string(pairs.size()) + " paired frames (" +
             std::to_string(100 * (k + 1) / pairs.size()) + " %), " +
             std::to_string(written) + " written";
    });
  }
  report.written = written;

  // --- Check the side as validate_row does (every header, every depth frame
  // decoded), then move it into place.
  phase = Clock::now();
  const int checked = CheckSideFrames(tmp.string(), rig);
  fs::create_directories(side_dir, ec);
  if (ec)
    throw InputError(side_dir.string(),
                     "cannot create the folder: " + ec.message());
  const fs::path old =
      row / ("." + options.side + ".old." + std::to_string(::getpid()));
  fs::remove_all(old, ec);
  try {
    for (const char* sub : {"color", "depth"}) {
      if (fs::exists(side_dir / sub)) {
        fs::create_directories(old);
        fs::rename(side_dir / sub, old / sub);
      }
    }
    fs::rename(tmp / "color", side_dir / "color");
    fs::rename(tmp / "depth", side_dir / "depth");
  } catch (const fs::filesystem_error& e) {
    // Put the old frames back.
    for (const char* sub : {"color", "depth"}) {
      if (fs::exists(old / sub) && !fs::exists(side_dir / sub))
        fs::rename(old / sub, side_dir / sub, ec);
    }
    throw InputError(
        side_dir.string(),
        std::string("cannot move the frames into place: ") + e.what());
  }
  fs::remove_all(old, ec);
  WriteRig(rig_path.string(), rig);  // last

  // --- validate_row's checks on what was written.
  if (other_has_frames) {
    const RowDataset ds = RowDataset::Load(row.string());
    int counts[2] = {0, 0};
    for (const Side sd : {Side::kFront, Side::kBack}) {
      for (const Frame& f : ds.frames(sd)) {
        if (!f.depth_path.empty()) ds.ReadDepthMetres(f);
        ds.ReadAnnotation(f);
        ++counts[sd == Side::kFront ? 0 : 1];
      }
    }
    report.validation = "validate_row's checks passed on " + row.string() +
                        " (front " + std::to_string(counts[0]) +
                        " frames, back " + std::to_string(counts[1]) +
                        " frames)";
  } else {
    // The frames were decoded in the temporary folder; here the listing
    // against the rig.json as written.
    const int n = static_cast<int>(
        ListFrames(side_dir.string(), ReadRig(rig_path.string())).size());
    if (n != checked)
      throw InputError(side_dir.string(),
                       "holds " + std::to_string(n) + " frames, " +
                           std::to_string(checked) + " were written");
    report.validation = "validate_row's checks passed on " + options.side +
                        "/ (" + std::to_string(n) +
                        " frames, each with depth); validate_row --row_path " +
                        row.string() + " passes once " + other_side +
                        "/ is imported too";
  }
  report.seconds_check = since(phase);
  report.rig = rig;
  report.seconds =
      std::chrono::duration<double>(Clock::now() - wall_start).count();
  return report;
}

}  // namespace treemorph::recording
