#include "semantic/annotation_check.h"

#include <gtest/gtest.h>

namespace treemorph {
namespace {

// Two sides of a 6-tree row with posts, the back's along-row axis reversed
// (its cameras face the other way) and shifted; each side's world frame is
// its own. The hand annotations are put on the detected trunks; then ids
// are swapped, dropped or added to check each finding.
struct Row {
  AnnotationCheckInput in;
  std::vector<double> s = {0.0, 0.93, 2.05, 2.31 /*post*/, 2.98, 4.1, 4.95,
                           5.2 /*post*/, 6.02};
  std::vector<double> r = {0.03, 0.025, 0.04, 0.05, 0.022, 0.035, 0.03,
                           0.05, 0.028};
};

Row MakeRow() {
  Row row;
  for (int k = 0; k < 2; ++k) {
    SideTrunkDetections& d = row.in.detections[k];
    d.side = k == 0 ? "front" : "back";
    int tree = 0;
    for (size_t i = 0; i < row.s.size(); ++i) {
      DetectedStem st;
      const bool post = i == 3 || i == 7;
      st.kind = post ? StemKind::kPost : StemKind::kTrunk;
      // Front: s along +x; back: its own axis reversed and offset by 7 m.
      st.along_row_m = k == 0 ? row.s[i] : 7.0 - row.s[i];
      st.base = Eigen::Vector3d(st.along_row_m, 1.3, 0);
      st.cylinder.point = st.base;
      st.cylinder.radius = row.r[i] + (k == 0 ? 0.001 : -0.001);
      d.stems.push_back(st);
      if (!post) {
        char id[8];
        std::snprintf(id, sizeof(id), "T-%02d", ++tree);
        row.in.annotated[k][id] = st.base + Eigen::Vector3d(0.01, 0, 0.3);
      }
    }
  }
  return row;
}

int Count(const std::vector<AnnotationFinding>& f, const std::string& kind) {
  int n = 0;
  for (const auto& x : f) n += x.kind == kind;
  return n;
}

TEST(AnnotationCheck, ConsistentAnnotationsHaveNoFinding) {
  const Row row = MakeRow();
  const auto f = CheckAnnotations(row.in);
  EXPECT_TRUE(f.empty()) << f.front().message;
}

TEST(AnnotationCheck, SwappedIdsOneSidedTreesAndMissedTrunksAreReported) {
  Row row = MakeRow();
  auto& back = row.in.annotated[1];
  std::swap(back["T-02"], back["T-03"]);  // two ids swapped on the back
  back.erase("T-05");                      // a tree annotated on the front only
  row.in.annotated[0].erase("T-06");       // and one on the back only
  row.in.annotated[0]["T-09"] = Eigen::Vector3d(9.5, 1.3, 0.3);  // nothing there
  const auto f = CheckAnnotations(row.in);
  EXPECT_EQ(Count(f, "id_on_different_trunks"), 2);
  EXPECT_EQ(Count(f, "one_side_only"), 2);
  EXPECT_EQ(Count(f, "no_trunk_detected"), 1);
  // T-05's back trunk and T-06's front trunk are annotated by nobody.
  EXPECT_EQ(Count(f, "unannotated_trunk"), 2);
  for (const auto& x : f) {
    if (x.kind == "one_side_only") {
      EXPECT_TRUE(x.tree_id == "T-05" || x.tree_id == "T-06") << x.message;
    }
  }
}

TEST(AnnotationCheck, AnAnnotatedPostAndNoAssociationAreReported) {
  Row row = MakeRow();
  row.in.annotated[0]["T-10"] =
      row.in.detections[0].stems[3].base + Eigen::Vector3d(0, 0, 0.3);
  auto f = CheckAnnotations(row.in);
  EXPECT_EQ(Count(f, "post_annotated"), 1);
  row.in.detections[1].stems.clear();
  row.in.annotated[1].clear();
  f = CheckAnnotations(row.in);
  EXPECT_EQ(Count(f, "no_association"), 1);
  EXPECT_THROW(CheckAnnotations(row.in, 0.0), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
