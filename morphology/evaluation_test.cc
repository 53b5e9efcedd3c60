#include "morphology/evaluation.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "colmap_ext/error.h"
#include "morphology/export.h"

namespace treemorph {
namespace {

GroundTruth TwoTreeTruth() {
  GroundTruth gt;
  GroundTruthTree a;
  a.id = "T-01";
  a.trunk = GroundTruthTrunk();
  a.trunk->diameter_m = 0.060;
  a.height_m = 2.50;
  a.canopy_volume_m3 = 1.0;
  a.canopy_convex_hull_volume_m3 = 0.8;
  GroundTruthTree b = a;
  b.id = "T-02";
  b.trunk->diameter_m = 0.080;
  b.height_m = 2.00;
  GroundTruthTree hidden = a;  // outside a region-of-interest capture
  hidden.id = "T-03";
  hidden.extra_json = R"({"synth": {"captured": false}})";
  gt.trees = {a, b, hidden};
  return gt;
}

TEST(Evaluation, ErrorsAndSummaryFromTheCsvOfMeasureTrees) {
  // Written by the exporter itself, so the reader follows the contract.
  TreeMeasurement m1;
  m1.tree_id = "T-01";
  m1.trunk_diameter_m = 0.062;
  m1.trunk_diameter_front_m = 0.065;
  m1.tree_height_m = 2.46;
  m1.canopy_volume_alpha_m3 = 0.9;
  m1.canopy_volume_convex_hull_m3 = 0.84;
  m1.top_observed = true;
  TreeMeasurement m2;
  m2.tree_id = "T-02";
  m2.status = "too_few_points";
  m2.trunk_diameter_m = 0.077;
  TreeMeasurement m9;
  m9.tree_id = "T-09";
  const std::string csv = MeasurementsCsv({m1, m2, m9});
  const std::vector<MeasuredTree> measured =
      ParseMeasuredTrees(csv, "measurements.csv");
  ASSERT_EQ(measured.size(), 3u);
  EXPECT_EQ(measured[1].status, "too_few_points");
  EXPECT_FALSE(measured[1].tree_height_m.has_value());
  ASSERT_TRUE(measured[0].top_observed.has_value());

  const RowEvaluation e = EvaluateMeasurements(measured, TwoTreeTruth());
  ASSERT_EQ(e.trees.size(), 2u);  // T-03 not captured
  ASSERT_EQ(e.unknown_trees.size(), 1u);
  EXPECT_EQ(e.unknown_trees[0], "T-09");
  const auto& d = e.summary[static_cast<int>(Quantity::kDiameter)];
  EXPECT_EQ(d.num_compared, 2u);
  EXPECT_NEAR(d.mean_abs_error, 0.0025, 1e-12);
  EXPECT_NEAR(d.max_abs_error, 0.003, 1e-12);
  EXPECT_NEAR(d.mean_error, -0.0005, 1e-12);
  const auto& h = e.summary[static_cast<int>(Quantity::kHeight)];
  EXPECT_EQ(h.num_compared, 1u);
  EXPECT_EQ(h.num_missing, 1u);
  EXPECT_NEAR(h.mean_error, -0.04, 1e-12);
  const auto& va = e.summary[static_cast<int>(Quantity::kVolumeAlpha)];
  EXPECT_NEAR(va.mean_error, -10.0, 1e-9);  // percent
  const auto& vh = e.summary[static_cast<int>(Quantity::kVolumeHull)];
  EXPECT_NEAR(vh.mean_error, 5.0, 1e-9);
  const auto& df = e.summary[static_cast<int>(Quantity::kDiameterFront)];
  EXPECT_EQ(df.num_compared, 1u);
  EXPECT_NEAR(df.mean_error, 0.005, 1e-12);

  const nlohmann::json j = nlohmann::json::parse(RowEvaluationToJson(e));
  EXPECT_NEAR(j["summary"]["trunk_diameter"]["mean_abs_error"].get<double>(),
              0.0025, 1e-12);
  EXPECT_TRUE(j["trees"][1]["tree_height"]["measured"].is_null());
  EXPECT_NE(RowEvaluationTable(e).find("T-02"), std::string::npos);
}

TEST(Evaluation, MalformedCsvNamesFileAndLine) {
  EXPECT_THROW(ParseMeasuredTrees("", "m.csv"), InputError);
  EXPECT_THROW(ParseMeasuredTrees("tree,status\nT-01,ok\n", "m.csv"),
               InputError);
  try {
    ParseMeasuredTrees("tree_id,status,tree_height_m\nT-01,ok,tall\n", "m.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("m.csv"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos);
  }
  EXPECT_THROW(
      ParseMeasuredTrees("tree_id,status\nT-01,ok\nT-01,ok\n", "m.csv"),
      InputError);
  EXPECT_THROW(ParseMeasuredTrees("tree_id,status\nT-01\n", "m.csv"),
               InputError);
}

}  // namespace
}  // namespace treemorph
