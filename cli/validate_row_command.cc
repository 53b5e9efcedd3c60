// treemorph validate_row: loads a row dataset
// (docs/row-format.md), decodes every depth frame and parses
// every annotation, and prints a summary, or one line "error: <file>:
// <problem>" and a non-zero exit.

#include <iostream>
#include <map>
#include <set>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph::cli {
namespace {

struct SideSummary {
  int frames = 0;
  int with_depth = 0;
  int annotated = 0;
  int trunk_shapes = 0;
  int ground_shapes = 0;
  int proposals = 0;
  std::set<std::string> trunk_trees;
  std::set<std::string> ground_trees;
};

std::string Join(const std::set<std::string>& ids) {
  if (ids.empty()) return "-";
  std::string s;
  for (const auto& id : ids) s += (s.empty() ? "" : " ") + id;
  return s;
}

SideSummary CheckSide(const RowDataset& row, Side side) {
  SideSummary s;
  for (const Frame& frame : row.frames(side)) {
    ++s.frames;
    if (!frame.depth_path.empty()) {
      row.ReadDepthMetres(frame);  // decodes: size and bit depth
      ++s.with_depth;
    }
    const auto annotation = row.ReadAnnotation(frame);
    if (!annotation) continue;
    ++s.annotated;
    for (const auto& shape : annotation->shapes) {
      if (shape.is_proposal) ++s.proposals;
      if (shape.kind == AnnotationKind::kTrunk) {
        ++s.trunk_shapes;
        s.trunk_trees.insert(shape.tree_id);
      } else if (shape.kind == AnnotationKind::kGround) {
        ++s.ground_shapes;
        s.ground_trees.insert(shape.tree_id);
      }
    }
  }
  return s;
}

int RunValidateRow(int argc, char** argv) {
  std::string row_path;
  RowLoadOptions load;
  Options options("validate_row",
                  "Checks a row dataset against the dataset contract (rig, "
                  "frame pairing, every depth frame's size and bit depth, "
                  "every annotation, ground_truth.json) and prints a summary.");
  options.AddRowOptions(&row_path, &load);
  return RunGuarded("validate_row", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    load.Check();
    const RowDataset row = RowDataset::Load(row_path, load);
    const Rig& rig = row.rig();
    std::cout << "row: " << row.root() << "\n";
    std::cout << "rig: color " << rig.color.info().name << " "
              << rig.color.width << "x" << rig.color.height << ", ir "
              << (rig.has_ir ? rig.ir.info().name : "none (colour stands in)")
              << ", depth_scale " << rig.depth_scale << " m\n";
    std::map<Side, SideSummary> summaries;
    for (const Side side : {Side::kFront, Side::kBack}) {
      const SideSummary s = CheckSide(row, side);
      summaries[side] = s;
      std::cout << SideName(side) << ": " << s.frames << " frames ("
                << s.with_depth << " with depth), " << s.annotated
                << " annotated; " << s.trunk_shapes << " trunk polygons (trees "
                << Join(s.trunk_trees) << "), " << s.ground_shapes
                << " ground shapes (trees " << Join(s.ground_trees) << ")";
      if (s.proposals) std::cout << ", " << s.proposals << " proposals";
      std::cout << "\n";
    }
    std::set<std::string> both;
    for (const auto& id : summaries[Side::kFront].trunk_trees) {
      if (summaries[Side::kBack].trunk_trees.count(id)) both.insert(id);
    }
    std::cout << "trees with trunk polygons on both sides: " << Join(both)
              << "\n";
    if (const auto& gt = row.ground_truth()) {
      std::cout << "ground truth: yes (" << gt->trees.size() << " trees";
      for (const auto& [side, cams] : gt->cameras) {
        std::cout << ", " << cams.size() << " " << side << " poses";
      }
      std::cout << ")\n";
    } else {
      std::cout << "ground truth: no\n";
    }
    std::cout << "ok" << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("validate_row",
                           "check a row dataset and print a summary",
                           RunValidateRow);

}  // namespace treemorph::cli
