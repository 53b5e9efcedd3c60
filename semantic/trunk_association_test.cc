#include "semantic/trunk_association.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace treemorph {
namespace {

// A synthetic row: trees at spacings uniform in [spacing_min, spacing_max],
// radii uniform in [radius_min, radius_max], a post in the gap after every
// post_every-th tree (3 or 4, drawn per row) at 0.3-0.7 of the gap. The
// front sees the trees but the last front_skip_last, the back all but the
// first back_skip_first, each side the posts between its first and last
// tree; one tree inside the overlap is hidden on one side (occlude); a
// false low-confidence trunk may be added on the front (spurious). Each
// side adds Gaussian position noise (sigma_side), a drift slope uniform in
// +-drift about the row's middle and Gaussian radius noise; the back is
// shifted: s_back = s - shift (+ scale (s - middle)). Inputs are shuffled.
struct RowSpec {
  int trees = 20;
  double spacing_min = 0.8, spacing_max = 1.2;
  double radius_min = 0.020, radius_max = 0.045;
  bool posts = true;
  double sigma_side = 0.02;
  double drift = 0.001;  // per side: up to 2 cm per 10 m between the sides
  double radius_sigma = 0.004;
  double scale = 0;
  int back_skip_first = 2, front_skip_last = 1;
  bool occlude = true;
  // A false trunk on the front (confidence 0.3) inside the overlap, at
  // least 0.3 m from every object.
  bool spurious = false;
  double shift = 3.7;
};

struct TrueObject {
  double s = 0, r = 0;
  bool post = false;
  int tree = -1;  // tree number along the row, -1 a post, -2 spurious
};

struct Row {
  std::vector<TrueObject> truth;
  std::vector<RowObject> front, back;
  std::vector<int> front_truth, back_truth;  // input index -> truth index
  // The shift the matched pairs imply on average without noise (the drift
  // and scale terms at their positions) and the number of such pairs.
  double expected_shift = 0;
  int both_pairs = 0;
};

Row MakeRow(const RowSpec& spec, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n01(0, 1);
  Row row;
  const int post_every = u(rng) < 0.5 ? 3 : 4;
  double s = 0;
  for (int k = 0; k < spec.trees; ++k) {
    TrueObject t;
    t.s = s;
    t.r = spec.radius_min + (spec.radius_max - spec.radius_min) * u(rng);
    t.tree = k;
    row.truth.push_back(t);
    const double gap =
        spec.spacing_min + (spec.spacing_max - spec.spacing_min) * u(rng);
    if (spec.posts && k + 1 < spec.trees && (k + 1) % post_every == 0) {
      TrueObject p;
      p.s = s + gap * (0.3 + 0.4 * u(rng));
      p.r = 0.04;
      p.post = true;
      row.truth.push_back(p);
    }
    s += gap;
  }
  const double middle = 0.5 * s;
  const int f_first = 0, f_last = spec.trees - 1 - spec.front_skip_last;
  const int b_first = spec.back_skip_first, b_last = spec.trees - 1;
  int hidden = -1;
  bool hidden_front = false;
  if (spec.occlude) {
    const int lo = std::max(f_first, b_first) + 1;
    const int hi = std::min(f_last, b_last) - 1;
    if (hi >= lo) {
      hidden = lo + static_cast<int>(u(rng) * (hi - lo + 1)) % (hi - lo + 1);
      hidden_front = u(rng) < 0.5;
    }
  }
  const double slope_f = spec.drift * (2 * u(rng) - 1);
  const double slope_b = spec.drift * (2 * u(rng) - 1);
  auto tree_s = [&](int k) {
    for (const auto& t : row.truth)
      if (t.tree == k) return t.s;
    return 0.0;
  };
  auto sees = [&](const TrueObject& t, int first, int last, bool front) {
    if (t.post) return t.s > tree_s(first) && t.s < tree_s(last);
    if (t.tree == hidden && hidden_front == front) return false;
    return t.tree >= first && t.tree <= last;
  };
  double sum = 0;
  for (size_t i = 0; i < row.truth.size(); ++i) {
    const TrueObject& t = row.truth[i];
    const bool f = sees(t, f_first, f_last, true);
    const bool b = sees(t, b_first, b_last, false);
    if (f) {
      row.front.push_back(
          {t.s + slope_f * (t.s - middle) + spec.sigma_side * n01(rng),
           std::max(0.0, t.r + spec.radius_sigma * n01(rng)), t.post});
      row.front_truth.push_back(static_cast<int>(i));
    }
    if (b) {
      row.back.push_back(
          {t.s - spec.shift + (slope_b + spec.scale) * (t.s - middle) +
               spec.sigma_side * n01(rng),
           std::max(0.0, t.r + spec.radius_sigma * n01(rng)), t.post});
      row.back_truth.push_back(static_cast<int>(i));
    }
    if (f && b) {
      sum += (slope_f - slope_b - spec.scale) * (t.s - middle);
      ++row.both_pairs;
    }
  }
  row.expected_shift = spec.shift + (row.both_pairs ? sum / row.both_pairs : 0);
  if (spec.spurious) {
    const double lo = tree_s(std::max(f_first, b_first));
    const double hi = tree_s(std::min(f_last, b_last));
    for (int tries = 0; tries < 1000; ++tries) {
      const double x = lo + (hi - lo) * u(rng);
      bool clear = true;
      for (const auto& t : row.truth) clear = clear && std::abs(t.s - x) > 0.3;
      if (!clear) continue;
      TrueObject f;
      f.s = x;
      f.r = 0.03;
      f.tree = -2;  // not a tree of the row
      row.truth.push_back(f);
      row.front.push_back({x, 0.03, false, 0.3});
      row.front_truth.push_back(static_cast<int>(row.truth.size() - 1));
      break;
    }
  }
  // Shuffle each side (the association must not rely on the input order).
  for (auto* side : {&row.front, &row.back}) {
    std::vector<int>& truth =
        side == &row.front ? row.front_truth : row.back_truth;
    std::vector<size_t> perm(side->size());
    std::iota(perm.begin(), perm.end(), 0);
    std::shuffle(perm.begin(), perm.end(), rng);
    std::vector<RowObject> objs;
    std::vector<int> tr;
    for (size_t p : perm) {
      objs.push_back((*side)[p]);
      tr.push_back(truth[p]);
    }
    *side = objs;
    truth = tr;
  }
  return row;
}

// What a result got right against the truth.
struct Verdict {
  bool pairs_correct = true;    // every tree seen by both is a correct "both"
  bool singles_correct = true;  // every one-side trunk has its one-side status
  bool no_posts = true;         // no post became a tree
  bool ids_ordered = true;      // T-01, ... in the true order along the row
  bool count_correct = true;    // one tree per true trunk seen by any side
  double shift_error = 0;       // shift - expected_shift
  double worst_single_m = 0;    // largest |position - truth| of a one-side
                                // tree, in the front's frame
  bool All() const {
    return pairs_correct && singles_correct && no_posts && ids_ordered &&
           count_correct;
  }
};

Verdict Judge(const Row& row, const TrunkAssociation& a) {
  Verdict v;
  const size_t n = row.truth.size();
  std::vector<int> f_of(n, -1), b_of(n, -1);
  for (size_t i = 0; i < row.front_truth.size(); ++i)
    f_of[row.front_truth[i]] = static_cast<int>(i);
  for (size_t i = 0; i < row.back_truth.size(); ++i)
    b_of[row.back_truth[i]] = static_cast<int>(i);
  int expected_trees = 0;
  for (size_t k = 0; k < n; ++k) {
    const TrueObject& t = row.truth[k];
    if (t.post || (f_of[k] < 0 && b_of[k] < 0)) continue;
    ++expected_trees;
    const std::string want = f_of[k] >= 0 && b_of[k] >= 0 ? "both"
                             : f_of[k] >= 0               ? "front_only"
                                                          : "back_only";
    bool found = false;
    for (const auto& tree : a.trees)
      if (tree.front_index == f_of[k] && tree.back_index == b_of[k] &&
          tree.status == want) {
        found = true;
        if (want != "both")
          v.worst_single_m =
              std::max(v.worst_single_m, std::abs(tree.position_m - t.s));
      }
    if (!found) (want == "both" ? v.pairs_correct : v.singles_correct) = false;
  }
  v.count_correct = static_cast<int>(a.trees.size()) == expected_trees;
  double last_s = -std::numeric_limits<double>::infinity();
  const int width = a.trees.size() > 99 ? 3 : 2;
  for (size_t i = 0; i < a.trees.size(); ++i) {
    const auto& tree = a.trees[i];
    const bool f_post = tree.front_index >= 0 &&
                        row.truth[row.front_truth[tree.front_index]].post;
    const bool b_post =
        tree.back_index >= 0 && row.truth[row.back_truth[tree.back_index]].post;
    if (f_post || b_post) v.no_posts = false;
    const int k = tree.front_index >= 0 ? row.front_truth[tree.front_index]
                                        : row.back_truth[tree.back_index];
    char id[16];
    std::snprintf(id, sizeof(id), "T-%0*d", width, static_cast<int>(i + 1));
    if (tree.id != id || row.truth[k].s <= last_s) v.ids_ordered = false;
    if (i > 0 && tree.position_m < a.trees[i - 1].position_m)
      v.ids_ordered = false;
    last_s = row.truth[k].s;
  }
  v.shift_error = a.shift_m - row.expected_shift;
  return v;
}

double Quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
}

