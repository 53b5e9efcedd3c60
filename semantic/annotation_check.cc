#include "semantic/annotation_check.h"

#include <cstdio>
#include <set>
#include <stdexcept>

namespace treemorph {

std::vector<AnnotationFinding> CheckAnnotations(
    const AnnotationCheckInput& in, double match_m,
    const TrunkAssociationOptions& ao) {
  if (!(match_m > 0)) {
    throw std::invalid_argument("CheckAnnotations: match_m must be > 0");
  }
  std::vector<AnnotationFinding> out;
  const char* names[2] = {"front", "back"};
  std::map<std::string, int> stem_of[2];
  for (int k = 0; k < 2; ++k) {
    const SideTrunkDetections& det = in.detections[k];
    const Eigen::Vector3d up = det.up.normalized();
    std::set<int> used;
    for (const auto& [id, point] : in.annotated[k]) {
      int best = -1;
      double best_d = match_m;
      for (size_t i = 0; i < det.stems.size(); ++i) {
        Eigen::Vector3d q = det.stems[i].base - point;
        q -= q.dot(up) * up;
        if (q.norm() < best_d) {
          best_d = q.norm();
          best = static_cast<int>(i);
        }
      }
      stem_of[k][id] = best;
      if (best < 0) {
        out.push_back({"no_trunk_detected", names[k], id,
                       std::string(names[k]) + " " + id +
                           ": annotated where no trunk was detected"});
        continue;
      }
      used.insert(best);
      if (det.stems[best].kind == StemKind::kPost) {
        out.push_back({"post_annotated", names[k], id,
                       std::string(names[k]) + " " + id +
                           ": the annotated trunk is a post"});
      }
    }
    for (size_t i = 0; i < det.stems.size(); ++i) {
      const DetectedStem& s = det.stems[i];
      if (s.kind != StemKind::kTrunk || used.count(static_cast<int>(i))) {
        continue;
      }
      char buf[200];
      std::snprintf(buf, sizeof(buf),
                    "%s: a trunk %.2f m along the row (diameter %.0f mm) "
                    "that no tree id annotates",
                    names[k], s.along_row_m, 2000 * s.cylinder.radius);
      out.push_back({"unannotated_trunk", names[k], "", buf});
    }
  }
  const std::vector<RowObject> objs[2] = {
      RowObjectsFromDetections(in.detections[0], false),
      RowObjectsFromDetections(in.detections[1], true)};
  const TrunkAssociation a = AssociateTrunks(objs[0], objs[1], ao);
  if (!a.ok || a.ambiguous) {
    out.push_back({"no_association", "", "",
                   "the detections could not be matched along the row (" +
                       a.status_message + "): tree ids not cross-checked"});
    return out;
  }
  std::map<int, int> back_of_front, front_of_back;
  for (const AssociatedTree& t : a.trees) {
    if (t.front_index >= 0 && t.back_index >= 0) {
      back_of_front[t.front_index] = t.back_index;
      front_of_back[t.back_index] = t.front_index;
    }
  }
  std::set<std::string> ids;
  for (int k = 0; k < 2; ++k) {
    for (const auto& [id, s] : stem_of[k]) ids.insert(id);
  }
  for (const std::string& id : ids) {
    const auto f = stem_of[0].find(id), b = stem_of[1].find(id);
    const bool on_f = f != stem_of[0].end(), on_b = b != stem_of[1].end();
    if (on_f && on_b) {
      if (f->second < 0 || b->second < 0) continue;
      const auto it = back_of_front.find(f->second);
      const auto jt = front_of_back.find(b->second);
      if ((it != back_of_front.end() && it->second != b->second) ||
          (jt != front_of_back.end() && jt->second != f->second)) {
        out.push_back({"id_on_different_trunks", "", id,
                       id + ": the front and back annotations are different "
                            "trunks (the detections pair them with other "
                            "trunks)"});
      }
    } else if (on_f && f->second >= 0 && back_of_front.count(f->second)) {
      out.push_back({"one_side_only", "front", id,
                     id + ": annotated on the front only; the back sees its "
                          "trunk too"});
    } else if (on_b && b->second >= 0 && front_of_back.count(b->second)) {
      out.push_back({"one_side_only", "back", id,
                     id + ": annotated on the back only; the front sees its "
                          "trunk too"});
    }
  }
  return out;
}

}  // namespace treemorph
