// treemorph associate_trunks --row_path ROW --workspace WS
//
// The automatic annotation path's second half (issue: rows without
// annotations): the two sides' detections (WS/SIDE/trunk_detections.json,
// from detect_trunks) are matched along the row (semantic/trunk_association.h:
// a 1-D assignment of the trunk positions, their spacing, radii and the
// posts), the trees numbered T-01, ... along the row, and every tree's trunk
// drawn as LabelMe files (semantic/trunk_proposals.h) into
// WS/SIDE/annotations_auto/, which the annotations, semantics and
// build_trees stages then read as they read hand annotations. Writes
// WS/trunk_association.json (shift, confidence, each tree's status and
// frames). An ambiguous association (a periodic row whose shift the
// spacing, radii and posts do not fix) stops with an error unless
// --accept_ambiguous is given: trees matched wrongly would be measured from
// two different trunks.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/row_model.h"
#include "semantic/trunk_association.h"
#include "semantic/trunk_detection.h"
#include "semantic/trunk_proposals.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;
using Json = json_util::Json;

int RunAssociateTrunks(int argc, char** argv) {
  return RunGuarded("associate_trunks", [&] {
    std::string row_path, workspace, depth_subdir = "depth_refined";
    bool accept_ambiguous = false;
    TrunkAssociationOptions ao;
    TrunkProposalOptions po;
    Options options(
        "associate_trunks",
        "Matches the two sides' detected trunks along the row, numbers the "
        "trees and writes their LabelMe trunk polygons and ground rectangles "
        "into WS/SIDE/annotations_auto/; WS/trunk_association.json.");
    options.AddRequired("row_path", &row_path, "row dataset folder (ROW)");
    options.AddRequired("workspace", &workspace, "row workspace (WS)");
    options.Add("depth_subdir", &depth_subdir,
                "refined depth folder under WS/SIDE/ (raw depth when absent)");
    options.Add("measurement_height_m", &po.measurement_height_m,
                "height of the drawn trunk band above the local ground");
    options.Add("position_gate_m", &ao.position_gate_m,
                "two sides' trunks pair only within this distance");
    options.Add("accept_ambiguous", &accept_ambiguous,
                "write the best association even when another shift along "
                "the row scores almost as well");
    if (!options.Parse(argc, argv)) return 0;
    ao.Check();
    po.Check();
    const fs::path ws = workspace;
    SideTrunkDetections det[2];
    for (int k = 0; k < 2; ++k) {
      const Side side = k == 0 ? Side::kFront : Side::kBack;
      const fs::path p = ws / SideName(side) / "trunk_detections.json";
      RequireInput(fs::exists(p), p.string(),
                   "not found (run detect_trunks --side " +
                       std::string(SideName(side)) + " first)");
      det[k] = ReadTrunkDetections(p.string());
    }
    const std::vector<RowObject> objs[2] = {
        RowObjectsFromDetections(det[0], false),
        RowObjectsFromDetections(det[1], true)};
    TrunkAssociation a = AssociateTrunks(objs[0], objs[1], ao);
    const std::vector<std::string> dropped =
        DropOneSidedTrunksAtPosts(objs[0], objs[1], ao, &a);
    std::cout << "associate_trunks: " << a.status_message << std::endl;
    if (!a.ok) {
      throw InputError((ws / "front" / "trunk_detections.json").string(),
                       "no association of the two sides' trunks: " +
                           a.status_message);
    }
    if (a.ambiguous && !accept_ambiguous) {
      char buf[256];
      std::snprintf(buf, sizeof(buf),
                    "the association is ambiguous: shift %.3f m scores "
                    "%.1f nats, shift %.3f m %.1f; check the sides' "
                    "detections or pass --accept_ambiguous 1",
                    a.shift_m, a.best_score, a.second_shift_m,
                    a.second_score);
      throw InputError((ws / "trunk_detections.json").string(), buf);
    }

    RowLoadOptions load;
    load.allow_missing_depth = true;
    const RowDataset row = RowDataset::Load(row_path, load);
    const Rig& rig = row.rig();
    Json out;
    out["shift_m"] = a.shift_m;
    out["shift_sigma_m"] = a.shift_sigma_m;
    out["confidence"] = a.confidence;
    out["ambiguous"] = a.ambiguous;
    out["best_score"] = a.best_score;
    out["second_score"] = a.second_score;
    out["second_shift_m"] = a.second_shift_m;
    out["matched_trees"] = a.num_matched_trees;
    out["matched_posts"] = a.num_matched_posts;
    out["message"] = a.status_message;
    out["dropped_as_posts"] = static_cast<int>(dropped.size());
    if (!dropped.empty()) {
      std::cout << "  " << dropped.size()
                << " trunk(s) seen on one side only where the other side "
                   "found a post: taken as posts, not trees\n";
    }
    out["trees"] = Json::array();
    double first = 0;
    for (size_t i = 0; i < a.trees.size(); ++i) {
      if (i == 0) first = a.trees[i].position_m;
    }
    std::map<std::string, Json> tree_json;
    for (const AssociatedTree& t : a.trees) {
      Json j = {{"id", t.id},
                {"status", t.status},
                {"along_row_m", t.position_m - first},
                {"residual_m", t.residual_m},
                {"confidence", t.confidence}};
      if (t.front_index >= 0) j["front_stem"] = t.front_index;
      if (t.back_index >= 0) j["back_stem"] = t.back_index;
      tree_json[t.id] = j;
    }
    for (int k = 0; k < 2; ++k) {
      const Side side = k == 0 ? Side::kFront : Side::kBack;
      const fs::path side_ws = ws / SideName(side);
      const fs::path model_path = side_ws / "metric";
      RequireInput(fs::is_directory(model_path), model_path.string(),
                   "metric model not found");
      const Reconstruction model = ReadModel(model_path.string());
      const std::vector<Frame>& frames = row.frames(side);
      const auto poses =
          FramePosesFromModel(frames, model, model_path.string());
      std::vector<ProposalFrame> pf;
      for (size_t i = 0; i < frames.size(); ++i) {
        pf.push_back({frames[i].stem, poses[i]});
      }
      std::vector<DetectedTrunk> trunks;
      for (const AssociatedTree& t : a.trees) {
        const int idx = k == 0 ? t.front_index : t.back_index;
        if (idx < 0) continue;
        const DetectedStem& s = det[k].stems.at(idx);
        DetectedTrunk d;
        d.tree_id = t.id;
        d.base = s.base;
        d.axis = s.cylinder.axis;
        d.radius_m = s.cylinder.radius;
        d.ground_normal = s.ground_normal;
        trunks.push_back(d);
      }
      const fs::path depth_dir = side_ws / depth_subdir;
      const bool refined = !depth_subdir.empty() && fs::is_directory(depth_dir);
      auto load_depth = [&](size_t i) -> cv::Mat {
        if (refined) {
          const fs::path p = depth_dir / (frames[i].stem + ".png");
          if (!fs::exists(p)) return cv::Mat();
          return ReadDepthPng(p.string(), rig.depth_scale,
                              cv::Size(rig.color.width, rig.color.height));
        }
        if (frames[i].depth_path.empty()) return cv::Mat();
        return row.ReadDepthMetres(frames[i]);
      };
      TrunkProposalResult r =
          ProposeTrunkAnnotations(rig.color, pf, load_depth, trunks, po);
      // imagePath relative to the annotation folder, so that LabelMe opens
      // the row's own colour frame.
      const fs::path ann_dir = side_ws / "annotations_auto";
      for (auto& [i, file] : r.files) {
        std::error_code ec;
        const fs::path rel = fs::relative(
            frames[i].color_path, fs::absolute(ann_dir).lexically_normal(), ec);
        if (!ec && !rel.empty()) file.image_path = rel.generic_string();
      }
      const ProposalWriteReport w =
          WriteProposalFiles(ann_dir.string(), pf, r);
      for (const auto& tr : r.trees) {
        Json sj = {{"status", tr.status},
                   {"trunk_frames", tr.trunk_stems},
                   {"ground_frames", tr.ground_stems}};
        tree_json[tr.tree_id][SideName(side)] = sj;
        if (tr.status != "ok") {
          std::cout << "  " << SideName(side) << " " << tr.tree_id << ": "
                    << tr.status << " (" << tr.trunk_stems.size()
                    << " trunk frames)\n";
        }
      }
      std::cout << "  " << SideName(side) << ": " << trunks.size()
                << " trunks drawn in " << w.written.size() << " files ("
                << w.removed.size() << " stale removed, "
                << w.kept_user.size() << " edited by the user kept) in "
                << (side_ws / "annotations_auto").string() << "\n";
    }
    for (const AssociatedTree& t : a.trees) {
      out["trees"].push_back(tree_json[t.id]);
      std::printf("  %-6s %-10s along %6.2f m  confidence %.2f\n",
                  t.id.c_str(), t.status.c_str(), t.position_m - first,
                  t.confidence);
    }
    const fs::path out_path = ws / "trunk_association.json";
    WriteStringAtomically(out_path.string(), out.dump(1) + "\n");
    std::cout << "wrote " << out_path.string() << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("associate_trunks",
                           "matches the sides' detected trunks along the row "
                           "and draws them as LabelMe annotations",
                           RunAssociateTrunks);

}  // namespace treemorph::cli