// Counts over `seeds` rows of `spec`.
struct Sweep {
  int runs = 0, ok = 0, resolved = 0, correct = 0, pairs_correct = 0;
  int resolved_wrong = 0;  // not ambiguous yet wrong: must never happen
  int beyond_3_sigma = 0, beyond_5_sigma = 0;
  double worst_single_m = 0;
  std::vector<double> margins, confidences;
};

Sweep RunSweep(const RowSpec& spec, int seeds, uint64_t base_seed,
               const TrunkAssociationOptions& options = {}) {
  Sweep w;
  for (int seed = 0; seed < seeds; ++seed) {
    const Row row = MakeRow(spec, base_seed + seed);
    const TrunkAssociation a = AssociateTrunks(row.front, row.back, options);
    const Verdict v = Judge(row, a);
    ++w.runs;
    w.ok += a.ok;
    w.resolved += a.ok && !a.ambiguous;
    w.correct += a.ok && v.All();
    w.pairs_correct += a.ok && v.pairs_correct;
    w.resolved_wrong += a.ok && !a.ambiguous && !v.All();
    // The shift is the mean of the n pair residuals (trees and posts seen
    // by both): sigma sqrt(2) sigma_side / sqrt(n) about expected_shift.
    const double sigma = std::sqrt(2.0) * spec.sigma_side /
                         std::sqrt(std::max(1, row.both_pairs));
    w.beyond_3_sigma += std::abs(v.shift_error) > 3 * sigma;
    w.beyond_5_sigma += std::abs(v.shift_error) > 5 * sigma;
    if (v.All())
      w.worst_single_m = std::max(w.worst_single_m, v.worst_single_m);
    w.margins.push_back(a.best_score - a.second_score);
    w.confidences.push_back(a.confidence);
  }
  return w;
}

