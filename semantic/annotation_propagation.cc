#include "semantic/annotation_propagation.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "colmap_ext/error.h"
#include "colmap_ext/statistics.h"

namespace treemorph {
namespace {

std::vector<cv::Point> ToCvPolygon(const std::vector<Eigen::Vector2d>& poly) {
  // fillPoly with 8 fractional bits: pixel centres at integer coordinates,
  // as the OpenCV convention of the polygon.
  std::vector<cv::Point> out;
  for (const Eigen::Vector2d& p : poly) {
    out.emplace_back(static_cast<int>(std::lround(p.x() * 256)),
                     static_cast<int>(std::lround(p.y() * 256)));
  }
  return out;
}

}  // namespace

void PropagationOptions::Check() const {
  RequireOption(std::isfinite(max_trunk_depth_deviation_m) &&
                    max_trunk_depth_deviation_m > 0,
                "PropagationOptions", "max_trunk_depth_deviation_m",
                "must be positive");
  RequireOption(min_trunk_points >= 3, "PropagationOptions", "min_trunk_points",
                "must be >= 3");
  RequireOption(min_projected_points >= 3, "PropagationOptions",
                "min_projected_points", "must be >= 3");
  RequireOption(std::isfinite(on_trunk_tolerance_m) && on_trunk_tolerance_m > 0,
                "PropagationOptions", "on_trunk_tolerance_m",
                "must be positive");
  RequireOption(std::isfinite(max_median_offset_m) && max_median_offset_m > 0,
                "PropagationOptions", "max_median_offset_m",
                "must be positive");
  RequireOption(max_off_trunk_fraction >= 0 && max_off_trunk_fraction <= 1,
                "PropagationOptions", "max_off_trunk_fraction",
                "must be in [0, 1]");
  RequireOption(min_valid_fraction >= 0 && min_valid_fraction <= 1,
                "PropagationOptions", "min_valid_fraction",
                "must be in [0, 1]");
  RequireOption(point_stride >= 1, "PropagationOptions", "point_stride",
                "must be >= 1");
}

cv::Mat PolygonMask(const std::vector<Eigen::Vector2d>& polygon,
                    cv::Size size) {
  cv::Mat mask(size, CV_8U, cv::Scalar(0));
  if (polygon.size() < 3) return mask;
  const std::vector<std::vector<cv::Point>> polys = {ToCvPolygon(polygon)};
  cv::fillPoly(mask, polys, cv::Scalar(255), cv::LINE_8, 8);
  return mask;
}

std::vector<Eigen::Vector2d> ClipPolygonToImage(
    const std::vector<Eigen::Vector2d>& polygon, int width, int height) {
  std::vector<Eigen::Vector2d> out = polygon;
  const double lo_x = -0.5, hi_x = width - 0.5, lo_y = -0.5,
               hi_y = height - 0.5;
  // Each edge: inside(p) and the intersection with the boundary.
  for (int edge = 0; edge < 4 && !out.empty(); ++edge) {
    auto inside = [&](const Eigen::Vector2d& p) {
      switch (edge) {
        case 0:
          return p.x() >= lo_x;
        case 1:
          return p.x() <= hi_x;
        case 2:
          return p.y() >= lo_y;
        default:
          return p.y() <= hi_y;
      }
    };
    auto cut = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
      double t;
      switch (edge) {
        case 0:
          t = (lo_x - a.x()) / (b.x() - a.x());
          break;
        case 1:
          t = (hi_x - a.x()) / (b.x() - a.x());
          break;
        case 2:
          t = (lo_y - a.y()) / (b.y() - a.y());
          break;
        default:
          t = (hi_y - a.y()) / (b.y() - a.y());
          break;
      }
      Eigen::Vector2d p = a + t * (b - a);
      // Exactly on the boundary despite rounding.
      p.x() = std::clamp(p.x(), lo_x, hi_x);
      p.y() = std::clamp(p.y(), lo_y, hi_y);
      return p;
    };
    std::vector<Eigen::Vector2d> in = std::move(out);
    out.clear();
    for (size_t i = 0; i < in.size(); ++i) {
      const Eigen::Vector2d& cur = in[i];
      const Eigen::Vector2d& prev = in[(i + in.size() - 1) % in.size()];
      if (inside(cur)) {
        if (!inside(prev)) out.push_back(cut(prev, cur));
        out.push_back(cur);
      } else if (inside(prev)) {
        out.push_back(cut(prev, cur));
      }
    }
  }
  return out;
}

