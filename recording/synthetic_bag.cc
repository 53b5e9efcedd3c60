#include "recording/synthetic_bag.h"

#include <rosbag/bag.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "colmap_ext/error.h"
#include "recording/ros_messages.h"
#include "recording/ros_raw_message.h"

namespace treemorph::recording {
namespace {

constexpr double kGroundY = 1.1;  // ground plane, below the camera
constexpr double kWallZ = 3.5;    // wall behind the trunks
constexpr double kTrunkZ = 1.5;   // trunk axes (vertical)
constexpr double kTrunkSpacing = 1.2;
constexpr double kTrunkRadius = 0.1;

uint32_t Hash(int a, int b, int c) {
  uint32_t h = 2166136261u;
  for (int v : {a, b, c}) {
    h ^= static_cast<uint32_t>(v);
    h *= 16777619u;
    h ^= h >> 13;
  }
  return h;
}

cv::Vec3b CellColour(int object, int i, int j) {
  const uint32_t h = Hash(object, i, j);
  return cv::Vec3b(40 + (h & 0xff) % 200, 40 + ((h >> 8) & 0xff) % 200,
                   40 + ((h >> 16) & 0xff) % 200);
}

// Nearest hit along o + t d (t > 0); returns t (inf for none) and the colour.
double Trace(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
             cv::Vec3b* colour) {
  double best = std::numeric_limits<double>::infinity();
  int object = -1;
  Eigen::Vector3d hit;
  if (d.y() > 1e-12) {
    const double t = (kGroundY - o.y()) / d.y();
    if (t > 0 && t < best) best = t, object = 0;
  }
  if (d.z() > 1e-12) {
    const double t = (kWallZ - o.z()) / d.z();
    if (t > 0 && t < best) best = t, object = 1;
  }
  const int k0 = static_cast<int>(std::floor((o.x() - 4.0) / kTrunkSpacing));
  int trunk = 0;
  double trunk_cx = 0;
  for (int k = k0; k <= k0 + 8; ++k) {
    const double cx = 0.25 + k * kTrunkSpacing;
    const double ox = o.x() - cx, oz = o.z() - kTrunkZ;
    const double a = d.x() * d.x() + d.z() * d.z();
    const double b = 2 * (ox * d.x() + oz * d.z());
    const double c = ox * ox + oz * oz - kTrunkRadius * kTrunkRadius;
    const double disc = b * b - 4 * a * c;
    if (a < 1e-15 || disc < 0) continue;
    const double t = (-b - std::sqrt(disc)) / (2 * a);
    if (t > 0 && t < best) best = t, object = 2, trunk = k, trunk_cx = cx;
  }
  if (object < 0) return best;
  hit = o + best * d;
  if (colour) {
    if (object == 0) {
      *colour = CellColour(0, static_cast<int>(std::floor(hit.x() / 0.1)),
                           static_cast<int>(std::floor(hit.z() / 0.1)));
    } else if (object == 1) {
      *colour = CellColour(1, static_cast<int>(std::floor(hit.x() / 0.08)),
                           static_cast<int>(std::floor(hit.y() / 0.08)));
    } else {
      const double angle = std::atan2(hit.z() - kTrunkZ, hit.x() - trunk_cx);
      *colour = CellColour(
          2 + trunk, static_cast<int>(std::floor(angle * kTrunkRadius / 0.03)),
          static_cast<int>(std::floor(hit.y() / 0.05)));
    }
  }
  return best;
}

std::vector<Eigen::Vector3d> Rays(const CameraIntrinsics& camera) {
  std::vector<Eigen::Vector3d> rays(static_cast<size_t>(camera.width) *
                                    camera.height);
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector2d n = camera.CameraFromImage(Eigen::Vector2d(u, v));
      rays[static_cast<size_t>(v) * camera.width + u] =
          Eigen::Vector3d(n.x(), n.y(), 1.0);
    }
  }
  return rays;
}