void Print(const char* name, const Sweep& w) {
  std::printf(
      "[ %s ] %d rows: resolved %d (wrongly %d), correct %d (pairs %d); "
      "shift beyond 3 sigma %d, 5 sigma %d; margin nats min %.1f, 10%% %.1f, "
      "median %.1f, max %.1f\n",
      name, w.runs, w.resolved, w.resolved_wrong, w.correct, w.pairs_correct,
      w.beyond_3_sigma, w.beyond_5_sigma, Quantile(w.margins, 0),
      Quantile(w.margins, 0.1), Quantile(w.margins, 0.5),
      Quantile(w.margins, 1));
}

// A well-posed row must be associated right and resolved in every seed.
// Bounds: the gate (0.2 m) is 7 pair sigmas of the 2 cm per-side noise
// (10 m of drift adds at most 1 cm after the slope fit), so no true pair
// falls out of it in 200 x 25 pairs (P < 1e-11 each); the shift's error is
// Gaussian with sigma sqrt(2) 2 cm / sqrt(n), so beyond 3 sigma in 0.27 %
// of the rows (0.5 expected of 200; at most 4 allowed, P(>= 5) = 2e-4) and
// never beyond 5 sigma (P = 6e-7 each); a one-side tree is placed by the
// fitted mapping plus its own side's noise: within 5 sqrt(2) sigma_side.
void ExpectWellPosed(const char* name, const RowSpec& spec, uint64_t base,
                     const TrunkAssociationOptions& options = {}) {
  const Sweep w = RunSweep(spec, 200, base, options);
  Print(name, w);
  EXPECT_EQ(w.correct, w.runs) << name;
  EXPECT_EQ(w.resolved, w.runs) << name;
  EXPECT_EQ(w.resolved_wrong, 0) << name;
  EXPECT_LE(w.beyond_3_sigma, 4) << name;
  EXPECT_EQ(w.beyond_5_sigma, 0) << name;
  EXPECT_LE(w.worst_single_m, 5 * std::sqrt(2.0) * spec.sigma_side) << name;
}

