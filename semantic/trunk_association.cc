#include "semantic/trunk_association.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <stdexcept>
#include <utility>

#include "colmap_ext/error.h"
#include "colmap_ext/statistics.h"

namespace treemorph {

namespace {

bool Finite(double v) { return std::isfinite(v); }

// One object of a side, sorted by position; `index` into the input.
struct Obj {
  double s = 0, r = 0;
  double log_q = 0, log_1mq = 0;  // seen / not seen on the other side
  bool post = false;
  int index = 0;
};

std::vector<Obj> Prepare(const std::vector<RowObject>& in, const char* side,
                         double miss_probability) {
  std::vector<Obj> out;
  out.reserve(in.size());
  for (size_t i = 0; i < in.size(); ++i) {
    const RowObject& o = in[i];
    const std::string where =
        std::string("AssociateTrunks: ") + side + "[" + std::to_string(i) + "]";
    if (!Finite(o.position_m))
      throw std::invalid_argument(where + ".position_m is not finite");
    if (!Finite(o.radius_m) || o.radius_m < 0)
      throw std::invalid_argument(where + ".radius_m must be finite and >= 0");
    if (!Finite(o.confidence) || o.confidence < 0 || o.confidence > 1)
      throw std::invalid_argument(where + ".confidence must be in [0, 1]");
    // Clamped away from 0 and 1 so that both logs stay finite.
    const double q =
        std::clamp(o.confidence * (1 - miss_probability), 1e-9, 1 - 1e-9);
    Obj x;
    x.s = o.position_m;
    x.r = o.radius_m;
    x.log_q = std::log(q);
    x.log_1mq = std::log1p(-q);
    x.post = o.is_post;
    x.index = static_cast<int>(i);
    out.push_back(x);
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Obj& a, const Obj& b) { return a.s < b.s; });
  return out;
}

// Variance of v after dropping the values outside [lo, hi] (-1 with fewer
// than `min_count` left).
double ClippedVariance(const std::vector<double>& v, double lo, double hi,
                       size_t min_count) {
  double sum = 0, sum2 = 0;
  size_t n = 0;
  for (double x : v)
    if (x >= lo && x <= hi) {
      sum += x;
      sum2 += x * x;
      ++n;
    }
  if (n < min_count || n < 2) return -1;
  const double mean = sum / n;
  return std::max(0.0, (sum2 - n * mean * mean) / (n - 1));
}

// The row's regularity, per kind (0 trunk, 1 post): the spread of the gaps
// between consecutive same-kind objects beyond the measurement noise (the
// residual a pairing one neighbour off would have) and the spread of radii.
struct Regularity {
  double jitter_var[2] = {0, 0};  // m^2
  double radius_var[2] = {0, 0};  // m^2
};

Regularity EstimateRegularity(const std::vector<Obj>& F,
                              const std::vector<Obj>& B,
                              const TrunkAssociationOptions& o) {
  Regularity reg;
  size_t post_gaps = 0;
  for (int kind = 0; kind < 2; ++kind) {
    std::vector<double> gaps, radii;
    for (const auto* side : {&F, &B}) {
      double last = std::numeric_limits<double>::quiet_NaN();
      for (const Obj& x : *side) {
        if (x.post != (kind == 1)) continue;
        if (std::isfinite(last)) gaps.push_back(x.s - last);
        last = x.s;
        radii.push_back(x.r);
      }
    }
    if (kind == 1) post_gaps = gaps.size();
    // Gaps: those within a factor 1.5 of the median (a missed object makes
    // a double gap), at least 3.
    if (gaps.size() >= 3) {
      const double m = UpperMedian(gaps);
      const double var = ClippedVariance(gaps, 0.5 * m, 1.5 * m, 3);
      if (var > 0)
        reg.jitter_var[kind] =
            std::max(0.0, var - 2 * o.position_sigma_m * o.position_sigma_m);
    }
    // Radii: within 3 robust sigmas of the median, at least 4.
    if (radii.size() >= 4) {
      const double m = UpperMedian(radii);
      const double mad = RobustSigma(radii);
      const double var =
          ClippedVariance(radii, m - 3 * mad - 1e-12, m + 3 * mad + 1e-12, 4);
      if (var > 0)
        reg.radius_var[kind] =
            std::max(0.0, var - o.radius_sigma_m * o.radius_sigma_m);
    }
  }
  // Too few posts to tell: the posts are taken as regular as the trunks
  // (post gaps are 3-4 tree gaps); their radii as uninformative.
  if (post_gaps < 3) reg.jitter_var[1] = reg.jitter_var[0];
  return reg;
}

// log((1 - eps) N(x; 0, v) / N(x; 0, v_bg) + eps): the robust likelihood
// ratio of "the same object" against "an unrelated one" (a neighbour).
struct RobustRatio {
  double v = 1, v_bg = 1, eps = 0;
  double operator()(double x) const {
    const double log_ratio =
        0.5 * std::log(v_bg / v) - 0.5 * x * x * (1 / v - 1 / v_bg);
    return std::log((1 - eps) * std::exp(log_ratio) + eps);
  }
};

struct Model {
  double gate = 0;
  double var_pair = 0;  // 2 sigma_p^2
  RobustRatio position[2], radius[2];
  double log_conflict = 0;
  double log_uncovered = 0;
  double scale_var = 0;  // prior variance of the scale error (0: none)
};

// The matching at one mapping of the back into the front's coordinates,
// s -> s + t + k (s - c): pairs (sorted front, sorted back), in order.
struct Hypothesis {
  double t = 0, k = 0, c = 0;
  double score = 0;
  std::vector<std::pair<int, int>> pairs;
  std::vector<double> gains;  // each pair's gain over both unmatched
  int trees = 0, posts = 0;
  double Map(double s) const { return s + t + k * (s - c); }
  double ShiftAt(double s) const { return t + k * (s - c); }
};

// Prefix maximum over back indices (a Fenwick tree), for the chain DP.
class PrefixMax {
 public:
  explicit PrefixMax(int n)
      : val_(n + 1, -std::numeric_limits<double>::infinity()), id_(n + 1, -1) {}
  void Update(int b, double v, int id) {  // position b (0-based)
    for (int i = b + 1; i < static_cast<int>(val_.size()); i += i & -i)
      if (v > val_[i]) {
        val_[i] = v;
        id_[i] = id;
      }
  }
  // The maximum over positions < b, (value, id); (0, -1) when none.
  std::pair<double, int> Query(int b) const {
    double best = 0;
    int id = -1;
    for (int i = b; i > 0; i -= i & -i)
      if (val_[i] > best) {
        best = val_[i];
        id = id_[i];
      }
    return {best, id};
  }