void Render(const CameraIntrinsics& camera,
            const std::vector<Eigen::Vector3d>& rays,
            const Rigid3d& world_from_camera, double depth_scale,
            cv::Mat* depth, cv::Mat* bgr) {
  const Eigen::Matrix3d R = world_from_camera.RotationMatrix();
  const Eigen::Vector3d o = world_from_camera.translation;
  if (depth)
    *depth = cv::Mat(camera.height, camera.width, CV_16UC1, cv::Scalar(0));
  if (bgr)
    *bgr = cv::Mat(camera.height, camera.width, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector3d& ray =
          rays[static_cast<size_t>(v) * camera.width + u];
      cv::Vec3b colour(0, 0, 0);
      // The ray has z = 1 in the camera frame, so t is the camera z.
      const double t = Trace(o, R * ray, bgr ? &colour : nullptr);
      if (depth && std::isfinite(t)) {
        const double units = std::round(t / depth_scale);
        if (units >= 1 && units <= 65535) {
          depth->at<uint16_t>(v, u) = static_cast<uint16_t>(units);
        }
      }
      if (bgr) bgr->at<cv::Vec3b>(v, u) = colour;
    }
  }
}

RosCameraInfo InfoFor(const CameraIntrinsics& c, const std::string& model,
                      const RosHeader& header) {
  RosCameraInfo info;
  info.header = header;
  info.width = c.width;
  info.height = c.height;
  info.distortion_model = model;
  info.D.assign(5, 0.0);
  if (c.model == CameraModelId::kOpenCv) {
    info.D = {c.params[4], c.params[5], c.params[6], c.params[7], 0.0};
  } else if (c.model == CameraModelId::kFullOpenCv) {
    info.D = {c.params[4], c.params[5], c.params[6], c.params[7], c.params[8]};
  }
  const double fx = c.FocalX(), fy = c.FocalY();
  const double cx = c.PrincipalX(), cy = c.PrincipalY();
  const double K[9] = {fx, 0, cx, 0, fy, cy, 0, 0, 1};
  std::copy(K, K + 9, info.K);
  const double P[12] = {fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0};
  std::copy(P, P + 12, info.P);
  return info;
}

RosTransform ToRos(const Rigid3d& t) {
  RosTransform r;
  r.translation = t.translation;
  r.rotation = t.rotation.normalized();
  return r;
}

}  // namespace

CameraIntrinsics Pinhole(int w, int h, double f, double cx, double cy) {
  CameraIntrinsics c;
  c.model = CameraModelId::kPinhole;
  c.width = w;
  c.height = h;
  c.params = {f, f, cx, cy};
  return c;
}

const char* BagLayoutName(BagLayout layout) {
  return layout == BagLayout::kLibrealsense ? "librealsense" : "realsense-ros";
}

CameraIntrinsics SyntheticBagOptions::DefaultColor() {
  return Pinhole(640, 480, 615.0, 319.5, 239.5);
}
CameraIntrinsics SyntheticBagOptions::DefaultDepth() {
  return Pinhole(640, 480, 385.0, 320.2, 238.7);
}
Rigid3d SyntheticBagOptions::DefaultDepthFromColor() {
  const double yaw = 0.5 * M_PI / 180.0;
  return Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY())),
      Eigen::Vector3d(-0.015, 0.0002, 0.0005));
}

void SyntheticBagOptions::Check() const {
  RequireOption(num_frames >= 1, "SyntheticBagOptions", "num_frames",
                "must be >= 1");
  RequireOption(fps > 0, "SyntheticBagOptions", "fps", "must be > 0");
  RequireOption(depth_fps >= 0, "SyntheticBagOptions", "depth_fps",
                "must be >= 0");
  RequireOption(depth_scale > 0, "SyntheticBagOptions", "depth_scale",
                "must be > 0");
  RequireOption(
      compression == "none" || compression == "lz4" || compression == "bz2",
      "SyntheticBagOptions", "compression", "must be none, lz4 or bz2");
  RequireOption(color.width > 0 && depth.width > 0, "SyntheticBagOptions",
                "color/depth", "need a size");
}

Rigid3d SyntheticWorldFromColor(const SyntheticBagOptions& options, int i) {
  const int moving = std::max(0, i - options.still_frames);
  return Rigid3d(
      Eigen::Quaterniond::Identity(),
      Eigen::Vector3d(options.speed_mps * moving / options.fps, 0, 0));
}