TEST(TrunkAssociationTest, OptionsCheckNamesTheField) {
  EXPECT_NO_THROW(TrunkAssociationOptions().Check());
  auto expect_bad = [](const TrunkAssociationOptions& o, const char* field) {
    try {
      o.Check();
      ADD_FAILURE() << field << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos)
          << e.what();
    }
  };
  TrunkAssociationOptions o;
  o.position_sigma_m = 0;
  expect_bad(o, "position_sigma_m");
  o = {};
  o.position_gate_m = 0.3;  // >= half of min_tree_spacing_m
  expect_bad(o, "position_gate_m");
  o = {};
  o.position_gate_m = 0.05;  // < 3 pair sigmas
  expect_bad(o, "position_gate_m");
  o = {};
  o.min_tree_spacing_m = -1;
  expect_bad(o, "min_tree_spacing_m");
  o = {};
  o.max_scale_error = -0.01;
  expect_bad(o, "max_scale_error");
  o = {};
  o.radius_sigma_m = std::numeric_limits<double>::quiet_NaN();
  expect_bad(o, "radius_sigma_m");
  o = {};
  o.outlier_fraction = 1;
  expect_bad(o, "outlier_fraction");
  o = {};
  o.miss_probability = 0;
  expect_bad(o, "miss_probability");
  o = {};
  o.uncovered_probability = 1.5;
  expect_bad(o, "uncovered_probability");
  o = {};
  o.kind_conflict_probability = 0;
  expect_bad(o, "kind_conflict_probability");
  o = {};
  o.min_matched_trees = 0;
  expect_bad(o, "min_matched_trees");
  o = {};
  o.min_log_margin = 0;
  expect_bad(o, "min_log_margin");
  o = {};
  o.position_sigma_m = 0;
  EXPECT_THROW(AssociateTrunks({}, {}, o), std::invalid_argument);
}

TEST(TrunkAssociationTest, InvalidInputsNameTheIndex) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<RowObject> good = {{0, 0.03, false}, {1, 0.03, false}};
  auto expect_bad = [&](const std::vector<RowObject>& f,
                        const std::vector<RowObject>& b, const char* what) {
    try {
      AssociateTrunks(f, b);
      ADD_FAILURE() << what << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos)
          << e.what();
    }
  };
  expect_bad({{0, 0.03, false}, {nan, 0.03, false}}, good,
             "front[1].position_m");
  expect_bad(good, {{0, inf, false}}, "back[0].radius_m");
  expect_bad(good, {{0, -0.01, false}}, "back[0].radius_m");
  expect_bad({{0, 0.03, false, 1.5}}, good, "front[0].confidence");
  expect_bad(good, {{0, 0.03, true, nan}}, "back[0].confidence");
  expect_bad({{inf, 0.03, true}}, {}, "front[0].position_m");
}

TEST(TrunkAssociationTest, EmptyAndPostOnlySidesSayWhy) {
  const std::vector<RowObject> trees = {
      {0, 0.03, false}, {0.5, 0.04, true}, {1, 0.03, false}};
  const std::vector<RowObject> posts = {{0, 0.04, true}, {3.5, 0.04, true}};
  struct Case {
    std::vector<RowObject> f, b;
    const char* message;
  };
  for (const Case& c :
       {Case{{}, {}, "front has 0 trunks (0 posts), back has 0 trunks"},
        Case{trees, {}, "back has 0 trunks (0 posts)"},
        Case{{}, trees, "front has 0 trunks (0 posts), back has 2 trunks"},
        Case{posts, trees, "front has 0 trunks (2 posts)"},
        Case{trees, posts, "back has 0 trunks (2 posts)"}}) {
    const TrunkAssociation a = AssociateTrunks(c.f, c.b);
    EXPECT_FALSE(a.ok);
    EXPECT_TRUE(a.trees.empty());
    EXPECT_NE(a.status_message.find(c.message), std::string::npos)
        << a.status_message;
  }
}

