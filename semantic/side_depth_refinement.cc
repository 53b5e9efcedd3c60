#include "semantic/side_depth_refinement.h"

#include <algorithm>
#include <chrono>
#include <filesystem>

#include "colmap_ext/error.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;

bool SameFolder(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}

}  // namespace

void SideDepthPlanOptions::Check() const {
  RequireOption(frames == "all" || frames == "annotated",
                "SideDepthPlanOptions", "frames", "must be all or annotated");
  RequireOption(annotated_neighbors >= 0, "SideDepthPlanOptions",
                "annotated_neighbors", "must be >= 0");
}

SideDepthPlan PlanSideDepthRefinement(
    const std::vector<Frame>& frames,
    const std::vector<std::optional<Rigid3d>>& poses,
    const SideDepthPlanOptions& o, const std::string& model_path,
    const std::string& side_dir) {
  o.Check();
  if (poses.size() != frames.size()) {
    throw std::invalid_argument(
        "PlanSideDepthRefinement: one pose slot per frame expected");
  }
  std::vector<char> wanted(frames.size(), o.frames == "all");
  if (o.frames == "annotated") {
    const size_t k = static_cast<size_t>(o.annotated_neighbors);
    for (size_t i = 0; i < frames.size(); ++i) {
      if (frames[i].annotation_path.empty()) continue;
      const size_t lo = i >= k ? i - k : 0;
      const size_t hi = std::min(frames.size() - 1, i + k);
      for (size_t j = lo; j <= hi; ++j) wanted[j] = 1;
    }
  }
  SideDepthPlan plan;
  for (size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].depth_path.empty()) continue;
    if (poses[i]) {
      if (wanted[i]) plan.refined.push_back(plan.registered.size());
      plan.registered.push_back(i);
      plan.poses.push_back(*poses[i]);
    } else {
      plan.floating_only.push_back(i);
    }
  }
  if (plan.registered.empty()) {
    throw InputError(model_path, "no frame of " + side_dir +
                                     " with depth is registered in the model");
  }
  // Registered frames not refined: floating filter only.
  for (size_t k = 0; k < plan.registered.size(); ++k) {
    if (!std::binary_search(plan.refined.begin(), plan.refined.end(), k)) {
      plan.floating_only.push_back(plan.registered[k]);
      ++plan.num_floating_only_registered;
    }
  }
  return plan;
}

SideDepthRefinementReport RefineSideDepth(
    const RowDataset& row, Side side, const SideDepthPlan& plan,
    const DepthNoiseModel& noise, const DepthRefinementOptions& o,
    const std::string& output_dir, const RefinedFrameCallback& on_frame) {
  o.Check();
  const fs::path side_dir = row.SideDir(side);
  const fs::path out_dir = output_dir;
  for (const char* protected_dir : {"depth", "color"}) {
    if (SameFolder(out_dir, side_dir / protected_dir)) {
      throw InputError(output_dir,
                       std::string("refusing to write refined depth into "
                                   "the row's ") +
                           protected_dir +
                           " folder; choose another --output_path (e.g. "
                           "WORKSPACE/" +
                           SideName(side) + "/depth_refined)");
    }
  }
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (!fs::is_directory(out_dir)) {
    throw InputError(output_dir, "cannot create the output folder");
  }
  const std::vector<Frame>& frames = row.frames(side);
  const Rig& rig = row.rig();
  DepthSequenceRefiner refiner(rig.color, noise, o, plan.poses, [&](size_t k) {
    return row.ReadDepthMetres(frames[plan.registered[k]]);
  });
  SideDepthRefinementReport out;
  const auto start = std::chrono::steady_clock::now();
  for (size_t n = 0; n < plan.refined.size(); ++n) {
    const size_t k = plan.refined[n];
    const Frame& frame = frames[plan.registered[k]];
    DepthRefinementReport r;
    const cv::Mat refined = refiner.RefineFrame(k, &r);
    WriteDepthPng((out_dir / (frame.stem + ".png")).string(), refined,
                  rig.depth_scale);
    ++out.num_written;
    out.total += r;
    if (on_frame) on_frame(n, plan.refined.size(), frame, r);
  }
  for (const size_t i : plan.floating_only) {
    cv::Mat depth = row.ReadDepthMetres(frames[i]);
    out.num_removed_floating_only += RemoveFloatingPixels(
        refiner.rays(), FloatingRadiusOf(noise, o), o.floating_min_neighbors,
        &depth, o.tsdf.num_threads);
    WriteDepthPng((out_dir / (frames[i].stem + ".png")).string(), depth,
                  rig.depth_scale);
    ++out.num_written;
  }
  out.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return out;
}

}  // namespace treemorph