 private:
  std::vector<double> val_;
  std::vector<int> id_;
};

Hypothesis Evaluate(const std::vector<Obj>& F, const std::vector<Obj>& B,
                    double t, double k, double c, const Model& m) {
  const int nf = static_cast<int>(F.size()), nb = static_cast<int>(B.size());
  Hypothesis h;
  h.t = t;
  h.k = k;
  h.c = c;
  std::vector<double> bm(nb);  // increasing: |k| < 1
  for (int b = 0; b < nb; ++b) bm[b] = h.Map(B[b].s);
  // The overlap of the two covered stretches; unmatched objects inside it
  // are penalised.
  const double lo = std::max(F.front().s, bm.front());
  const double hi = std::min(F.back().s, bm.back());
  // An unmatched object: hidden (inside) or not covered by the other side.
  std::vector<double> uf(nf), ub(nb);
  double base = 0;
  for (int a = 0; a < nf; ++a)
    base += uf[a] =
        F[a].s >= lo && F[a].s <= hi ? F[a].log_1mq : m.log_uncovered;
  for (int b = 0; b < nb; ++b)
    base += ub[b] = bm[b] >= lo && bm[b] <= hi ? B[b].log_1mq : m.log_uncovered;

  // Candidate pairs in order of a, then b, with a positive gain.
  struct Cand {
    int a, b;
    double g;
  };
  std::vector<Cand> cands;
  int b0 = 0;
  for (int a = 0; a < nf; ++a) {
    while (b0 < nb && bm[b0] < F[a].s - m.gate) ++b0;
    for (int b = b0; b < nb && bm[b] <= F[a].s + m.gate; ++b) {
      if (F[a].post != B[b].post) continue;
      const int kind = F[a].post ? 1 : 0;
      const double g = m.position[kind](F[a].s - bm[b]) +
                       m.radius[kind](F[a].r - B[b].r) + F[a].log_q +
                       B[b].log_q - uf[a] - ub[b];
      if (g > 0) cands.push_back({a, b, g});
    }
  }

  // Maximum-weight chain (strictly increasing in a and b).
  std::vector<double> total(cands.size());
  std::vector<int> prev(cands.size(), -1);
  PrefixMax pm(nb);
  int best = -1;
  for (size_t i = 0; i < cands.size();) {
    size_t j = i;
    while (j < cands.size() && cands[j].a == cands[i].a) ++j;
    for (size_t q = i; q < j; ++q) {
      const auto [v, id] = pm.Query(cands[q].b);
      total[q] = v + cands[q].g;
      prev[q] = id;
      if (best < 0 || total[q] > total[best]) best = static_cast<int>(q);
    }
    for (size_t q = i; q < j; ++q)
      pm.Update(cands[q].b, total[q], static_cast<int>(q));
    i = j;
  }
  double matched = 0;
  std::vector<char> mf(nf, 0), mb(nb, 0);
  for (int q = best; q >= 0; q = prev[q]) {
    h.pairs.push_back({cands[q].a, cands[q].b});
    h.gains.push_back(cands[q].g);
    matched += cands[q].g;
    mf[cands[q].a] = mb[cands[q].b] = 1;
    if (F[cands[q].a].post)
      ++h.posts;
    else
      ++h.trees;
  }
  std::reverse(h.pairs.begin(), h.pairs.end());
  std::reverse(h.gains.begin(), h.gains.end());

  // Unmatched posts within the gate of a trunk of the other side.
  int conflicts = 0;
  for (int a = 0; a < nf; ++a) {
    if (!F[a].post || mf[a]) continue;
    auto it = std::lower_bound(bm.begin(), bm.end(), F[a].s - m.gate);
    for (; it != bm.end() && *it <= F[a].s + m.gate; ++it)
      if (!B[it - bm.begin()].post) {
        ++conflicts;
        break;
      }
  }
  for (int b = 0; b < nb; ++b) {
    if (!B[b].post || mb[b]) continue;
    auto it = std::lower_bound(F.begin(), F.end(), bm[b] - m.gate,
                               [](const Obj& o, double v) { return o.s < v; });
    for (; it != F.end() && it->s <= bm[b] + m.gate; ++it)
      if (!it->post) {
        ++conflicts;
        break;
      }
  }

  // The shift is fitted: one pair's position agreement is no evidence.
  double occam = 0;
  if (!h.pairs.empty()) occam = m.position[h.trees > 0 ? 0 : 1](0.0);
  h.score = base + matched + conflicts * m.log_conflict - occam -
            (m.scale_var > 0 ? k * k / (2 * m.scale_var) : 0);
  return h;
}

// Step 4: the mapping from the matched pairs (t their mean residual at c,
// the centroid of their back positions; k by least squares under its
// prior), re-matched until the pairing repeats.
Hypothesis Refine(const std::vector<Obj>& F, const std::vector<Obj>& B,
                  double t0, const Model& m) {
  Hypothesis h = Evaluate(F, B, t0, 0, 0, m);
  for (int round = 0; round < 10 && !h.pairs.empty(); ++round) {
    double c = 0, t = 0;
    for (const auto& [a, b] : h.pairs) {
      c += B[b].s;
      t += F[a].s - B[b].s;
    }
    c /= h.pairs.size();
    t /= h.pairs.size();
    double k = 0;
    if (m.scale_var > 0) {
      double sxy = 0, sxx = 0;
      for (const auto& [a, b] : h.pairs) {
        const double x = B[b].s - c;
        sxy += x * (F[a].s - B[b].s - t);
        sxx += x * x;
      }
      k = sxy / (sxx + m.var_pair / m.scale_var);
    }
    Hypothesis next = Evaluate(F, B, t, k, c, m);
    const bool same = next.pairs == h.pairs;
    h = std::move(next);
    if (same) break;
  }
  return h;
}

double Sigmoid(double x) { return 1 / (1 + std::exp(-x)); }

}  // namespace