TEST(TrunkAssociationTest, SingleTreeEachSideIsAcceptedWithLowConfidence) {
  // One trunk each: the only pairing; nothing but the overlap prior favours
  // it over "not the same tree" (2 log(1/2) = 1.4 nats): ambiguous.
  const TrunkAssociation a =
      AssociateTrunks({{2.0, 0.031, false}}, {{-1.5, 0.030, false}});
  ASSERT_TRUE(a.ok) << a.status_message;
  EXPECT_TRUE(a.ambiguous);
  EXPECT_LT(a.confidence, 0.7);
  EXPECT_NEAR(a.shift_m, 3.5, 1e-12);
  ASSERT_EQ(a.trees.size(), 1u);
  EXPECT_EQ(a.trees[0].id, "T-01");
  EXPECT_EQ(a.trees[0].status, "both");
  EXPECT_EQ(a.trees[0].front_index, 0);
  EXPECT_EQ(a.trees[0].back_index, 0);
  EXPECT_NE(a.status_message.find("ambiguous"), std::string::npos);
  // Demanding more trees than exist: not ok, and the status says why.
  TrunkAssociationOptions o;
  o.min_matched_trees = 2;
  const TrunkAssociation b =
      AssociateTrunks({{2.0, 0.031, false}}, {{-1.5, 0.030, false}}, o);
  EXPECT_FALSE(b.ok);
  EXPECT_NE(b.status_message.find("min_matched_trees 2"), std::string::npos)
      << b.status_message;
}

// Rows with irregular spacing (0.8-1.2 m), radii 20-45 mm, a post every 3
// or 4 trees, 2 cm per-side noise, up to 2 cm per 10 m relative drift, 4 mm
// radius noise; the back misses the first 2 trees, the front the last one,
// one tree is hidden on one side. Measured margins (nats) at 20 trees: min
// 28, median 47 (ambiguous below 4.6), so resolved with room.
TEST(TrunkAssociationTest, IrregularRowsWithPostsAreAssociatedExactly) {
  RowSpec spec;
  ExpectWellPosed("irregular, posts", spec, 1000);
  // The worst stated per-side noise, 3 cm (gate 4.7 pair sigmas).
  RowSpec noisy = spec;
  noisy.sigma_side = 0.03;
  ExpectWellPosed("irregular, posts, 3 cm", noisy, 2000);
  // A false front trunk of confidence 0.3 inside the overlap: front_only.
  RowSpec spurious = spec;
  spurious.spurious = true;
  ExpectWellPosed("irregular, posts, false trunk", spurious, 3000);
  // 30 and 45 trees, the back's scale 0.5 % off (15-22 cm over the row,
  // beyond the gate for a pure shift): the slope of the mapping takes it.
  RowSpec scaled = spec;
  scaled.trees = 30;
  scaled.scale = 0.005;
  ExpectWellPosed("irregular, posts, 30 trees, scale 0.5 %", scaled, 4000);
  scaled.trees = 45;
  ExpectWellPosed("irregular, posts, 45 trees, scale 0.5 %", scaled, 5000);
  // Equal radii, no posts: the spacing alone (jitter 11.5 cm against pair
  // noise 3.5 cm in the model) resolves 20 trees.
  RowSpec bare = spec;
  bare.posts = false;
  bare.radius_min = bare.radius_max = 0.03;
  ExpectWellPosed("irregular, equal radii, no posts", bare, 6000);
}

