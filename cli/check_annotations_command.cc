// treemorph check_annotations --workspace WS
//
// Hand annotations cross-checked by the automatic detections (annotations
// mode "both"; the checks are semantic/annotation_check.h): each side's
// annotated trunks (WS/SIDE/semantics.json, from
// extract_semantics) are put on the trunks detect_trunks found
// (WS/SIDE/trunk_detections.json), and the two sides' detections are
// matched along the row (semantic/trunk_association.h). Reported, never
// silently accepted:
//   - a tree id whose two sides' trunks are different trunks (the
//     detections pair them with other trunks);
//   - a tree annotated on one side only, where the other side sees its
//     trunk;
//   - a detected trunk that no tree id annotates;
//   - an annotated trunk where no trunk was detected.
// Writes WS/annotation_check.json; exits 0 (the run goes on, the findings
// are in the log and the file), 1 on unreadable inputs.

#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/annotation_check.h"
#include "semantic/semantic_objects.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;
using Json = json_util::Json;

int RunCheckAnnotations(int argc, char** argv) {
  return RunGuarded("check_annotations", [&] {
    std::string workspace;
    double match_m = 0.15;
    Options options("check_annotations",
                    "Cross-checks the hand annotations against the automatic "
                    "trunk detections: wrong or one-sided tree ids, trunks "
                    "nobody annotated; writes WS/annotation_check.json.");
    options.AddRequired("workspace", &workspace, "row workspace (WS)");
    options.Add("match_m", &match_m,
                "an annotated trunk is a detected one within this distance "
                "(across the side's up)");
    if (!options.Parse(argc, argv)) return 0;
    if (!(match_m > 0)) throw std::invalid_argument("--match_m must be > 0");
    const fs::path ws = workspace;
    AnnotationCheckInput in;
    for (int k = 0; k < 2; ++k) {
      const std::string side = k == 0 ? "front" : "back";
      in.detections[k] = ReadTrunkDetections(
          (ws / side / "trunk_detections.json").string());
      const SideSemantics sem =
          ReadSideSemantics((ws / side / "semantics.json").string(), side);
      for (const TrunkObject& t : sem.trunks) {
        if (t.status == "ok") in.annotated[k][t.tree_id] = t.cylinder.point;
      }
    }
    const std::vector<AnnotationFinding> found = CheckAnnotations(in, match_m);
    Json findings = Json::array();
    for (const AnnotationFinding& f : found) {
      findings.push_back({{"kind", f.kind},
                          {"side", f.side},
                          {"tree_id", f.tree_id},
                          {"message", f.message}});
      std::cout << "check_annotations: " << f.kind << ": " << f.message
                << "\n";
    }
    Json out = {{"findings", findings}, {"num_findings", findings.size()}};
    const fs::path path = ws / "annotation_check.json";
    WriteStringAtomically(path.string(), out.dump(1) + "\n");
    std::cout << "check_annotations: " << findings.size()
              << " finding(s); wrote " << path.string() << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("check_annotations",
                           "hand annotations cross-checked against the "
                           "automatic trunk detections",
                           RunCheckAnnotations);

}  // namespace treemorph::cli