cv::Mat RenderDepth(const CameraIntrinsics& camera,
                    const Rigid3d& world_from_camera, double depth_scale) {
  cv::Mat depth;
  Render(camera, Rays(camera), world_from_camera, depth_scale, &depth, nullptr);
  return depth;
}

cv::Mat RenderColor(const CameraIntrinsics& camera,
                    const Rigid3d& world_from_camera) {
  cv::Mat bgr;
  Render(camera, Rays(camera), world_from_camera, 1.0, nullptr, &bgr);
  return bgr;
}

std::vector<uint8_t> EncodeColorPixels(const cv::Mat& bgr,
                                       const std::string& encoding,
                                       uint32_t* step) {
  cv::Mat out;
  if (encoding == "rgb8") {
    cv::cvtColor(bgr, out, cv::COLOR_BGR2RGB);
  } else if (encoding == "bgr8") {
    out = bgr;
  } else if (encoding == "rgba8") {
    cv::cvtColor(bgr, out, cv::COLOR_BGR2RGBA);
  } else if (encoding == "bgra8") {
    cv::cvtColor(bgr, out, cv::COLOR_BGR2BGRA);
  } else if (encoding == "yuyv" || encoding == "yuv422") {
    // 4:2:2, two pixels share U and V (the mean of the pair); BT.601
    // video range (Y 16-235), as the cameras deliver it and as OpenCV's
    // YUV2BGR_YUYV / _UYVY decode it.
    out = cv::Mat(bgr.rows, bgr.cols, CV_8UC2);
    const bool uyvy = encoding == "yuv422";  // ROS yuv422 = UYVY byte order
    auto clamp = [](double v) {
      return static_cast<uint8_t>(
          std::min(255.0, std::max(0.0, std::round(v))));
    };
    for (int r = 0; r < bgr.rows; ++r) {
      const cv::Vec3b* in = bgr.ptr<cv::Vec3b>(r);
      uint8_t* o = out.ptr<uint8_t>(r);
      for (int c = 0; c + 1 < bgr.cols; c += 2) {
        double y[2], u = 0, v = 0;
        for (int k = 0; k < 2; ++k) {
          const double B = in[c + k][0], G = in[c + k][1], R = in[c + k][2];
          y[k] = 16 + 0.257 * R + 0.504 * G + 0.098 * B;
          u += 0.5 * (128 - 0.148 * R - 0.291 * G + 0.439 * B);
          v += 0.5 * (128 + 0.439 * R - 0.368 * G - 0.071 * B);
        }
        uint8_t* q = o + 2 * c;
        if (uyvy) {
          q[0] = clamp(u), q[1] = clamp(y[0]), q[2] = clamp(v),
          q[3] = clamp(y[1]);
        } else {
          q[0] = clamp(y[0]), q[1] = clamp(u), q[2] = clamp(y[1]),
          q[3] = clamp(v);
        }
      }
    }
  } else {
    throw std::invalid_argument("EncodeColorPixels: unknown encoding " +
                                encoding);
  }
  out = out.isContinuous() ? out : out.clone();
  *step = static_cast<uint32_t>(out.cols * out.elemSize());
  return std::vector<uint8_t>(out.data,
                              out.data + out.total() * out.elemSize());
}