std::vector<RowObject> RowObjectsFromDetections(
    const SideTrunkDetections& detections, bool mirror,
    double post_min_support) {
  std::vector<RowObject> objects;
  for (const DetectedStem& s : detections.stems) {
    RowObject o;
    o.position_m = mirror ? -s.along_row_m : s.along_row_m;
    o.radius_m = s.cylinder.radius;
    o.is_post = s.kind == StemKind::kPost;
    o.post_margin =
        s.post_test.determined ? s.post_test.support - post_min_support : 0.0;
    objects.push_back(o);
  }
  return objects;
}

void TrunkAssociationOptions::Check() const {
  if (!(clear_post_margin >= 0) || !std::isfinite(clear_post_margin)) {
    throw std::invalid_argument(
        "TrunkAssociationOptions.clear_post_margin must be >= 0");
  }
  const char* n = "TrunkAssociationOptions";
  RequireOption(Finite(position_sigma_m) && position_sigma_m > 0, n,
                "position_sigma_m", "must be positive");
  RequireOption(Finite(min_tree_spacing_m) && min_tree_spacing_m > 0, n,
                "min_tree_spacing_m", "must be positive");
  RequireOption(
      Finite(position_gate_m) && position_gate_m < 0.5 * min_tree_spacing_m, n,
      "position_gate_m", "must be below half of min_tree_spacing_m");
  RequireOption(position_gate_m >= 3 * std::sqrt(2.0) * position_sigma_m, n,
                "position_gate_m",
                "must be at least 3 pair sigmas (3 sqrt(2) position_sigma_m)");
  RequireOption(
      Finite(max_scale_error) && max_scale_error >= 0 && max_scale_error < 0.1,
      n, "max_scale_error", "must be in [0, 0.1)");
  RequireOption(Finite(radius_sigma_m) && radius_sigma_m > 0, n,
                "radius_sigma_m", "must be positive");
  RequireOption(outlier_fraction > 0 && outlier_fraction < 1, n,
                "outlier_fraction", "must be in (0, 1)");
  RequireOption(miss_probability > 0 && miss_probability < 1, n,
                "miss_probability", "must be in (0, 1)");
  RequireOption(uncovered_probability > 0 && uncovered_probability < 1, n,
                "uncovered_probability", "must be in (0, 1)");
  RequireOption(kind_conflict_probability > 0 && kind_conflict_probability < 1,
                n, "kind_conflict_probability", "must be in (0, 1)");
  RequireOption(min_matched_trees >= 1, n, "min_matched_trees", "must be >= 1");
  RequireOption(Finite(min_log_margin) && min_log_margin > 0, n,
                "min_log_margin", "must be positive");
}