std::vector<Eigen::Vector3d> TrunkPointsFromPolygon(
    const CameraIntrinsics& camera, const Rigid3d& world_from_camera,
    const cv::Mat& depth_m, const std::vector<Eigen::Vector2d>& polygon,
    const PropagationOptions& options) {
  options.Check();
  if (depth_m.type() != CV_32F || depth_m.cols != camera.width ||
      depth_m.rows != camera.height) {
    throw std::invalid_argument(
        "TrunkPointsFromPolygon: depth must be CV_32F of the camera's size");
  }
  const cv::Mat mask = PolygonMask(polygon, depth_m.size());
  std::vector<double> depths;
  for (int v = 0; v < depth_m.rows; v += options.point_stride) {
    for (int u = 0; u < depth_m.cols; u += options.point_stride) {
      const float z = depth_m.at<float>(v, u);
      if (mask.at<uint8_t>(v, u) && z > 0) depths.push_back(z);
    }
  }
  std::vector<Eigen::Vector3d> points;
  if (depths.empty()) return points;
  const double median = UpperMedian(depths);
  for (int v = 0; v < depth_m.rows; v += options.point_stride) {
    for (int u = 0; u < depth_m.cols; u += options.point_stride) {
      const float z = depth_m.at<float>(v, u);
      if (!mask.at<uint8_t>(v, u) || !(z > 0) ||
          std::abs(z - median) > options.max_trunk_depth_deviation_m) {
        continue;
      }
      const Eigen::Vector2d xy = camera.CameraFromImage(Eigen::Vector2d(u, v));
      points.push_back(world_from_camera *
                       Eigen::Vector3d(xy.x() * z, xy.y() * z, z));
    }
  }
  return points;
}

bool ProposeTrunkRegion(const CameraIntrinsics& camera,
                        const Rigid3d& world_from_camera,
                        const cv::Mat& depth_m,
                        const std::vector<Eigen::Vector3d>& trunk_points_world,
                        const std::string& tree_id,
                        const PropagationOptions& options,
                        TrunkProposal* proposal) {
  options.Check();
  if (depth_m.type() != CV_32F || depth_m.cols != camera.width ||
      depth_m.rows != camera.height) {
    throw std::invalid_argument(
        "ProposeTrunkRegion: depth must be CV_32F of the camera's size");
  }
  const Rigid3d cam_from_world = world_from_camera.Inverse();
  std::vector<cv::Point2f> projected;
  std::vector<double> projected_depths;
  for (const Eigen::Vector3d& x : trunk_points_world) {
    const Eigen::Vector3d xc = cam_from_world * x;
    Eigen::Vector2d uv;
    if (!camera.ImageFromCamera(xc, &uv)) continue;
    if (!IsInsideImage(uv, camera.width, camera.height)) continue;
    projected.emplace_back(static_cast<float>(uv.x()),
                           static_cast<float>(uv.y()));
    projected_depths.push_back(xc.z());
  }
  if (static_cast<int>(projected.size()) < options.min_projected_points) {
    return false;
  }
  std::vector<cv::Point2f> hull;
  cv::convexHull(projected, hull);
  std::vector<Eigen::Vector2d> polygon;
  for (const cv::Point2f& p : hull) polygon.emplace_back(p.x, p.y);
  polygon = ClipPolygonToImage(polygon, camera.width, camera.height);
  if (polygon.size() < 3) return false;

  TrunkProposal p;
  p.tree_id = tree_id;
  p.polygon = polygon;
  p.num_projected_points = static_cast<int>(projected.size());
  p.projected_depth_m = UpperMedian(projected_depths);
  const double spread = 0.5 * (Quantile(projected_depths, 0.95) -
                               Quantile(projected_depths, 0.05));
  const double tolerance = spread + options.on_trunk_tolerance_m;
  p.on_trunk_tolerance_m = tolerance;
  const cv::Mat mask = PolygonMask(polygon, depth_m.size());
  std::vector<double> depths;
  for (int v = 0; v < depth_m.rows; ++v) {
    for (int u = 0; u < depth_m.cols; ++u) {
      if (!mask.at<uint8_t>(v, u)) continue;
      ++p.num_pixels;
      const float z = depth_m.at<float>(v, u);
      if (!(z > 0)) continue;
      ++p.num_valid_pixels;
      depths.push_back(z);
      if (std::abs(z - p.projected_depth_m) <= tolerance) ++p.num_on_trunk;
    }
  }
  p.median_depth_m = UpperMedian(depths);
  p.off_trunk_fraction =
      p.num_valid_pixels > 0
          ? 1.0 - static_cast<double>(p.num_on_trunk) / p.num_valid_pixels
          : 1.0;
  p.reason = "ok";
  if (p.num_pixels == 0 ||
      p.num_valid_pixels < options.min_valid_fraction * p.num_pixels) {
    p.reason = "no_depth";
  } else if (std::abs(p.median_depth_m - p.projected_depth_m) >
             options.max_median_offset_m) {
    p.reason = "median_offset";
  } else if (p.off_trunk_fraction > options.max_off_trunk_fraction) {
    p.reason = "off_trunk";
  }
  p.flagged = p.reason != "ok";
  *proposal = std::move(p);
  return true;
}

