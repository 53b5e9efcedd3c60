// `treemorph synth_montage`: a PNG contact sheet of a row dataset (colour,
// false-colour depth, annotation overlay), to look at synthetic (or real)
// frames.

#include <algorithm>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/error.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph::cli {
namespace {

cv::Mat FalseColourDepth(const cv::Mat& depth_m, double max_m) {
  cv::Mat scaled(depth_m.size(), CV_8U);
  for (int y = 0; y < depth_m.rows; ++y) {
    for (int x = 0; x < depth_m.cols; ++x) {
      const float z = depth_m.at<float>(y, x);
      scaled.at<uint8_t>(y, x) =
          z > 0
              ? static_cast<uint8_t>(std::clamp(255.0 * z / max_m, 1.0, 255.0))
              : 0;
    }
  }
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_TURBO);
  colour.setTo(cv::Scalar(0, 0, 0), scaled == 0);
  return colour;
}

cv::Mat Overlay(const cv::Mat& color, const std::optional<LabelMeFile>& ann) {
  cv::Mat out = color.clone();
  if (!ann) return out;
  for (const LabelMeShape& s : ann->shapes) {
    const cv::Scalar c = s.kind == AnnotationKind::kTrunk
                             ? cv::Scalar(0, 0, 255)
                             : cv::Scalar(255, 200, 0);
    std::vector<cv::Point> pts;
    if (s.shape_type == "rectangle" && s.points.size() == 2) {
      const auto& a = s.points[0];
      const auto& b = s.points[1];
      pts = {cv::Point(a.x(), a.y()), cv::Point(b.x(), a.y()),
             cv::Point(b.x(), b.y()), cv::Point(a.x(), b.y())};
    } else {
      for (const auto& p : s.points)
        pts.emplace_back(std::lround(p.x()), std::lround(p.y()));
    }
    cv::polylines(out, std::vector<std::vector<cv::Point>>{pts}, true, c, 1,
                  cv::LINE_AA);
    if (!pts.empty()) {
      cv::putText(out, s.label, pts[0] + cv::Point(0, -3),
                  cv::FONT_HERSHEY_SIMPLEX, 0.35, c, 1, cv::LINE_AA);
    }
  }
  return out;
}

int RunSynthMontage(int argc, char** argv) {
  return RunGuarded("synth_montage", [&]() {
    std::string row_dir, output, side_name = "both";
    int count = 4;
    double max_depth = 6.0;
    Options options(
        "synth_montage",
        "Writes a PNG contact sheet of a row dataset: per chosen frame "
        "colour | false-colour depth (black = no depth) | annotation "
        "overlay (trunk polygons red, ground shapes cyan).");
    options.AddRequired("row", &row_dir, "row dataset folder");
    options.AddRequired("output", &output, "PNG to write");
    options.Add("side", &side_name, "front | back | both");
    options.Add("count", &count, "frames per side (annotated frames first)");
    options.Add("max_depth", &max_depth,
                "depth (m) at the end of the colour map");
    if (!options.Parse(argc, argv)) return 0;
    if (count < 1 || count > 50)
      throw std::invalid_argument("--count must be in [1, 50]");
    const RowDataset row = RowDataset::Load(row_dir);
    std::vector<Side> sides;
    if (side_name == "both") {
      sides = {Side::kFront, Side::kBack};
    } else {
      sides = {ParseSide(side_name)};
    }
    std::vector<cv::Mat> rows;
    for (Side side : sides) {
      const auto& frames = row.frames(side);
      std::vector<size_t> chosen;
      std::vector<size_t> annotated;
      for (size_t i = 0; i < frames.size(); ++i) {
        if (!frames[i].annotation_path.empty()) annotated.push_back(i);
      }
      const int n_ann =
          std::min<int>(static_cast<int>(annotated.size()), (count + 1) / 2);
      for (int k = 0; k < n_ann; ++k) {
        chosen.push_back(annotated[k * annotated.size() / std::max(1, n_ann)]);
      }
      for (int k = 0; static_cast<int>(chosen.size()) < count && k < count;
           ++k) {
        const size_t i = (k + 0.5) * frames.size() / count;
        if (std::find(chosen.begin(), chosen.end(), i) == chosen.end())
          chosen.push_back(i);
      }
      std::sort(chosen.begin(), chosen.end());
      for (size_t i : chosen) {
        const Frame& f = frames[i];
        cv::Mat color = row.ReadColor(f);
        cv::Mat depth = f.depth_path.empty()
                            ? cv::Mat(color.size(), CV_32F, cv::Scalar(0))
                            : row.ReadDepthMetres(f);
        cv::Mat panels;
        cv::hconcat(
            std::vector<cv::Mat>{color, FalseColourDepth(depth, max_depth),
                                 Overlay(color, row.ReadAnnotation(f))},
            panels);
        cv::putText(panels, std::string(SideName(side)) + " " + f.stem,
                    cv::Point(5, 15), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                    cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
        rows.push_back(panels);
      }
    }
    cv::Mat sheet;
    cv::vconcat(rows, sheet);
    RequireInput(cv::imwrite(output, sheet), output, "cannot write the PNG");
    std::cout << "wrote " << output << " (" << rows.size() << " frames, "
              << sheet.cols << "x" << sheet.rows << ")\n";
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND(
    "synth_montage", "PNG contact sheet of a row: colour, depth, annotations",
    RunSynthMontage);

}  // namespace treemorph::cli