TrunkAssociation AssociateTrunks(const std::vector<RowObject>& front,
                                 const std::vector<RowObject>& back,
                                 const TrunkAssociationOptions& options) {
  options.Check();
  const std::vector<Obj> F = Prepare(front, "front", options.miss_probability);
  const std::vector<Obj> B = Prepare(back, "back", options.miss_probability);

  TrunkAssociation out;
  auto count_trunks = [](const std::vector<Obj>& side) {
    return static_cast<int>(std::count_if(
        side.begin(), side.end(), [](const Obj& o) { return !o.post; }));
  };
  const int trunks_f = count_trunks(F), trunks_b = count_trunks(B);
  if (trunks_f == 0 || trunks_b == 0) {
    auto describe = [](const char* side, int objects, int trunks) {
      return std::string(side) + " has " + std::to_string(trunks) +
             " trunks (" + std::to_string(objects - trunks) + " posts)";
    };
    out.status_message =
        "nothing to associate: " +
        describe("front", static_cast<int>(F.size()), trunks_f) + ", " +
        describe("back", static_cast<int>(B.size()), trunks_b);
    return out;
  }

  const Regularity reg = EstimateRegularity(F, B, options);
  Model m;
  m.gate = options.position_gate_m;
  m.var_pair = 2 * options.position_sigma_m * options.position_sigma_m;
  const double var_rad = 2 * options.radius_sigma_m * options.radius_sigma_m;
  for (int kind = 0; kind < 2; ++kind) {
    m.position[kind] = {m.var_pair, m.var_pair + reg.jitter_var[kind],
                        options.outlier_fraction};
    m.radius[kind] = {var_rad, var_rad + 2 * reg.radius_var[kind],
                      options.outlier_fraction};
  }
  m.log_conflict = std::log(options.kind_conflict_probability);
  m.log_uncovered = std::log(options.uncovered_probability);
  m.scale_var = std::pow(0.5 * options.max_scale_error, 2);
  out.spacing_jitter_m = std::sqrt(reg.jitter_var[0]);
  out.radius_spread_m = std::sqrt(reg.radius_var[0]);

  // Steps 1-4 over every same-kind pair; one entry per distinct pairing.
  std::vector<Hypothesis> hyps;
  std::map<std::vector<std::pair<int, int>>, size_t> seen;
  for (size_t a = 0; a < F.size(); ++a)
    for (size_t b = 0; b < B.size(); ++b) {
      if (F[a].post != B[b].post) continue;
      Hypothesis h = Refine(F, B, F[a].s - B[b].s, m);
      if (seen.count(h.pairs)) continue;
      seen.emplace(h.pairs, hyps.size());
      hyps.push_back(std::move(h));
    }
  size_t best = 0;
  for (size_t i = 1; i < hyps.size(); ++i)
    if (hyps[i].score > hyps[best].score) best = i;
  const Hypothesis& H = hyps[best];

  // Step 5: the best alternative (a different pairing) or the null.
  std::vector<int> back_of(F.size(), -1), front_of(B.size(), -1);
  for (const auto& [a, b] : H.pairs) {
    back_of[a] = b;
    front_of[b] = a;
  }
  // The null: no shared object, every object beyond the other's stretch.
  double second = (F.size() + B.size()) * m.log_uncovered, second_t = H.t;
  for (size_t i = 0; i < hyps.size(); ++i) {
    if (i == best) continue;
    bool conflict = false, extra = false;
    for (const auto& [a, b] : hyps[i].pairs) {
      if ((back_of[a] >= 0 && back_of[a] != b) ||
          (front_of[b] >= 0 && front_of[b] != a))
        conflict = true;
      if (back_of[a] != b) extra = true;
    }
    const double shift_i = hyps[i].ShiftAt(H.c);
    const bool alternative =
        conflict || (extra && std::abs(shift_i - H.t) > m.gate);
    if (alternative && hyps[i].score > second) {
      second = hyps[i].score;
      second_t = shift_i;
    }
  }

  const double margin = H.score - second;
  out.shift_m = H.t;
  out.shift_reference_m = H.c;
  out.scale_error = H.k;
  out.best_score = H.score;
  out.second_score = second;
  out.second_shift_m = second_t;
  out.confidence = std::tanh(std::max(0.0, margin) / 2);
  out.ambiguous = margin < options.min_log_margin;
  out.num_matched_trees = H.trees;
  out.num_matched_posts = H.posts;
  const int n = static_cast<int>(H.pairs.size());
  if (n > 0) {
    double ss = 0;
    for (const auto& [a, b] : H.pairs) {
      const double r = F[a].s - H.Map(B[b].s);
      ss += r * r;
    }
    // Degrees of freedom: n - 1 (t), - 1 if k was fitted, + 2 pseudo.
    const int dof = n - 1 - (m.scale_var > 0 && n >= 2 ? 1 : 0) + 2;
    out.shift_sigma_m = std::sqrt((ss + 2 * m.var_pair) / dof / n);
  }
  char numbers[320];
  std::snprintf(numbers, sizeof(numbers),
                "shift %.3f m +- %.3f (scale error %.4f), margin %.1f nats "
                "over shift %.3f m; spacing jitter %.1f mm, radius spread "
                "%.1f mm",
                H.t, out.shift_sigma_m, H.k, margin, second_t,
                1e3 * out.spacing_jitter_m, 1e3 * out.radius_spread_m);
  if (H.trees < options.min_matched_trees) {
    out.status_message = "no shift pairs enough trees: the best pairs " +
                         std::to_string(H.trees) + " (min_matched_trees " +
                         std::to_string(options.min_matched_trees) + "), " +
                         numbers;
    return out;
  }
  out.ok = true;
  out.status_message = std::string(out.ambiguous ? "ambiguous: " : "") +
                       "paired " + std::to_string(H.trees) + " trees and " +
                       std::to_string(H.posts) + " posts, " + numbers;

  // Trees: pairs, then unmatched trunks of either side, along the row.
  std::vector<char> mf(F.size(), 0), mb(B.size(), 0);
  for (size_t q = 0; q < H.pairs.size(); ++q) {
    const auto [a, b] = H.pairs[q];
    mf[a] = mb[b] = 1;
    if (F[a].post) continue;
    AssociatedTree t;
    t.front_index = F[a].index;
    t.back_index = B[b].index;
    t.status = "both";
    t.position_m = 0.5 * (F[a].s + H.Map(B[b].s));
    t.residual_m = F[a].s - H.Map(B[b].s);
    t.confidence = out.confidence * Sigmoid(H.gains[q]);
    out.trees.push_back(t);
  }
  for (size_t a = 0; a < F.size(); ++a)
    if (!mf[a] && !F[a].post) {
      AssociatedTree t;
      t.front_index = F[a].index;
      t.status = "front_only";
      t.position_m = F[a].s;
      t.confidence = out.confidence;
      out.trees.push_back(t);
    }
  for (size_t b = 0; b < B.size(); ++b)
    if (!mb[b] && !B[b].post) {
      AssociatedTree t;
      t.back_index = B[b].index;
      t.status = "back_only";
      t.position_m = H.Map(B[b].s);
      t.confidence = out.confidence;
      out.trees.push_back(t);
    }
  std::stable_sort(out.trees.begin(), out.trees.end(),
                   [](const AssociatedTree& x, const AssociatedTree& y) {
                     return x.position_m < y.position_m;
                   });
  const int width = out.trees.size() > 99 ? 3 : 2;
  for (size_t i = 0; i < out.trees.size(); ++i) {
    char id[16];
    std::snprintf(id, sizeof(id), "T-%0*d", width, static_cast<int>(i + 1));
    out.trees[i].id = id;
  }
  return out;
}