void WriteSyntheticBag(const std::string& path, const SyntheticBagOptions& o) {
  o.Check();
  const bool rs = o.layout == BagLayout::kLibrealsense;
  const std::string depth_encoding =
      o.depth_encoding.empty() ? (rs ? "mono16" : "16UC1") : o.depth_encoding;
  const std::string color_topic =
      rs ? "/device_0/sensor_1/Color_0/image/data" : "/camera/color/image_raw";
  const std::string color_info_topic =
      rs ? "/device_0/sensor_1/Color_0/info/camera_info"
         : "/camera/color/camera_info";
  const std::string depth_topic =
      rs ? "/device_0/sensor_0/Depth_0/image/data"
         : (o.aligned_depth ? "/camera/aligned_depth_to_color/image_raw"
                            : "/camera/depth/image_rect_raw");
  const std::string depth_info_topic =
      rs ? "/device_0/sensor_0/Depth_0/info/camera_info"
         : (o.aligned_depth ? "/camera/aligned_depth_to_color/camera_info"
                            : "/camera/depth/camera_info");
  const std::string color_frame = "camera_color_optical_frame";
  const std::string depth_frame =
      o.aligned_depth ? color_frame : "camera_depth_optical_frame";
  const std::string tmp = path + ".tmp";
  try {
    rosbag::Bag bag;
    bag.open(tmp, rosbag::bagmode::Write);
    if (o.compression == "lz4") bag.setCompression(rosbag::compression::LZ4);
    if (o.compression == "bz2") bag.setCompression(rosbag::compression::BZ2);
    auto write = [&](const std::string& topic, double t,
                     const MessageType& type, std::vector<uint8_t> bytes) {
      RawMessage m;
      m.type = &type;
      m.bytes = std::move(bytes);
      bag.write(topic, t <= 0 ? ros::TIME_MIN : ros::Time(t), m);
    };
    const Rigid3d color_from_depth = o.depth_from_color.Inverse();
    const CameraIntrinsics depth_camera = o.aligned_depth ? o.color : o.depth;
    RosHeader none;
    // Static information first, as librealsense writes it (at TIME_MIN).
    if (rs) {
      write("/file_version", 0, kUInt32Type, EncodeUInt32(3));
      if (o.write_depth_units) {
        write("/device_0/sensor_0/option/Depth Units/value", 0, kFloat32Type,
              EncodeFloat32(static_cast<float>(o.depth_scale)));
      }
      if (o.write_depth_info) {
        write(depth_info_topic, 0, kCameraInfoType,
              EncodeCameraInfo(InfoFor(o.depth, "Brown Conrady", none)));
      }
      if (o.write_color_info) {
        RosCameraInfo info = InfoFor(o.color,
                                     o.color.model == CameraModelId::kPinhole
                                         ? "Inverse Brown Conrady"
                                         : "Brown Conrady",
                                     none);
        info.width += o.color_info_width_delta;
        write(color_info_topic, 0, kCameraInfoType, EncodeCameraInfo(info));
      }
      // tf/0: the reference stream (depth) into each stream.
      write("/device_0/sensor_0/Depth_0/tf/0", 0, kTransformType,
            EncodeTransform(ToRos(Rigid3d())));
      if (o.write_extrinsics) {
        write("/device_0/sensor_1/Color_0/tf/0", 0, kTransformType,
              EncodeTransform(ToRos(color_from_depth)));
      }
      write("/device_0/sensor_0/Infrared_2/tf/0", 0, kTransformType,
            EncodeTransform(
                ToRos(Rigid3d(Eigen::Quaterniond::Identity(),
                              Eigen::Vector3d(-o.baseline_m, 0, 0)))));
    } else if (o.write_extrinsics) {
      // camera_link = the depth optical frame here; the colour frame at
      // depth_from_color from it (TF: parent_from_child).
      std::vector<RosTransformStamped> tfs(2);
      tfs[0].header.frame_id = "camera_link";
      tfs[0].header.stamp = RosTime::FromSeconds(o.start_time_s);
      tfs[0].child_frame_id = "camera_depth_optical_frame";
      tfs[1].header = tfs[0].header;
      tfs[1].child_frame_id = color_frame;
      tfs[1].transform = ToRos(o.depth_from_color);
      write("/tf_static", o.start_time_s - 0.5, kTfMessageType,
            EncodeTfMessage(tfs));
    }
    if (!rs) {
      // The right IR camera's info (its P holds -fx * baseline), and with
      // aligned depth the raw depth's info (the IR camera's intrinsics).
      RosHeader h;
      h.stamp = RosTime::FromSeconds(o.start_time_s);
      h.frame_id = "camera_infra2_optical_frame";
      RosCameraInfo ir2 = InfoFor(o.depth, "plumb_bob", h);
      ir2.P[3] = -o.depth.FocalX() * o.baseline_m;
      write("/camera/infra2/camera_info", o.start_time_s - 0.5, kCameraInfoType,
            EncodeCameraInfo(ir2));
      if (o.aligned_depth) {
        h.frame_id = "camera_depth_optical_frame";
        write("/camera/depth/camera_info", o.start_time_s - 0.5,
              kCameraInfoType,
              EncodeCameraInfo(InfoFor(o.depth, "plumb_bob", h)));
      }
    }
    const std::vector<Eigen::Vector3d> color_rays = Rays(o.color);
    const std::vector<Eigen::Vector3d> depth_rays = Rays(depth_camera);
    const double depth_fps = o.depth_fps > 0 ? o.depth_fps : o.fps;
    const double duration = (o.num_frames - 1) / o.fps;
    const int num_depth =
        static_cast<int>(std::floor(duration * depth_fps + 1e-9)) + 1;
    // Interleave colour and depth frames in time order.
    int ci = 0, di = 0;
    while (ci < o.num_frames || di < num_depth) {
      const double tc = ci < o.num_frames ? ci / o.fps : 1e300;
      const double td =
          di < num_depth ? di / depth_fps + o.depth_time_offset_s : 1e300;
      const bool colour_next = tc <= td;
      const double t_rel = colour_next ? tc : td;
      const double stamp = o.start_time_s + t_rel;
      // The camera pose at this instant (linear in time along the path).
      const double frame_pos = t_rel * o.fps;
      Rigid3d world_from_color = SyntheticWorldFromColor(o, 0);
      {
        const double moving = std::max(0.0, frame_pos - o.still_frames);
        world_from_color.translation.x() = o.speed_mps * moving / o.fps;
      }
      RosHeader header;
      header.stamp = RosTime::FromSeconds(stamp);
      // realsense-ros: the bag time is when the message arrived.
      const double bag_time =
          rs ? stamp : stamp + (colour_next ? 0.004 : 0.007);
      if (colour_next) {
        header.seq = ci;
        header.frame_id = color_frame;
        if (o.write_color) {
          cv::Mat bgr;
          Render(o.color, color_rays, world_from_color, 1.0, nullptr, &bgr);
          RosImage img;
          img.header = header;
          img.width = o.color.width;
          img.height = o.color.height;
          img.encoding = o.color_encoding_label.empty()
                             ? o.color_encoding
                             : o.color_encoding_label;
          img.data = EncodeColorPixels(bgr, o.color_encoding, &img.step);
          write(color_topic, bag_time, kImageType, EncodeImage(img));
          if (!rs && o.write_color_info) {
            RosCameraInfo info = InfoFor(o.color, "plumb_bob", header);
            info.width += o.color_info_width_delta;
            write(color_info_topic, bag_time, kCameraInfoType,
                  EncodeCameraInfo(info));
          }
        }
        ++ci;
      } else {
        header.seq = di;
        header.frame_id = depth_frame;
        if (o.write_depth) {
          const Rigid3d world_from_depth =
              o.aligned_depth ? world_from_color
                              : world_from_color * color_from_depth;
          cv::Mat depth;
          Render(depth_camera, depth_rays, world_from_depth, o.depth_scale,
                 &depth, nullptr);
          RosImage img;
          img.header = header;
          img.width = depth_camera.width;
          img.height = depth_camera.height;
          img.encoding = depth_encoding;
          img.is_bigendian = o.depth_big_endian ? 1 : 0;
          img.step = depth_camera.width * 2;
          img.data.resize(static_cast<size_t>(img.step) * img.height);
          for (int r = 0; r < depth.rows; ++r) {
            const uint16_t* in = depth.ptr<uint16_t>(r);
            uint8_t* out = img.data.data() + static_cast<size_t>(r) * img.step;
            for (int c = 0; c < depth.cols; ++c) {
              const uint8_t lo = in[c] & 0xff, hi = in[c] >> 8;
              out[2 * c] = o.depth_big_endian ? hi : lo;
              out[2 * c + 1] = o.depth_big_endian ? lo : hi;
            }
          }
          write(depth_topic, bag_time, kImageType, EncodeImage(img));
          if (!rs && o.write_depth_info) {
            write(depth_info_topic, bag_time, kCameraInfoType,
                  EncodeCameraInfo(InfoFor(depth_camera, "plumb_bob", header)));
          }
        }
        ++di;
      }
    }
    bag.close();
    std::filesystem::rename(tmp, path);
  } catch (const rosbag::BagException& e) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw InputError(path, std::string("cannot write the bag: ") + e.what());
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
}

}  // namespace treemorph::recording