// Near-regular rows (spacing 0.95-1.05 m: jitter 2.9 cm, below the pair
// noise): the spacing is hardly evidence, posts and radii are. A shift by
// one or two spacings leaves every post unmatched (2 log(0.05) per post)
// or on a trunk; a shift by a whole post period (3 or 4 trees) pairs posts
// with posts and is told apart only by the posts' offsets in their gaps
// (0.3-0.7 here), the radii and the ends. Varying radii: each shifted pair
// pays about 0.5 (a + 1/a - 2) = 1.2 nats, a = (2 sigma_R^2 + 2 sigma_r^2)
// / (2 sigma_r^2) = 4.3 for the 7.2 mm radius spread and 4 mm noise (less
// the outlier floor).
// Resolved in every seed (measured margin min 12 and 9 nats): posts with
// varying radii at 20 trees, varying radii without posts at 40 trees.
// Weaker evidence is flagged, never resolved wrongly: posts with equal
// radii at 30 trees (measured 199 of 200 resolved, margin 2.8 in the
// other, where the posts' offsets agree within the noise so a shift by one
// post period pairs every post), radii without posts at 20 trees (~16
// pairs; measured 177 of 200 resolved).
TEST(TrunkAssociationTest, NearRegularRowsResolveWithPostsOrRadii) {
  RowSpec reg;
  reg.spacing_min = 0.95;
  reg.spacing_max = 1.05;
  ExpectWellPosed("near-regular, posts, radii", reg, 7000);
  RowSpec radii = reg;
  radii.trees = 40;
  radii.posts = false;
  ExpectWellPosed("near-regular, radii, no posts, 40 trees", radii, 9000);

  RowSpec posts = reg;
  posts.trees = 30;
  posts.radius_min = posts.radius_max = 0.03;
  const Sweep p = RunSweep(posts, 200, 8000);
  Print("near-regular, posts, equal radii, 30 trees", p);
  EXPECT_EQ(p.resolved_wrong, 0);
  EXPECT_EQ(p.correct, p.runs);
  EXPECT_GE(p.resolved, 196);
  radii.trees = 20;
  const Sweep r = RunSweep(radii, 200, 10000);
  Print("near-regular, radii, no posts, 20 trees", r);
  EXPECT_EQ(r.resolved_wrong, 0);
  EXPECT_GE(r.resolved, 160);
}

// A periodic row (spacing exactly 1 m) with equal radii and no posts: every
// shift by whole spacings pairs the same number of trees up to the ends,
// so the best and the alternatives differ by the overlap prior (at most
// 2 log 2 = 1.4 nats) and noise: ambiguous in every seed, confidence below
// tanh(min_log_margin / 2). Near-periodic (0.95-1.05 m) the jitter adds
// about 16 x 0.5 (a + 1/a - 2) = 0.7 nats (a = 1 + 2.9^2 / 3.5^2 in cm):
// ambiguous but for rare noise; never resolved wrongly.
TEST(TrunkAssociationTest, PeriodicRowsWithEqualRadiiAreAmbiguous) {
  RowSpec per;
  per.spacing_min = per.spacing_max = 1.0;
  per.radius_min = per.radius_max = 0.03;
  per.posts = false;
  const double high = std::tanh(TrunkAssociationOptions().min_log_margin / 2);
  const Sweep w = RunSweep(per, 200, 11000);
  Print("periodic, equal radii, no posts", w);
  EXPECT_EQ(w.ok, w.runs);
  EXPECT_EQ(w.resolved, 0);
  EXPECT_LT(Quantile(w.confidences, 1), high);
  EXPECT_LT(Quantile(w.confidences, 0.5), 0.5);
  RowSpec near = per;
  near.spacing_min = 0.95;
  near.spacing_max = 1.05;
  const Sweep v = RunSweep(near, 200, 12000);
  Print("near-periodic, equal radii, no posts", v);
  EXPECT_EQ(v.resolved_wrong, 0);
  EXPECT_GE(v.runs - v.resolved, 190);  // measured 200 of 200 ambiguous
  EXPECT_LT(Quantile(v.confidences, 0.5), 0.5);
  // With varying radii the same near-periodic rows resolve (measured 177
  // of 200 at 20 trees: NearRegularRowsResolveWithPostsOrRadii), with
  // posts and varying radii in every seed.
  RowSpec with_posts = near;
  with_posts.posts = true;
  with_posts.radius_min = 0.020;
  with_posts.radius_max = 0.045;
  const Sweep p = RunSweep(with_posts, 200, 13000);
  Print("near-periodic, posts, radii", p);
  EXPECT_EQ(p.resolved, p.runs);
  EXPECT_EQ(p.correct, p.runs);
}