std::vector<std::string> DropOneSidedTrunksAtPosts(
    const std::vector<RowObject>& front, const std::vector<RowObject>& back,
    const TrunkAssociationOptions& options, TrunkAssociation* a) {
  std::vector<std::string> dropped;
  if (!a->ok) return dropped;
  auto to_front = [&](double s_back) {
    return s_back + a->shift_m +
           a->scale_error * (s_back - a->shift_reference_m);
  };
  std::vector<AssociatedTree> kept;
  std::vector<char> claimed[2] = {std::vector<char>(front.size(), 0),
                                  std::vector<char>(back.size(), 0)};
  for (const AssociatedTree& t : a->trees) {
    if (t.front_index >= 0) claimed[0][t.front_index] = 1;
    if (t.back_index >= 0) claimed[1][t.back_index] = 1;
  }
  for (AssociatedTree t : a->trees) {
    bool post = false;
    if (t.status != "both") {
      const bool on_front = t.front_index >= 0;
      const RowObject& mine =
          on_front ? front.at(t.front_index) : back.at(t.back_index);
      const double s = on_front ? mine.position_m : to_front(mine.position_m);
      const std::vector<RowObject>& other = on_front ? back : front;
      int best = -1;
      double best_d = options.position_gate_m;
      for (size_t j = 0; j < other.size(); ++j) {
        if (!other[j].is_post || claimed[on_front ? 1 : 0][j]) continue;
        const double so =
            on_front ? to_front(other[j].position_m) : other[j].position_m;
        if (std::abs(so - s) < best_d) {
          best_d = std::abs(so - s);
          best = static_cast<int>(j);
        }
      }
      if (best >= 0) {
        // A drifted side smears a post's surface (a post looks like a
        // trunk) far more easily than it makes a trunk's leader a clean
        // surface: a clear post call wins outright.
        if (other[best].post_margin >= options.clear_post_margin ||
            std::abs(other[best].post_margin) >= std::abs(mine.post_margin)) {
          post = true;
        } else {
          // The trunk wins: the other side's "post" is this tree's trunk.
          (on_front ? t.back_index : t.front_index) = best;
          claimed[on_front ? 1 : 0][best] = 1;
          t.status = "both";
          t.residual_m = on_front ? s - to_front(other[best].position_m)
                                  : other[best].position_m - s;
        }
      }
    }
    if (post) {
      dropped.push_back(t.id);
    } else {
      kept.push_back(t);
    }
  }
  a->trees = kept;
  if (!dropped.empty()) {
    const int width = kept.size() > 99 ? 3 : 2;
    for (size_t i = 0; i < kept.size(); ++i) {
      char id[16];
      std::snprintf(id, sizeof(id), "T-%0*d", width, static_cast<int>(i + 1));
      kept[i].id = id;
    }
    a->trees = kept;
  }
  return dropped;
}

}  // namespace treemorph
