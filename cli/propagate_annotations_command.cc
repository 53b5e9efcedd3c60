// treemorph propagate_annotations --row_path ROW --side SIDE
//     --input_path METRIC_MODEL --output_path DIR [--num_following N]
//
// The annotation aid of Sec. "Trunk Region-of-Interest Selection"
// (semantic/annotation_propagation.h): the trunk points of every annotated
// frame (ROW/SIDE/annotations, "trunk:<tree_id>" polygons) are projected
// into the following N frames with the metric poses; their convex hull is
// the proposed trunk polygon. Propagation of a tree stops at the next frame
// that the user annotated for the same tree. Writes
//   DIR/annotations/<stem>.json  LabelMe, shapes flagged {"proposal": true}
//   DIR/overlays/<stem>.png      review images (green: depth on the trunk,
//                                magenta: off it; red outline = flagged)
//   DIR/proposals.csv            one row per proposal
// and prints the frames whose proposals need re-annotation.

#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/annotation_propagation.h"
#include "colmap_ext/row_model.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;

int RunPropagateAnnotations(int argc, char** argv) {
  return RunGuarded("propagate_annotations", [&] {
    std::string row_path, side_name, input_path, output_path;
    int num_following = 10;
    PropagationOptions o;
    Options options(
        "propagate_annotations",
        "Projects the annotated trunk points into the following frames and "
        "writes convex-hull trunk proposals (LabelMe, flagged as proposals) "
        "with overlay images; flags proposals whose depth is off the trunk.");
    options.AddRequired("row_path", &row_path, "row dataset folder (ROW)");
    options.AddRequired("side", &side_name, "front or back");
    options.AddRequired("input_path", &input_path,
                        "metric COLMAP model of the side");
    options.AddRequired("output_path", &output_path,
                        "folder for proposals, overlays and proposals.csv");
    options.Add("num_following", &num_following,
                "frames after each annotated frame that get proposals");
    options.Add("max_median_offset_m", &o.max_median_offset_m,
                "flag when the median depth in the polygon is this far from "
                "the projected trunk depth");
    options.Add("max_off_trunk_fraction", &o.max_off_trunk_fraction,
                "flag when this share of the polygon's depth pixels is off "
                "the trunk");
    options.Add("on_trunk_tolerance_m", &o.on_trunk_tolerance_m,
                "depth tolerance of an on-trunk pixel (plus the trunk's "
                "depth spread)");
    if (!options.Parse(argc, argv)) return 0;
    if (num_following < 1) {
      throw std::invalid_argument("--num_following must be >= 1");
    }
    o.Check();
    const Side side = ParseSide(side_name);
    RowLoadOptions load;
    load.allow_missing_depth = true;
    const RowDataset row = RowDataset::Load(row_path, load);
    const Reconstruction model = ReadModel(input_path);
    const std::vector<Frame>& frames = row.frames(side);
    const std::vector<std::optional<Rigid3d>> poses =
        FramePosesFromModel(frames, model, input_path);
    const CameraIntrinsics& camera = row.rig().color;

    // User annotations (trunk shapes that are not proposals) per frame.
    std::vector<std::map<std::string, std::vector<Eigen::Vector2d>>> trunks(
        frames.size());
    for (size_t i = 0; i < frames.size(); ++i) {
      const std::optional<LabelMeFile> a = row.ReadAnnotation(frames[i]);
      if (!a) continue;
      for (const LabelMeShape* s : a->ShapesOfKind(AnnotationKind::kTrunk)) {
        if (!s->is_proposal) trunks[i][s->tree_id] = s->points;
      }
    }
    struct Entry {
      TrunkProposal proposal;
      std::string source_stem;
    };
    std::map<size_t, std::vector<Entry>> by_frame;
    int num_sources = 0;
    for (size_t c = 0; c < frames.size(); ++c) {
      for (const auto& [tree_id, polygon] : trunks[c]) {
        if (!poses[c] || frames[c].depth_path.empty()) {
          std::cout << "skip " << frames[c].stem << " " << tree_id
                    << ": frame not registered or without depth\n";
          continue;
        }
        const std::vector<Eigen::Vector3d> points = TrunkPointsFromPolygon(
            camera, *poses[c], row.ReadDepthMetres(frames[c]), polygon, o);
        if (static_cast<int>(points.size()) < o.min_trunk_points) {
          std::cout << "skip " << frames[c].stem << " " << tree_id << ": "
                    << points.size() << " trunk points with depth\n";
          continue;
        }
        ++num_sources;
        for (size_t j = c + 1;
             j < frames.size() && j <= c + static_cast<size_t>(num_following);
             ++j) {
          if (trunks[j].count(tree_id)) break;  // the user annotated it
          if (!poses[j] || frames[j].depth_path.empty()) continue;
          TrunkProposal p;
          if (ProposeTrunkRegion(camera, *poses[j],
                                 row.ReadDepthMetres(frames[j]), points,
                                 tree_id, o, &p)) {
            by_frame[j].push_back({std::move(p), frames[c].stem});
          }
        }
      }
    }
    const fs::path out = output_path;
    const fs::path ann_dir = out / "annotations";
    const fs::path overlay_dir = out / "overlays";
    std::error_code ec;
    fs::create_directories(ann_dir, ec);
    fs::create_directories(overlay_dir, ec);
    if (!fs::is_directory(ann_dir) || !fs::is_directory(overlay_dir)) {
      throw InputError(output_path, "cannot create the output folders");
    }
    std::ostringstream csv;
    csv << "frame,tree_id,source_frame,flagged,reason,num_pixels,"
           "num_valid_pixels,projected_depth_m,median_depth_m,"
           "off_trunk_fraction\n";
    int num_proposals = 0, num_flagged = 0;
    for (const auto& [j, entries] : by_frame) {
      const Frame& frame = frames[j];
      LabelMeFile file;
      file.image_path =
          fs::relative(frame.color_path, ann_dir, ec).generic_string();
      if (ec || file.image_path.empty()) file.image_path = frame.color_path;
      file.image_width = camera.width;
      file.image_height = camera.height;
      std::vector<TrunkProposal> proposals;
      for (const Entry& e : entries) {
        file.shapes.push_back(ProposalShape(e.proposal));
        proposals.push_back(e.proposal);
        ++num_proposals;
        num_flagged += e.proposal.flagged;
        csv << frame.stem << "," << e.proposal.tree_id << "," << e.source_stem
            << "," << (e.proposal.flagged ? 1 : 0) << "," << e.proposal.reason
            << "," << e.proposal.num_pixels << ","
            << e.proposal.num_valid_pixels << ","
            << e.proposal.projected_depth_m << "," << e.proposal.median_depth_m
            << "," << e.proposal.off_trunk_fraction << "\n";
        if (e.proposal.flagged) {
          std::cout << "CHECK " << frame.stem << " " << e.proposal.tree_id
                    << ": " << e.proposal.reason << " (median depth "
                    << e.proposal.median_depth_m << " m, projected trunk "
                    << e.proposal.projected_depth_m << " m, off trunk "
                    << 100.0 * e.proposal.off_trunk_fraction << "%)\n";
        }
      }
      WriteLabelMe((ann_dir / (frame.stem + ".json")).string(), file);
      const cv::Mat overlay = DrawProposalOverlay(
          row.ReadColor(frame), row.ReadDepthMetres(frame), proposals, o);
      WriteColorImage((overlay_dir / (frame.stem + ".png")).string(), overlay);
    }
    WriteStringAtomically((out / "proposals.csv").string(), csv.str());
    std::cout << "Annotated trunks propagated: " << num_sources << "\n"
              << "Proposals: " << num_proposals << " in " << by_frame.size()
              << " frames\n"
              << "Flagged for re-annotation: " << num_flagged << "\n"
              << "Written: " << ann_dir.string() << ", " << overlay_dir.string()
              << ", " << (out / "proposals.csv").string() << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("propagate_annotations",
                           "trunk polygon proposals in the frames after each "
                           "annotated frame (LabelMe + overlays)",
                           RunPropagateAnnotations);

}  // namespace treemorph::cli