cv::Mat DrawProposalOverlay(const cv::Mat& color_bgr, const cv::Mat& depth_m,
                            const std::vector<TrunkProposal>& proposals,
                            const PropagationOptions& options) {
  cv::Mat out = color_bgr.clone();
  for (const TrunkProposal& p : proposals) {
    const cv::Mat mask = PolygonMask(p.polygon, out.size());
    for (int v = 0; v < out.rows; ++v) {
      for (int u = 0; u < out.cols; ++u) {
        if (!mask.at<uint8_t>(v, u)) continue;
        const float z = depth_m.empty() ? 0.f : depth_m.at<float>(v, u);
        if (!(z > 0)) continue;
        const bool on =
            std::abs(z - p.projected_depth_m) <= p.on_trunk_tolerance_m;
        cv::Vec3b& px = out.at<cv::Vec3b>(v, u);
        const cv::Vec3b tint =
            on ? cv::Vec3b(0, 255, 0) : cv::Vec3b(255, 0, 255);
        for (int c = 0; c < 3; ++c) {
          px[c] = static_cast<uint8_t>((px[c] + tint[c]) / 2);
        }
      }
    }
    const cv::Scalar colour =
        p.flagged ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 255, 0);
    const std::vector<std::vector<cv::Point>> polys = {ToCvPolygon(p.polygon)};
    cv::polylines(out, polys, true, colour, 2, cv::LINE_AA, 8);
    if (!p.polygon.empty()) {
      const cv::Point anchor(
          static_cast<int>(p.polygon[0].x()),
          std::max(12, static_cast<int>(p.polygon[0].y()) - 4));
      cv::putText(out, p.tree_id + (p.flagged ? " CHECK: " + p.reason : ""),
                  anchor, cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                  cv::LINE_AA);
    }
  }
  return out;
}

LabelMeShape ProposalShape(const TrunkProposal& proposal) {
  LabelMeShape s;
  s.kind = AnnotationKind::kTrunk;
  s.tree_id = proposal.tree_id;
  s.label = "trunk:" + proposal.tree_id;
  s.shape_type = "polygon";
  s.points = proposal.polygon;
  s.is_proposal = true;
  if (proposal.flagged) {
    s.description = "proposal flagged: " + proposal.reason;
  }
  return s;
}

}  // namespace treemorph