TEST(TrunkAssociationTest, ManyTreesGetThreeDigitIds) {
  RowSpec spec;
  spec.trees = 120;
  const Row row = MakeRow(spec, 77);
  const TrunkAssociation a = AssociateTrunks(row.front, row.back);
  ASSERT_TRUE(a.ok) << a.status_message;
  EXPECT_FALSE(a.ambiguous);
  const Verdict v = Judge(row, a);
  EXPECT_TRUE(v.All());
  ASSERT_EQ(a.trees.size(), 120u);
  EXPECT_EQ(a.trees.front().id, "T-001");
  EXPECT_EQ(a.trees.back().id, "T-120");
  for (const auto& t : a.trees) {
    EXPECT_GE(t.confidence, 0);
    EXPECT_LE(t.confidence, 1);
    if (t.status == "both") {
      EXPECT_LT(std::abs(t.residual_m), 0.2);
    } else {
      EXPECT_EQ(t.residual_m, 0);
    }
  }
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// A post that one side took for a trunk: the other side's post at the same
// place removes it from the trees, and the rest are numbered again.
TEST(TrunkAssociation, OneSidedTrunkAtTheOtherSidesPostIsDropped) {
  std::vector<RowObject> front, back;
  const double xs[] = {0.0, 0.9, 2.1, 2.6, 3.1, 4.3, 5.0, 6.2};
  const double rs[] = {0.03, 0.025, 0.04, 0.05, 0.022, 0.035, 0.03, 0.028};
  for (int i = 0; i < 8; ++i) {
    const bool post = i == 3;
    front.push_back({xs[i], rs[i], post, 1.0});
    // The back sees the post as a trunk; its positions are shifted by 1.5.
    back.push_back({xs[i] - 1.5, rs[i], false, 1.0});
  }
  TrunkAssociationOptions o;
  TrunkAssociation a = AssociateTrunks(front, back, o);
  ASSERT_TRUE(a.ok) << a.status_message;
  const size_t before = a.trees.size();
  const std::vector<std::string> dropped =
      DropOneSidedTrunksAtPosts(front, back, o, &a);
  ASSERT_EQ(dropped.size(), 1u);
  EXPECT_EQ(a.trees.size(), before - 1);
  for (size_t i = 0; i < a.trees.size(); ++i) {
    EXPECT_EQ(a.trees[i].status, "both") << a.trees[i].id;
    char id[8];
    std::snprintf(id, sizeof(id), "T-%02d", static_cast<int>(i + 1));
    EXPECT_EQ(a.trees[i].id, id);
  }
  // The back's trunk is the clearer: the front's "post" is a trunk, and the
  // tree is seen from both sides.
  front[3].post_margin = 0.05;
  back[3].post_margin = -0.4;
  a = AssociateTrunks(front, back, o);
  EXPECT_TRUE(DropOneSidedTrunksAtPosts(front, back, o, &a).empty());
  ASSERT_EQ(a.trees.size(), before);
  for (const AssociatedTree& t : a.trees) {
    EXPECT_EQ(t.status, "both") << t.id;
  }
  EXPECT_EQ(a.trees[3].front_index, 3);
  EXPECT_EQ(a.trees[3].back_index, 3);
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

TEST(RowObjectsFromDetections, MirrorsTheBackAndCarriesThePostMargin) {
  SideTrunkDetections d;
  DetectedStem trunk;
  trunk.along_row_m = 1.5;
  trunk.cylinder.radius = 0.03;
  trunk.kind = StemKind::kTrunk;
  DetectedStem post;
  post.along_row_m = -0.5;
  post.cylinder.radius = 0.05;
  post.kind = StemKind::kPost;
  post.post_test.determined = true;
  post.post_test.support = 0.95;
  d.stems = {trunk, post};
  const std::vector<RowObject> front = RowObjectsFromDetections(d, false, 0.8);
  const std::vector<RowObject> back = RowObjectsFromDetections(d, true, 0.8);
  ASSERT_EQ(front.size(), 2u);
  EXPECT_EQ(front[0].position_m, 1.5);
  EXPECT_EQ(back[0].position_m, -1.5);
  EXPECT_EQ(back[1].position_m, 0.5);
  EXPECT_EQ(front[0].radius_m, 0.03);
  EXPECT_FALSE(front[0].is_post);
  EXPECT_TRUE(front[1].is_post);
  EXPECT_EQ(front[0].post_margin, 0.0);  // no post test determined
  EXPECT_NEAR(front[1].post_margin, 0.15, 1e-12);
}

}  // namespace
}  // namespace treemorph
