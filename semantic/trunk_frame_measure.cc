#include "semantic/trunk_frame_measure.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <regex>
#include <sstream>

#include "semantic/trunk_edges.h"

namespace treemorph {

std::optional<std::pair<int, int>> ParseBandRows(const std::string& text) {
  static const std::regex re("band rows ([0-9]+)-([0-9]+)");
  std::smatch m;
  if (!std::regex_search(text, m, re)) return std::nullopt;
  const int a = std::stoi(m[1].str()), b = std::stoi(m[2].str());
  if (b < a) return std::nullopt;
  return std::make_pair(a, b);
}

std::optional<double> PlainTrunkDiameter(
    const cv::Mat& depth_m, const CameraIntrinsics& camera,
    const std::vector<Eigen::Vector2d>& polygon,
    std::optional<std::pair<int, int>> band_rows) {
  const cv::Mat mask = TrunkPolygonMask(polygon, depth_m.size());
  int r0 = -1, r1 = -1;
  for (int v = 0; v < mask.rows; ++v) {
    if (cv::countNonZero(mask.row(v)) > 0) {
      if (r0 < 0) r0 = v;
      r1 = v;
    }
  }
  if (r0 < 0) return std::nullopt;
  int b0, b1;
  if (band_rows) {
    b0 = std::max(r0, band_rows->first);
    b1 = std::min(r1, band_rows->second);
  } else {
    const int h = r1 - r0 + 1;
    b0 = r0 + h / 3;
    b1 = r1 - h / 3;
  }
  if (b1 < b0) return std::nullopt;
  double width_sum = 0.0;
  int rows = 0;
  std::vector<float> zs;
  for (int v = b0; v <= b1; ++v) {
    const int w = cv::countNonZero(mask.row(v));
    if (w == 0) continue;
    width_sum += w;
    ++rows;
    for (int u = 0; u < mask.cols; ++u) {
      const float z = depth_m.at<float>(v, u);
      if (mask.at<uint8_t>(v, u) && z > 0.0f) zs.push_back(z);
    }
  }
  if (rows == 0 || zs.empty()) return std::nullopt;
  std::nth_element(zs.begin(), zs.begin() + zs.size() / 2, zs.end());
  const double z_med = zs[zs.size() / 2];
  return width_sum / rows * z_med / camera.FocalX();
}

std::vector<TrunkFrameMeasurement> MeasureTrunkFrames(
    const TrunkFrameSet& set, const TrunkFitOptions& options,
    const std::function<void(const TrunkFrameMeasurement&)>& progress) {
  options.Check();
  std::vector<TrunkFrameMeasurement> out;
  for (const Frame& frame : set.frames()) {
    const std::optional<LabelMeFile> ann = set.ReadAnnotation(frame);
    if (!ann) continue;
    const auto trunks = ann->ShapesOfKind(AnnotationKind::kTrunk);
    if (trunks.empty()) continue;
    const LabelMeShape& shape = *trunks.front();
    TrunkFrameMeasurement m;
    m.frame = frame.stem;
    m.tree_id = shape.tree_id;
    TrunkFrameInput input;
    input.camera = set.rig().color;
    input.depth_m = set.ReadDepthMetres(frame);
    input.color = set.ReadColor(frame);
    input.polygon = shape.points;
    TrunkFitOptions full = options;
    full.use_2d_constraints = true;
    m.full = FitTrunkFrame(input, full);
    TrunkFitOptions depth_only = options;
    depth_only.use_2d_constraints = false;
    m.depth_only = FitTrunkFrame(input, depth_only);
    m.plain_m = PlainTrunkDiameter(input.depth_m, input.camera, shape.points,
                                   ParseBandRows(shape.description));
    if (const TrunkGroundTruth* gt = set.FindGroundTruth(frame.stem)) {
      m.ground_truth_m = gt->diameter_m;
    }
    out.push_back(m);
    if (progress) progress(out.back());
  }
  return out;
}

std::optional<double> MethodDiameter(const TrunkFrameMeasurement& m,
                                     TrunkMethod method) {
  switch (method) {
    case TrunkMethod::kFull:
      if (m.full.status == TrunkFitStatus::kOk) return m.full.diameter_m();
      return std::nullopt;
    case TrunkMethod::kDepthOnly:
      if (m.depth_only.status == TrunkFitStatus::kOk) {
        return m.depth_only.diameter_m();
      }
      return std::nullopt;
    case TrunkMethod::kPlain:
      return m.plain_m;
  }
  return std::nullopt;
}

DiameterErrorStats ComputeDiameterErrors(
    const std::vector<TrunkFrameMeasurement>& measurements,
    TrunkMethod method) {
  DiameterErrorStats s;
  std::vector<double> abs_err;
  double signed_sum = 0.0;
  for (const auto& m : measurements) {
    if (!m.ground_truth_m) continue;
    ++s.num_frames;
    const std::optional<double> d = MethodDiameter(m, method);
    if (!d) continue;
    const double e = 1000.0 * (*d - *m.ground_truth_m);
    abs_err.push_back(std::abs(e));
    signed_sum += e;
  }
  s.num_measured = static_cast<int>(abs_err.size());
  if (abs_err.empty()) return s;
  double sum = 0.0;
  for (double e : abs_err) sum += e;
  s.mae_mm = sum / abs_err.size();
  s.mean_signed_mm = signed_sum / abs_err.size();
  std::sort(abs_err.begin(), abs_err.end());
  const size_t n = abs_err.size();
  s.median_abs_mm =
      n % 2 ? abs_err[n / 2] : 0.5 * (abs_err[n / 2 - 1] + abs_err[n / 2]);
  s.max_abs_mm = abs_err.back();
  return s;
}

std::string TrunkMeasurementsCsv(
    const std::vector<TrunkFrameMeasurement>& measurements,
    TrunkMethod method) {
  std::ostringstream os;
  os << "frame,tree_id,trunk_diameter_m,status\n";
  for (const auto& m : measurements) {
    const std::optional<double> d = MethodDiameter(m, method);
    std::string status;
    switch (method) {
      case TrunkMethod::kFull:
        status = TrunkFitStatusName(m.full.status);
        break;
      case TrunkMethod::kDepthOnly:
        status = TrunkFitStatusName(m.depth_only.status);
        break;
      case TrunkMethod::kPlain:
        status = m.plain_m ? "ok" : "no_depth";
        break;
    }
    os << m.frame << "," << m.tree_id << ",";
    if (d) {
      char buf[32];
      std::snprintf(buf, sizeof(buf), "%.6f", *d);
      os << buf;
    }
    os << "," << status << "\n";
  }
  return os.str();
}

}  // namespace treemorph
