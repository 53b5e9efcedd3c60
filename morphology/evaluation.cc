#include "morphology/evaluation.h"

#include <cmath>
#include <iomanip>
#include <map>
#include <sstream>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/csv_util.h"
#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"

namespace treemorph {
namespace {

using json_util::Json;

std::optional<double> OptionalNumber(const csv_util::CsvRow& row, int column,
                                     const std::string& name,
                                     const std::string& path) {
  if (column < 0 || column >= static_cast<int>(row.fields.size())) {
    return std::nullopt;
  }
  const std::string& f = row.fields[column];
  if (f.empty()) return std::nullopt;
  return csv_util::ParseNumber(f, path, row.line, name);
}

// synth.captured of a ground-truth tree (true when absent).
bool Captured(const GroundTruthTree& tree) {
  if (tree.extra_json.empty()) return true;
  const Json j = Json::parse(tree.extra_json, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return true;
  const auto synth = j.find("synth");
  if (synth == j.end() || !synth->is_object()) return true;
  const auto c = synth->find("captured");
  if (c == synth->end() || !c->is_boolean()) return true;
  return c->get<bool>();
}

std::optional<double> TrueValue(const GroundTruthTree& t, Quantity q) {
  switch (q) {
    case Quantity::kDiameter:
    case Quantity::kDiameterFront:
    case Quantity::kDiameterBack:
      if (t.trunk) return t.trunk->diameter_m;
      return std::nullopt;
    case Quantity::kHeight:
      return t.height_m;
    case Quantity::kVolumeAlpha:
    case Quantity::kVolumeCylinder:
      return t.canopy_volume_m3;
    case Quantity::kVolumeHull:
      return t.canopy_convex_hull_volume_m3;
  }
  return std::nullopt;
}

std::optional<double> MeasuredValue(const MeasuredTree& m, Quantity q) {
  switch (q) {
    case Quantity::kDiameter: return m.trunk_diameter_m;
    case Quantity::kDiameterFront: return m.trunk_diameter_front_m;
    case Quantity::kDiameterBack: return m.trunk_diameter_back_m;
    case Quantity::kHeight: return m.tree_height_m;
    case Quantity::kVolumeAlpha: return m.canopy_volume_alpha_m3;
    case Quantity::kVolumeHull: return m.canopy_volume_convex_hull_m3;
    case Quantity::kVolumeCylinder: return m.canopy_volume_cylinder_m3;
  }
  return std::nullopt;
}

Json OptionalJson(const std::optional<double>& v) {
  return v ? Json(*v) : Json(nullptr);
}

}  // namespace

const char* QuantityName(Quantity q) {
  switch (q) {
    case Quantity::kDiameter: return "trunk_diameter";
    case Quantity::kDiameterFront: return "trunk_diameter_front_only";
    case Quantity::kDiameterBack: return "trunk_diameter_back_only";
    case Quantity::kHeight: return "tree_height";
    case Quantity::kVolumeAlpha: return "canopy_volume_alpha";
    case Quantity::kVolumeHull: return "canopy_volume_convex_hull";
    case Quantity::kVolumeCylinder: return "canopy_volume_cylinder";
  }
  return "?";
}

bool QuantityIsRelative(Quantity q) {
  return q == Quantity::kVolumeAlpha || q == Quantity::kVolumeHull ||
         q == Quantity::kVolumeCylinder;
}

std::vector<MeasuredTree> ParseMeasuredTrees(const std::string& csv_text,
                                             const std::string& path) {
  const std::vector<csv_util::CsvRow> rows = csv_util::ParseCsv(csv_text, path);
  RequireInput(!rows.empty(), path, "empty file (no header)");
  const csv_util::CsvRow& header = rows[0];
  const int id_col = csv_util::ColumnIndex(header, "tree_id");
  const int status_col = csv_util::ColumnIndex(header, "status");
  RequireInput(id_col >= 0, path, "header has no tree_id column");
  RequireInput(status_col >= 0, path, "header has no status column");
  const auto col = [&](const char* name) {
    return csv_util::ColumnIndex(header, name);
  };
  const int c_d = col("trunk_diameter_m"), c_df = col("trunk_diameter_front_m"),
            c_db = col("trunk_diameter_back_m"), c_h = col("tree_height_m"),
            c_va = col("canopy_volume_alpha_m3"),
            c_vh = col("canopy_volume_convex_hull_m3"),
            c_vc = col("canopy_volume_cylinder_m3"),
            c_top = col("top_observed");
  std::vector<MeasuredTree> out;
  std::map<std::string, int> seen;
  for (size_t i = 1; i < rows.size(); ++i) {
    const csv_util::CsvRow& r = rows[i];
    const std::string where = "line " + std::to_string(r.line) + ": ";
    RequireInput(r.fields.size() == header.fields.size(), path,
                 where + "has " + std::to_string(r.fields.size()) +
                     " fields, the header " +
                     std::to_string(header.fields.size()));
    MeasuredTree m;
    m.tree_id = r.fields[id_col];
    RequireInput(!m.tree_id.empty(), path, where + "empty tree_id");
    RequireInput(seen.emplace(m.tree_id, r.line).second, path,
                 where + "tree_id '" + m.tree_id + "' repeated");
    m.status = r.fields[status_col];
    m.trunk_diameter_m = OptionalNumber(r, c_d, "trunk_diameter_m", path);
    m.trunk_diameter_front_m =
        OptionalNumber(r, c_df, "trunk_diameter_front_m", path);
    m.trunk_diameter_back_m =
        OptionalNumber(r, c_db, "trunk_diameter_back_m", path);
    m.tree_height_m = OptionalNumber(r, c_h, "tree_height_m", path);
    m.canopy_volume_alpha_m3 =
        OptionalNumber(r, c_va, "canopy_volume_alpha_m3", path);
    m.canopy_volume_convex_hull_m3 =
        OptionalNumber(r, c_vh, "canopy_volume_convex_hull_m3", path);
    m.canopy_volume_cylinder_m3 =
        OptionalNumber(r, c_vc, "canopy_volume_cylinder_m3", path);
    if (c_top >= 0 && !r.fields[c_top].empty()) {
      const std::string& f = r.fields[c_top];
      RequireInput(f == "0" || f == "1", path,
                   where + "top_observed must be 0, 1 or empty, got '" + f +
                       "'");
      m.top_observed = (f == "1");
    }
    out.push_back(m);
  }
  return out;
}

std::vector<MeasuredTree> ReadMeasuredTrees(const std::string& path) {
  return ParseMeasuredTrees(ReadFileToString(path), path);
}

RowEvaluation EvaluateMeasurements(const std::vector<MeasuredTree>& measured,
                                   const GroundTruth& truth) {
  RowEvaluation e;
  std::map<std::string, const MeasuredTree*> by_id;
  for (const MeasuredTree& m : measured) by_id[m.tree_id] = &m;
  for (const MeasuredTree& m : measured) {
    if (truth.FindTree(m.tree_id) == nullptr) {
      e.unknown_trees.push_back(m.tree_id);
    }
  }
  e.summary.resize(kNumQuantities);
  std::vector<double> sum_sq(kNumQuantities, 0.0);
  for (int k = 0; k < kNumQuantities; ++k) {
    e.summary[k].quantity = static_cast<Quantity>(k);
  }
  for (const GroundTruthTree& t : truth.trees) {
    if (!Captured(t)) continue;
    TreeEvaluation te;
    te.tree_id = t.id;
    const auto it = by_id.find(t.id);
    const MeasuredTree* m = it == by_id.end() ? nullptr : it->second;
    te.status = m ? m->status : "not_measured";
    for (int k = 0; k < kNumQuantities; ++k) {
      const Quantity q = static_cast<Quantity>(k);
      QuantityError& qe = te.q[k];
      qe.truth = TrueValue(t, q);
      if (m) qe.measured = MeasuredValue(*m, q);
      if (!qe.truth) continue;
      QuantitySummary& s = e.summary[k];
      if (!qe.measured) {
        ++s.num_missing;
        continue;
      }
      const double d = *qe.measured - *qe.truth;
      qe.error = QuantityIsRelative(q) ? 100.0 * d / *qe.truth : d;
      ++s.num_compared;
      s.mean_abs_error += std::abs(*qe.error);
      s.mean_error += *qe.error;
      s.max_abs_error = std::max(s.max_abs_error, std::abs(*qe.error));
      sum_sq[k] += *qe.error * *qe.error;
    }
    e.trees.push_back(te);
  }
  for (int k = 0; k < kNumQuantities; ++k) {
    QuantitySummary& s = e.summary[k];
    if (s.num_compared == 0) continue;
    const double n = static_cast<double>(s.num_compared);
    s.mean_abs_error /= n;
    s.mean_error /= n;
    s.rms_error = std::sqrt(sum_sq[k] / n);
  }
  return e;
}

std::string RowEvaluationToJson(const RowEvaluation& e) {
  Json j = Json::object();
  j["units"] = {{"trunk_diameter", "m"}, {"tree_height", "m"},
                {"canopy_volume", "percent of the true value"}};
  Json trees = Json::array();
  for (const TreeEvaluation& t : e.trees) {
    Json jt = Json::object();
    jt["tree_id"] = t.tree_id;
    jt["status"] = t.status;
    for (int k = 0; k < kNumQuantities; ++k) {
      const QuantityError& q = t.q[k];
      jt[QuantityName(static_cast<Quantity>(k))] = {
          {"measured", OptionalJson(q.measured)},
          {"truth", OptionalJson(q.truth)},
          {"error", OptionalJson(q.error)}};
    }
    trees.push_back(jt);
  }
  j["trees"] = trees;
  Json summary = Json::object();
  for (const QuantitySummary& s : e.summary) {
    summary[QuantityName(s.quantity)] = {
        {"num_compared", s.num_compared},
        {"num_missing", s.num_missing},
        {"mean_abs_error", s.num_compared ? Json(s.mean_abs_error) : Json()},
        {"max_abs_error", s.num_compared ? Json(s.max_abs_error) : Json()},
        {"mean_error", s.num_compared ? Json(s.mean_error) : Json()},
        {"rms_error", s.num_compared ? Json(s.rms_error) : Json()}};
  }
  j["summary"] = summary;
  j["unknown_trees"] = e.unknown_trees;
  return j.dump(2) + "\n";
}

namespace {

std::string Cell(const std::optional<double>& v, double scale, int precision,
                 int width) {
  std::ostringstream s;
  s << std::setw(width);
  if (v) {
    s << std::fixed << std::setprecision(precision) << *v * scale;
  } else {
    s << "-";
  }
  return s.str();
}

}  // namespace

std::string RowEvaluationTable(const RowEvaluation& e) {
  std::ostringstream s;
  s << "tree     diam mm (true  err)   front err  back err   height m (true   "
       "err cm)   alpha m3 (true   err %)   hull m3 (true   err %)  status\n";
  for (const TreeEvaluation& t : e.trees) {
    const auto& d = t.q[static_cast<int>(Quantity::kDiameter)];
    const auto& df = t.q[static_cast<int>(Quantity::kDiameterFront)];
    const auto& db = t.q[static_cast<int>(Quantity::kDiameterBack)];
    const auto& h = t.q[static_cast<int>(Quantity::kHeight)];
    const auto& va = t.q[static_cast<int>(Quantity::kVolumeAlpha)];
    const auto& vh = t.q[static_cast<int>(Quantity::kVolumeHull)];
    s << std::left << std::setw(7) << t.tree_id << std::right
      << Cell(d.measured, 1000, 1, 7) << " (" << Cell(d.truth, 1000, 1, 5)
      << Cell(d.error, 1000, 1, 6) << ")" << Cell(df.error, 1000, 1, 10)
      << Cell(db.error, 1000, 1, 10) << Cell(h.measured, 1, 3, 11) << " ("
      << Cell(h.truth, 1, 3, 6) << Cell(h.error, 100, 1, 8) << ")"
      << Cell(va.measured, 1, 3, 11) << " (" << Cell(va.truth, 1, 3, 6)
      << Cell(va.error, 1, 1, 7) << ")" << Cell(vh.measured, 1, 3, 10)
      << " (" << Cell(vh.truth, 1, 3, 6) << Cell(vh.error, 1, 1, 7) << ")  "
      << t.status << "\n";
  }
  s << "\nsummary (n = trees compared, missing = true value known but not "
       "measured)\n";
  for (const QuantitySummary& q : e.summary) {
    const bool rel = QuantityIsRelative(q.quantity);
    const bool diam = q.quantity == Quantity::kDiameter ||
                      q.quantity == Quantity::kDiameterFront ||
                      q.quantity == Quantity::kDiameterBack;
    const double scale = rel ? 1.0 : (diam ? 1000.0 : 100.0);
    const char* unit = rel ? "%" : (diam ? "mm" : "cm");
    s << "  " << std::left << std::setw(28) << QuantityName(q.quantity)
      << std::right << "n=" << std::setw(3) << q.num_compared
      << " missing=" << std::setw(2) << q.num_missing;
    if (q.num_compared > 0) {
      s << std::fixed << std::setprecision(2)
        << "  mean |err| " << q.mean_abs_error * scale << " " << unit
        << "  max |err| " << q.max_abs_error * scale << " " << unit
        << "  mean err " << q.mean_error * scale << " " << unit;
    }
    s << "\n";
  }
  if (!e.unknown_trees.empty()) {
    s << "measured trees absent from the ground truth:";
    for (const std::string& id : e.unknown_trees) s << " " << id;
    s << "\n";
  }
  return s.str();
}

}  // namespace treemorph
