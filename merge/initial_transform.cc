#include "merge/initial_transform.h"

#include <ceres/autodiff_cost_function.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/solver.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/statistics.h"

namespace treemorph {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * kRadToDeg;
}

// e1 / e3 of one trunk pair (Eqs. (5), (6)), weighted.
struct TrunkCost {
  TrunkCost(const LineCorrespondence& c, double w_axis, double w_pos)
      : c_(c), w_axis_(w_axis), w_pos_(w_pos) {}
  template <typename T>
  bool operator()(const T* aa, const T* t, T* r) const {
    T nb[3] = {T(c_.back_axis.x()), T(c_.back_axis.y()), T(c_.back_axis.z())};
    T ob[3] = {T(c_.back_origin.x()), T(c_.back_origin.y()),
               T(c_.back_origin.z())};
    T rn[3], ro[3];
    ceres::AngleAxisRotatePoint(aa, nb, rn);
    ceres::AngleAxisRotatePoint(aa, ob, ro);
    T d[3];
    for (int i = 0; i < 3; ++i) {
      r[i] = T(w_axis_) * (rn[i] - T(c_.front_axis[i]));
      d[i] = ro[i] + t[i] - T(c_.front_origin[i]);
    }
    const Eigen::Vector3d& n = c_.front_axis;
    r[3] = T(w_pos_) * (T(n.y()) * d[2] - T(n.z()) * d[1]);
    r[4] = T(w_pos_) * (T(n.z()) * d[0] - T(n.x()) * d[2]);
    r[5] = T(w_pos_) * (T(n.x()) * d[1] - T(n.y()) * d[0]);
    return true;
  }
  LineCorrespondence c_;
  double w_axis_, w_pos_;
};

// e2 / e4 of one ground pair (Eqs. (5), (7)), weighted.
struct GroundCost {
  GroundCost(const PlaneCorrespondence& c, double w_n, double w_off)
      : c_(c), w_n_(w_n), w_off_(w_off) {}
  template <typename T>
  bool operator()(const T* aa, const T* t, T* r) const {
    T nb[3] = {T(c_.back_normal.x()), T(c_.back_normal.y()),
               T(c_.back_normal.z())};
    T ob[3] = {T(c_.back_origin.x()), T(c_.back_origin.y()),
               T(c_.back_origin.z())};
    T rn[3], ro[3];
    ceres::AngleAxisRotatePoint(aa, nb, rn);
    ceres::AngleAxisRotatePoint(aa, ob, ro);
    T dot(0);
    for (int i = 0; i < 3; ++i) {
      r[i] = T(w_n_) * (rn[i] - T(c_.front_normal[i]));
      dot += T(c_.front_normal[i]) * (ro[i] + t[i] - T(c_.front_origin[i]));
    }
    r[3] = T(w_off_) * dot;
    return true;
  }
  PlaneCorrespondence c_;
  double w_n_, w_off_;
};

struct Correspondences {
  std::vector<LineCorrespondence> trunks;
  std::vector<PlaneCorrespondence> grounds;
  // Trellis poles (beyond the paper): lines like the trunks, with their own
  // weights; not in A (the paper's system) nor in the consensus.
  std::vector<LineCorrespondence> poles;
  // The trellis plane (beyond the paper): a normal only, its own weight.
  std::vector<PlaneCorrespondence> trellis;
  double trellis_normal_weight = 0;
};

// Shifts every origin by the side's centroid (conditioning).
void Centre(Correspondences* c, Eigen::Vector3d* c_back,
            Eigen::Vector3d* c_front) {
  Eigen::Vector3d sb = Eigen::Vector3d::Zero(), sf = Eigen::Vector3d::Zero();
  const double n = static_cast<double>(c->trunks.size() + c->grounds.size() +
                                       c->poles.size());
  for (const auto* lines : {&c->trunks, &c->poles}) {
    for (const auto& t : *lines) {
      sb += t.back_origin;
      sf += t.front_origin;
    }
  }
  for (const auto& g : c->grounds) {
    sb += g.back_origin;
    sf += g.front_origin;
  }
  *c_back = sb / n;
  *c_front = sf / n;
  for (auto* lines : {&c->trunks, &c->poles}) {
    for (auto& t : *lines) {
      t.back_origin -= *c_back;
      t.front_origin -= *c_front;
    }
  }
  for (auto* planes : {&c->grounds, &c->trellis}) {
    for (auto& g : *planes) {
      g.back_origin -= *c_back;
      g.front_origin -= *c_front;
    }
  }
}

// t by least squares of Eqs. (6)-(7) given R.
bool SolveTranslation(const Correspondences& c, const Eigen::Matrix3d& r,
                      Eigen::Vector3d* t) {
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for (const auto* lines : {&c.trunks, &c.poles}) {
    for (const auto& l : *lines) {
      const Eigen::Matrix3d s = SkewSymmetric(l.front_axis);
      const Eigen::Vector3d rhs = s * (l.front_origin - r * l.back_origin);
      ata += s.transpose() * s;
      atb += s.transpose() * rhs;
    }
  }
  for (const auto& p : c.grounds) {
    const Eigen::Vector3d& n = p.front_normal;
    ata += n * n.transpose();
    atb += n * n.dot(p.front_origin - r * p.back_origin);
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      ata, Eigen::ComputeFullU | Eigen::ComputeFullV);
  if (svd.singularValues()(2) <=
      1e-12 * std::max(1.0, svd.singularValues()(0))) {
    return false;
  }
  *t = svd.solve(atb);
  return true;
}

// Closed-form start: Kabsch on the up directions and the horizontal offsets
// between trunk lines, then t by least squares.
bool GeometricStart(const Correspondences& c, Eigen::Matrix3d* r,
                    Eigen::Vector3d* t) {
  Eigen::Vector3d ub = Eigen::Vector3d::Zero(), uf = Eigen::Vector3d::Zero();
  for (const auto& l : c.trunks) {
    ub += l.back_axis;
    uf += l.front_axis;
  }
  for (const auto& p : c.grounds) {
    ub += p.back_normal;
    uf += p.front_normal;
  }
  if (ub.norm() < 1e-9 || uf.norm() < 1e-9) return false;
  ub.normalize();
  uf.normalize();
  const Eigen::Matrix3d pb = Eigen::Matrix3d::Identity() - ub * ub.transpose();
  const Eigen::Matrix3d pf = Eigen::Matrix3d::Identity() - uf * uf.transpose();
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  double total = 0;
  for (size_t i = 0; i < c.trunks.size(); ++i) {
    for (size_t j = i + 1; j < c.trunks.size(); ++j) {
      const Eigen::Vector3d vb =
          pb * (c.trunks[j].back_origin - c.trunks[i].back_origin);
      const Eigen::Vector3d vf =
          pf * (c.trunks[j].front_origin - c.trunks[i].front_origin);
      h += vb * vf.transpose();
      total += 0.5 * (vb.norm() + vf.norm());
    }
  }
  const double w_up = std::max(1.0, total);
  h += w_up * ub * uf.transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) =
      (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  *r = svd.matrixV() * d * svd.matrixU().transpose();
  return SolveTranslation(c, *r, t);
}

// The paper's start: A x = b (least squares), nearest rotation, t given R.
bool LinearStart(const Correspondences& c, const InitialTransformOptions& o,
                 Eigen::Matrix3d* r, Eigen::Vector3d* t, Eigen::VectorXd* sv,
                 int* rank) {
  Eigen::MatrixXd a;
  Eigen::VectorXd b;
  BuildLinearSystem(c.trunks, c.grounds, &a, &b);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(
      a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  *sv = svd.singularValues();
  const double smax = sv->size() > 0 ? (*sv)(0) : 0.0;
  *rank = 0;
  for (int i = 0; i < sv->size(); ++i) {
    if ((*sv)(i) > o.linear_rank_ratio * smax) ++*rank;
  }
  if (smax <= 0) return false;
  svd.setThreshold(o.linear_rank_ratio);
  const Eigen::VectorXd x = svd.solve(b);
  Eigen::Matrix3d m;
  m.col(0) = x.segment<3>(0);
  m.col(1) = x.segment<3>(3);
  m.col(2) = x.segment<3>(6);
  if (!m.allFinite() || m.norm() < 1e-9) return false;
  *r = NearestRotation(m);
  return SolveTranslation(c, *r, t);
}

struct Fit {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double initial_cost = 0, final_cost = 0;
  int iterations = 0;
  Eigen::Matrix<double, 6, 1> rigid_sv = Eigen::Matrix<double, 6, 1>::Zero();
};

void BuildProblem(const Correspondences& c, const InitialTransformOptions& o,
                  double* aa, double* t, ceres::Problem* problem) {
  for (const auto& l : c.trunks) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<TrunkCost, 6, 3, 3>(
            new TrunkCost(l, o.trunk_axis_weight, o.trunk_position_weight)),
        nullptr, aa, t);
  }
  for (const auto& p : c.grounds) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<GroundCost, 4, 3, 3>(
            new GroundCost(p, o.ground_normal_weight, o.ground_offset_weight)),
        nullptr, aa, t);
  }
  for (const auto& l : c.poles) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<TrunkCost, 6, 3, 3>(
            new TrunkCost(l, o.pole_axis_weight, o.pole_position_weight)),
        nullptr, aa, t);
  }
  for (const auto& p : c.trellis) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<GroundCost, 4, 3, 3>(
            new GroundCost(p, c.trellis_normal_weight, 0.0)),
        nullptr, aa, t);
  }
}

// LM over (angle-axis, t) on e1..e4 from (r0, t0).
Fit Refine(const Correspondences& c, const InitialTransformOptions& o,
           const Eigen::Matrix3d& r0, const Eigen::Vector3d& t0,
           bool want_jacobian) {
  double aa[3], t[3] = {t0.x(), t0.y(), t0.z()};
  const Eigen::Matrix3d r0c = r0;  // column major, as Ceres expects
  ceres::RotationMatrixToAngleAxis(r0c.data(), aa);
  ceres::Problem problem;
  BuildProblem(c, o, aa, t, &problem);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.minimizer_progress_to_stdout = false;
  so.logging_type = ceres::SILENT;
  so.max_num_iterations = o.max_num_iterations;
  so.function_tolerance = 1e-14;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-14;
  so.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  Fit f;
  f.initial_cost = summary.initial_cost;
  f.final_cost = summary.final_cost;
  f.iterations = static_cast<int>(summary.iterations.size());
  Eigen::Matrix3d r;
  ceres::AngleAxisToRotationMatrix(aa, r.data());
  f.r = r;
  f.t = Eigen::Vector3d(t[0], t[1], t[2]);
  if (want_jacobian) {
    ceres::CRSMatrix jac;
    problem.Evaluate(ceres::Problem::EvaluateOptions(), nullptr, nullptr,
                     nullptr, &jac);
    Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(jac.num_rows, jac.num_cols);
    for (int row = 0; row < jac.num_rows; ++row) {
      for (int k = jac.rows[row]; k < jac.rows[row + 1]; ++k) {
        dense(row, jac.cols[k]) = jac.values[k];
      }
    }
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(dense);
    const Eigen::VectorXd s = svd.singularValues();
    for (int i = 0; i < 6 && i < s.size(); ++i) f.rigid_sv(i) = s(i);
  }
  return f;
}

// Both starts refined; the lower cost wins.
Fit SolveAll(const Correspondences& c, const InitialTransformOptions& o,
             bool want_jacobian, InitialTransformReport* report) {
  std::vector<std::pair<std::string, Fit>> fits;
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  Eigen::VectorXd sv;
  int rank = 0;
  if (LinearStart(c, o, &r, &t, &sv, &rank)) {
    fits.emplace_back("linear", Refine(c, o, r, t, want_jacobian));
  }
  if (report) {
    report->linear_singular_values = sv;
    report->linear_rank = rank;
  }
  if (GeometricStart(c, &r, &t)) {
    fits.emplace_back("geometric", Refine(c, o, r, t, want_jacobian));
  }
  if (fits.empty()) {
    fits.emplace_back("identity",
                      Refine(c, o, Eigen::Matrix3d::Identity(),
                             Eigen::Vector3d::Zero(), want_jacobian));
  }
  size_t best = 0;
  for (size_t i = 1; i < fits.size(); ++i) {
    // Prefer the paper's start unless the other is clearly better.
    if (fits[i].second.final_cost < fits[best].second.final_cost - 1e-12) {
      best = i;
    }
  }
  if (report) report->start = fits[best].first;
  return fits[best].second;
}

// Residuals of every correspondence (uncentred) under (r, t).
std::vector<CorrespondenceResidual> ComputeResiduals(const Correspondences& c,
                                                     const Eigen::Matrix3d& r,
                                                     const Eigen::Vector3d& t) {
  std::vector<CorrespondenceResidual> out;
  const auto line = [&](const LineCorrespondence& l, const char* kind) {
    CorrespondenceResidual res;
    res.tree_id = l.tree_id;
    res.kind = kind;
    res.angle_deg = AngleDeg(r * l.back_axis, l.front_axis);
    res.distance_m =
        l.front_axis.cross(r * l.back_origin + t - l.front_origin).norm();
    out.push_back(res);
  };
  const auto plane = [&](const PlaneCorrespondence& p, const char* kind) {
    CorrespondenceResidual res;
    res.tree_id = p.tree_id;
    res.kind = kind;
    res.angle_deg = AngleDeg(r * p.back_normal, p.front_normal);
    res.distance_m =
        std::abs(p.front_normal.dot(r * p.back_origin + t - p.front_origin));
    out.push_back(res);
  };
  for (const auto& l : c.trunks) line(l, "trunk");
  for (const auto& p : c.grounds) plane(p, "ground");
  for (const auto& l : c.poles) line(l, "pole");  // after trunks and grounds
  for (const auto& p : c.trellis) plane(p, "trellis");
  return out;
}

// The two sides' poles matched under (r, t): mutual nearest by the distance
// of the back pole's point from the front pole's axis line, within
// max_distance_m. Axes oriented like each side's trunk axes.
std::vector<LineCorrespondence> MatchPoles(
    const SideSemantics& front, const SideSemantics& back,
    const std::vector<LineCorrespondence>& trunks, const Eigen::Matrix3d& r,
    const Eigen::Vector3d& t, double max_distance_m) {
  Eigen::Vector3d up_f = Eigen::Vector3d::Zero(),
                  up_b = Eigen::Vector3d::Zero();
  for (const auto& l : trunks) {
    up_f += l.front_axis;
    up_b += l.back_axis;
  }
  const auto dist = [&](const PoleObject& f, const PoleObject& b) {
    return f.cylinder.axis.cross(r * b.cylinder.point + t - f.cylinder.point)
        .norm();
  };
  std::vector<LineCorrespondence> out;
  for (const PoleObject& b : back.poles) {
    const PoleObject* best = nullptr;
    double best_d = max_distance_m;
    for (const PoleObject& f : front.poles) {
      const double d = dist(f, b);
      if (d <= best_d) {
        best_d = d;
        best = &f;
      }
    }
    if (!best) continue;
    bool mutual = true;
    for (const PoleObject& b2 : back.poles) {
      if (&b2 != &b && dist(*best, b2) < best_d) mutual = false;
    }
    if (!mutual) continue;
    LineCorrespondence l;
    l.tree_id = best->id + "~" + b.id;
    l.front_axis = best->cylinder.axis.dot(up_f) < 0 ? -best->cylinder.axis
                                                     : best->cylinder.axis;
    l.back_axis =
        b.cylinder.axis.dot(up_b) < 0 ? -b.cylinder.axis : b.cylinder.axis;
    l.front_origin = best->cylinder.point;
    l.back_origin = b.cylinder.point;
    out.push_back(l);
  }
  return out;
}

Correspondences Subset(const Correspondences& all,
                       const std::vector<bool>& trunk_in,
                       const std::vector<bool>& ground_in) {
  Correspondences s;
  for (size_t i = 0; i < all.trunks.size(); ++i) {
    if (trunk_in[i]) s.trunks.push_back(all.trunks[i]);
  }
  for (size_t i = 0; i < all.grounds.size(); ++i) {
    if (ground_in[i]) s.grounds.push_back(all.grounds[i]);
  }
  s.poles = all.poles;
  s.trellis = all.trellis;
  s.trellis_normal_weight = all.trellis_normal_weight;
  return s;
}

// Fits a (centred internally) subset; returns (R, t) in the original frames.
Fit FitSubset(const Correspondences& subset, const InitialTransformOptions& o,
              bool want_jacobian, InitialTransformReport* report) {
  Correspondences c = subset;
  Eigen::Vector3d cb, cf;
  Centre(&c, &cb, &cf);
  Fit f = SolveAll(c, o, want_jacobian, report);
  f.t = cf + f.t - f.r * cb;
  return f;
}

void OrientSide(SideSemantics* s, const std::optional<Eigen::Vector3d>& hint,
                std::vector<std::string>* flipped) {
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  int evidence = 0;
  for (const auto& g : s->grounds) {
    if (g.status != "ok") continue;
    const TrunkObject* t = s->FindTrunk(g.tree_id);
    if (!t || t->status != "ok") continue;
    const double h = g.plane.normal.dot(t->cylinder.point - g.plane.point);
    if (std::abs(h) < 1e-3) continue;
    up += (h > 0 ? 1.0 : -1.0) * g.plane.normal;
    ++evidence;
  }
  if (evidence == 0 && hint && hint->norm() > 0) up = *hint;
  if (up.norm() < 1e-9) {
    for (const auto& g : s->grounds) up += g.plane.normal;
  }
  if (up.norm() < 1e-9) {
    for (const auto& t : s->trunks) up += t.cylinder.axis;
  }
  if (up.norm() < 1e-9) return;
  for (auto& g : s->grounds) {
    if (g.plane.normal.dot(up) < 0) {
      g.plane.normal = -g.plane.normal;
      flipped->push_back(s->side + " ground " + g.tree_id + " normal");
    }
  }
  for (auto& t : s->trunks) {
    if (t.cylinder.axis.dot(up) < 0) {
      t.cylinder.axis = -t.cylinder.axis;
      flipped->push_back(s->side + " trunk " + t.tree_id + " axis");
    }
  }
}

void CheckPositive(double v, const char* name) {
  if (!(v > 0) || !std::isfinite(v)) {
    throw std::invalid_argument(std::string("InitialTransformOptions.") + name +
                                " must be positive");
  }
}

}  // namespace

void InitialTransformOptions::Check() const {
  CheckPositive(trunk_axis_weight, "trunk_axis_weight");
  CheckPositive(ground_normal_weight, "ground_normal_weight");
  CheckPositive(trunk_position_weight, "trunk_position_weight");
  CheckPositive(ground_offset_weight, "ground_offset_weight");
  CheckPositive(pole_axis_weight, "pole_axis_weight");
  CheckPositive(pole_position_weight, "pole_position_weight");
  CheckPositive(pole_match_distance_m, "pole_match_distance_m");
  CheckPositive(inlier_distance_m, "inlier_distance_m");
  CheckPositive(inlier_angle_deg, "inlier_angle_deg");
  CheckPositive(outlier_sigma_factor, "outlier_sigma_factor");
  CheckPositive(min_outlier_distance_m, "min_outlier_distance_m");
  CheckPositive(min_outlier_angle_deg, "min_outlier_angle_deg");
  CheckPositive(degeneracy_ratio, "degeneracy_ratio");
  CheckPositive(linear_rank_ratio, "linear_rank_ratio");
  if (max_hypotheses < 1) {
    throw std::invalid_argument(
        "InitialTransformOptions.max_hypotheses must be at least 1");
  }
  if (max_num_iterations < 1) {
    throw std::invalid_argument(
        "InitialTransformOptions.max_num_iterations must be at least 1");
  }
}

const char* InitialTransformStatusName(InitialTransformStatus s) {
  switch (s) {
    case InitialTransformStatus::kOk:
      return "ok";
    case InitialTransformStatus::kInsufficient:
      return "insufficient";
    case InitialTransformStatus::kDegenerate:
      return "degenerate";
  }
  return "unknown";
}

void BuildLinearSystem(const std::vector<LineCorrespondence>& trunks,
                       const std::vector<PlaneCorrespondence>& grounds,
                       Eigen::MatrixXd* a_out, Eigen::VectorXd* b_out) {
  const int rows = static_cast<int>(6 * trunks.size() + 4 * grounds.size());
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(rows, 12);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(rows);
  int row = 0;
  // Eq. (5): R n = n'. R_kl sits at x[3 l + k] (columns stacked).
  auto axis_rows = [&](const Eigen::Vector3d& n, const Eigen::Vector3d& np) {
    for (int k = 0; k < 3; ++k, ++row) {
      for (int l = 0; l < 3; ++l) a(row, 3 * l + k) = n[l];
      b(row) = np[k];
    }
  };
  for (const auto& t : trunks) axis_rows(t.back_axis, t.front_axis);
  for (const auto& g : grounds) axis_rows(g.back_normal, g.front_normal);
  // Eq. (6): n' x (R O + t - O') = 0, i.e. [n']x R O + [n']x t = [n']x O'.
  for (const auto& t : trunks) {
    const Eigen::Matrix3d s = SkewSymmetric(t.front_axis);
    const Eigen::Vector3d& o = t.back_origin;
    const Eigen::Vector3d rhs = s * t.front_origin;
    for (int i = 0; i < 3; ++i, ++row) {
      for (int l = 0; l < 3; ++l) {
        for (int k = 0; k < 3; ++k) a(row, 3 * l + k) = s(i, k) * o[l];
      }
      for (int k = 0; k < 3; ++k) a(row, 9 + k) = s(i, k);
      b(row) = rhs[i];
    }
  }
  // Eq. (7): n' . (R O + t - O') = 0.
  for (const auto& g : grounds) {
    const Eigen::Vector3d& n = g.front_normal;
    const Eigen::Vector3d& o = g.back_origin;
    for (int l = 0; l < 3; ++l) {
      for (int k = 0; k < 3; ++k) a(row, 3 * l + k) = n[k] * o[l];
    }
    for (int k = 0; k < 3; ++k) a(row, 9 + k) = n[k];
    b(row) = n.dot(g.front_origin);
    ++row;
  }
  *a_out = std::move(a);
  *b_out = std::move(b);
}

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) =
      (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

void CollectCorrespondences(const SideSemantics& front_in,
                            const SideSemantics& back_in,
                            const InitialTransformOptions& options,
                            std::vector<LineCorrespondence>* trunks,
                            std::vector<PlaneCorrespondence>* grounds,
                            std::vector<std::string>* flipped) {
  SideSemantics front = front_in, back = back_in;
  std::vector<std::string> local_flipped;
  OrientSide(&front, options.front_up_hint, &local_flipped);
  OrientSide(&back, options.back_up_hint, &local_flipped);
  if (flipped) *flipped = local_flipped;
  trunks->clear();
  grounds->clear();
  for (const auto& tf : front.trunks) {
    if (tf.status != "ok") continue;
    const TrunkObject* tb = back.FindTrunk(tf.tree_id);
    if (!tb || tb->status != "ok") continue;
    trunks->push_back({tf.tree_id, tb->cylinder.axis, tb->cylinder.point,
                       tf.cylinder.axis, tf.cylinder.point});
  }
  for (const auto& gf : front.grounds) {
    if (gf.status != "ok") continue;
    const GroundObject* gb = back.FindGround(gf.tree_id);
    if (!gb || gb->status != "ok") continue;
    grounds->push_back({gf.tree_id, gb->plane.normal, gb->plane.point,
                        gf.plane.normal, gf.plane.point});
  }
}

InitialTransformResult EstimateInitialTransform(
    const SideSemantics& front, const SideSemantics& back,
    const InitialTransformOptions& options) {
  options.Check();
  InitialTransformResult result;
  Correspondences all;
  CollectCorrespondences(front, back, options, &all.trunks, &all.grounds,
                         &result.report.flipped);
  result.report.num_trunk_pairs = all.trunks.size();
  result.report.num_ground_pairs = all.grounds.size();
  if (all.trunks.size() < 2 || all.grounds.empty()) {
    result.status = InitialTransformStatus::kInsufficient;
    std::ostringstream msg;
    msg << "the initial transformation needs at least two trunks and one "
           "local ground seen from both sides (same tree id, status ok); "
           "found "
        << all.trunks.size() << " trunk(s) and " << all.grounds.size()
        << " ground(s)";
    result.message = msg.str();
    return result;
  }

  const size_t nt = all.trunks.size(), ng = all.grounds.size();
  std::vector<bool> trunk_in(nt, true), ground_in(ng, true);
  const double deg = options.inlier_angle_deg, dist = options.inlier_distance_m;

  // Step 2: consensus over minimal sets (2 trunks + 1 ground).
  if (options.robust && (nt >= 3 || ng >= 2)) {
    struct Hyp {
      size_t i, j, g;
    };
    std::vector<Hyp> hyps;
    for (size_t i = 0; i < nt; ++i) {
      for (size_t j = i + 1; j < nt; ++j) {
        std::vector<size_t> cand;
        for (size_t g = 0; g < ng; ++g) {
          if (all.grounds[g].tree_id == all.trunks[i].tree_id ||
              all.grounds[g].tree_id == all.trunks[j].tree_id) {
            cand.push_back(g);
          }
        }
        if (cand.empty()) {
          cand.resize(ng);
          std::iota(cand.begin(), cand.end(), 0);
        }
        for (size_t g : cand) hyps.push_back({i, j, g});
      }
    }
    if (hyps.size() > static_cast<size_t>(options.max_hypotheses)) {
      std::mt19937_64 rng(options.seed);
      std::shuffle(hyps.begin(), hyps.end(), rng);
      hyps.resize(options.max_hypotheses);
    }
    result.report.num_hypotheses = hyps.size();
    size_t best_count = 0;
    double best_score = 0;
    for (const Hyp& h : hyps) {
      Correspondences m;
      m.trunks = {all.trunks[h.i], all.trunks[h.j]};
      m.grounds = {all.grounds[h.g]};
      const Fit f = FitSubset(m, options, false, nullptr);
      const auto res = ComputeResiduals(all, f.r, f.t);
      size_t count = 0;
      double score = 0;
      for (const auto& r : res) {
        const double e = std::max(r.angle_deg / deg, r.distance_m / dist);
        if (e <= 1.0) ++count;
        score += std::min(e * e, 1.0);
      }
      if (count > best_count || (count == best_count && score < best_score)) {
        best_count = count;
        best_score = score;
        for (size_t k = 0; k < nt; ++k) {
          trunk_in[k] =
              std::max(res[k].angle_deg / deg, res[k].distance_m / dist) <= 1.0;
        }
        for (size_t k = 0; k < ng; ++k) {
          ground_in[k] = std::max(res[nt + k].angle_deg / deg,
                                  res[nt + k].distance_m / dist) <= 1.0;
        }
      }
    }
    // A consensus below the minimum (should not happen: the minimal set
    // itself fits) falls back to everything.
    if (std::count(trunk_in.begin(), trunk_in.end(), true) < 2 ||
        std::count(ground_in.begin(), ground_in.end(), true) < 1) {
      std::fill(trunk_in.begin(), trunk_in.end(), true);
      std::fill(ground_in.begin(), ground_in.end(), true);
    }
  }

  // Steps 3-5: fit on the consensus, re-classify with the noise threshold.
  Fit fit;
  std::vector<CorrespondenceResidual> res;
  for (int round = 0; round < 6; ++round) {
    InitialTransformReport fresh;
    fresh.num_trunk_pairs = result.report.num_trunk_pairs;
    fresh.num_ground_pairs = result.report.num_ground_pairs;
    fresh.num_hypotheses = result.report.num_hypotheses;
    result.report = fresh;
    CollectCorrespondences(front, back, options, &all.trunks, &all.grounds,
                           &result.report.flipped);
    fit = FitSubset(Subset(all, trunk_in, ground_in), options, true,
                    &result.report);
    res = ComputeResiduals(all, fit.r, fit.t);
    std::vector<double> dists, angles;
    for (size_t k = 0; k < res.size(); ++k) {
      const bool in = k < nt ? trunk_in[k] : ground_in[k - nt];
      if (!in) continue;
      dists.push_back(res[k].distance_m);
      angles.push_back(res[k].angle_deg);
    }
    const double sd = 1.4826 * UpperMedian(dists);
    const double sa = 1.4826 * UpperMedian(angles);
    result.report.sigma_distance_m = sd;
    result.report.sigma_angle_deg = sa;
    const double thr_d = std::max(options.min_outlier_distance_m,
                                  options.outlier_sigma_factor * sd);
    const double thr_a = std::max(options.min_outlier_angle_deg,
                                  options.outlier_sigma_factor * sa);
    result.report.threshold_distance_m = thr_d;
    result.report.threshold_angle_deg = thr_a;
    if (!options.robust) break;
    std::vector<bool> nti(nt), ngi(ng);
    for (size_t k = 0; k < res.size(); ++k) {
      const bool in = res[k].distance_m <= thr_d && res[k].angle_deg <= thr_a;
      if (k < nt)
        nti[k] = in;
      else
        ngi[k - nt] = in;
    }
    if (std::count(nti.begin(), nti.end(), true) < 2 ||
        std::count(ngi.begin(), ngi.end(), true) < 1) {
      break;  // keep the previous consensus
    }
    if (nti == trunk_in && ngi == ground_in) break;
    trunk_in = nti;
    ground_in = ngi;
  }

  // Step 5b (beyond the paper): the trellis poles of both sides, matched
  // under the trunks' and grounds' transform, join the final fit with their
  // own weights. A pair off by more than the outlier thresholds after it is
  // dropped and the fit redone once.
  if (options.use_poles && !front.poles.empty() && !back.poles.empty()) {
    Correspondences consensus = Subset(all, trunk_in, ground_in);
    consensus.poles = MatchPoles(front, back, consensus.trunks, fit.r, fit.t,
                                 options.pole_match_distance_m);
    result.report.num_pole_pairs = consensus.poles.size();
    bool accepted = false;
    for (int round = 0; round < 3 && !consensus.poles.empty(); ++round) {
      InitialTransformReport pole_report = result.report;
      const Fit with_poles = FitSubset(consensus, options, true, &pole_report);
      Correspondences poles_only;
      poles_only.poles = consensus.poles;
      const std::vector<CorrespondenceResidual> pole_res =
          ComputeResiduals(poles_only, with_poles.r, with_poles.t);
      std::vector<LineCorrespondence> kept;
      for (size_t k = 0; k < pole_res.size(); ++k) {
        if (pole_res[k].angle_deg <= result.report.threshold_angle_deg &&
            pole_res[k].distance_m <= result.report.threshold_distance_m) {
          kept.push_back(consensus.poles[k]);
        } else {
          result.rejected.push_back("pole:" + pole_res[k].tree_id);
        }
      }
      if (kept.size() == consensus.poles.size()) {
        fit = with_poles;
        result.report = pole_report;
        accepted = true;
        break;
      }
      consensus.poles = kept;
    }
    if (!accepted) consensus.poles.clear();
    result.report.num_pole_pairs_used = consensus.poles.size();
    all.poles = consensus.poles;
    res = ComputeResiduals(all, fit.r, fit.t);
  }

  // Step 5c (beyond the paper): the trellis plane of both sides, its normal
  // weighted by its noise against the trunk axes'.
  if (!options.use_trellis_plane) {
    result.report.trellis_plane = "off";
  } else if (!front.trellis_plane || !back.trellis_plane) {
    result.report.trellis_plane =
        !front.trellis_plane ? "not_found_front" : "not_found_back";
  } else {
    const TrellisPlaneObject& tf = *front.trellis_plane;
    const TrellisPlaneObject& tb = *back.trellis_plane;
    PlaneCorrespondence p;
    p.tree_id = "plane";
    p.front_normal = tf.plane.normal.normalized();
    p.back_normal = tb.plane.normal.normalized();
    if ((fit.r * p.back_normal).dot(p.front_normal) < 0) {
      p.back_normal = -p.back_normal;
    }
    p.front_origin = tf.plane.point;
    p.back_origin = tb.plane.point;
    const double sigma = std::hypot(tf.tilt_sigma_rad, tb.tilt_sigma_rad);
    const double sigma_axes = result.report.sigma_angle_deg / kRadToDeg;
    result.report.trellis_sigma_rad = sigma;
    if (sigma > 0 && sigma_axes > 0) {
      Correspondences with = Subset(all, trunk_in, ground_in);
      with.trellis = {p};
      with.trellis_normal_weight =
          options.trunk_axis_weight * sigma_axes / sigma;
      InitialTransformReport trellis_report = result.report;
      const Fit f = FitSubset(with, options, true, &trellis_report);
      // The plane's weight makes the fit follow it; a wrong plane shows in
      // the rest: every trunk, ground and pole must stay within the
      // outlier thresholds.
      Correspondences rest = with;
      rest.trellis.clear();
      bool consistent = true;
      for (const CorrespondenceResidual& cr :
           ComputeResiduals(rest, f.r, f.t)) {
        if (cr.angle_deg > result.report.threshold_angle_deg ||
            cr.distance_m > result.report.threshold_distance_m) {
          consistent = false;
        }
      }
      if (consistent) {
        // The roll the plane added, about the row axis (the line through
        // the front trunks).
        Eigen::Vector3d row = Eigen::Vector3d::Zero();
        if (with.trunks.size() >= 2) {
          Eigen::Vector3d m = Eigen::Vector3d::Zero();
          for (const auto& l : with.trunks) m += l.front_origin;
          m /= static_cast<double>(with.trunks.size());
          Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
          for (const auto& l : with.trunks) {
            cov += (l.front_origin - m) * (l.front_origin - m).transpose();
          }
          Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
          row = eig.eigenvectors().col(2);
        }
        const Eigen::AngleAxisd change(
            Eigen::Matrix3d(f.r * fit.r.transpose()));
        trellis_report.trellis_plane = "used";
        trellis_report.trellis_weight = with.trellis_normal_weight;
        trellis_report.trellis_sigma_rad = sigma;
        trellis_report.trellis_roll_change_mrad =
            1e3 * change.angle() * change.axis().dot(row);
        fit = f;
        result.report = trellis_report;
        all.trellis = with.trellis;
        all.trellis_normal_weight = with.trellis_normal_weight;
        res = ComputeResiduals(all, fit.r, fit.t);
      } else {
        result.report.trellis_plane = "rejected";
        result.rejected.push_back("trellis:plane");
      }
    } else {
      result.report.trellis_plane = "no_noise_estimate";
    }
  }

  result.front_from_back = Rigid3d(fit.r, fit.t);
  result.report.initial_cost = fit.initial_cost;
  result.report.final_cost = fit.final_cost;
  result.report.num_iterations = fit.iterations;
  result.report.rigid_singular_values = fit.rigid_sv;
  for (size_t k = 0; k < res.size(); ++k) {
    const bool in =
        k < nt ? trunk_in[k] : (k < nt + ng ? ground_in[k - nt] : true);
    res[k].inlier = in;
    if (!in) {
      std::ostringstream why;
      why.precision(3);
      why << "residual " << res[k].distance_m * 1000 << " mm / "
          << res[k].angle_deg << " deg exceeds "
          << result.report.threshold_distance_m * 1000 << " mm / "
          << result.report.threshold_angle_deg
          << " deg: wrong correspondence (tree id swapped or mislabelled?)";
      res[k].reason = why.str();
      result.rejected.push_back(res[k].kind + ":" + res[k].tree_id);
    }
  }
  result.residuals = res;

  const double smax = fit.rigid_sv(0);
  const double smin = fit.rigid_sv(5);
  if (!(smax > 0) || smin < options.degeneracy_ratio * smax) {
    result.status = InitialTransformStatus::kDegenerate;
    std::ostringstream msg;
    msg << "degenerate geometry: the trunks and grounds do not determine the "
           "rigid transform (singular values of the Jacobian of e1..e4: "
        << fit.rigid_sv.transpose()
        << "); e.g. all trunks on one line, or parallel trunks without a "
           "usable ground";
    result.message = msg.str();
    return result;
  }
  result.status = InitialTransformStatus::kOk;
  return result;
}

std::string InitialTransformReport::ToString() const {
  std::ostringstream s;
  s << "trunk pairs " << num_trunk_pairs << ", ground pairs "
    << num_ground_pairs << ", hypotheses " << num_hypotheses << ", rank(A) "
    << linear_rank << "/12, start " << start << ", cost " << initial_cost
    << " -> " << final_cost << " in " << num_iterations
    << " iterations, noise sigma " << sigma_distance_m * 1000 << " mm / "
    << sigma_angle_deg << " deg, outlier threshold "
    << threshold_distance_m * 1000 << " mm / " << threshold_angle_deg
    << " deg, pole pairs " << num_pole_pairs_used << "/" << num_pole_pairs
    << ", trellis plane " << trellis_plane;
  if (trellis_plane == "used") {
    s << " (sigma " << 1e3 * trellis_sigma_rad << " mrad, weight "
      << trellis_weight << ", roll changed by " << trellis_roll_change_mrad
      << " mrad)";
  }
  return s.str();
}

std::string InitialTransformToJson(const InitialTransformResult& r) {
  using nlohmann::ordered_json;
  ordered_json j;
  j["status"] = InitialTransformStatusName(r.status);
  j["message"] = r.message;
  const Eigen::Matrix3d rot = r.front_from_back.RotationMatrix();
  ordered_json rows = ordered_json::array();
  for (int i = 0; i < 3; ++i) rows.push_back({rot(i, 0), rot(i, 1), rot(i, 2)});
  const Eigen::Vector3d& t = r.front_from_back.translation;
  j["front_from_back"] = {{"rotation", rows},
                          {"translation", {t.x(), t.y(), t.z()}}};
  ordered_json res = ordered_json::array();
  for (const auto& c : r.residuals) {
    ordered_json e = {{"tree_id", c.tree_id},
                      {"kind", c.kind},
                      {"angle_deg", c.angle_deg},
                      {"distance_m", c.distance_m},
                      {"inlier", c.inlier}};
    if (!c.reason.empty()) e["reason"] = c.reason;
    res.push_back(e);
  }
  j["residuals"] = res;
  j["rejected"] = r.rejected;
  const auto& rep = r.report;
  ordered_json sv = ordered_json::array();
  for (int i = 0; i < rep.linear_singular_values.size(); ++i) {
    sv.push_back(rep.linear_singular_values(i));
  }
  ordered_json rsv = ordered_json::array();
  for (int i = 0; i < 6; ++i) rsv.push_back(rep.rigid_singular_values(i));
  j["report"] = {{"num_trunk_pairs", rep.num_trunk_pairs},
                 {"num_ground_pairs", rep.num_ground_pairs},
                 {"num_hypotheses", rep.num_hypotheses},
                 {"linear_rank", rep.linear_rank},
                 {"linear_singular_values", sv},
                 {"start", rep.start},
                 {"initial_cost", rep.initial_cost},
                 {"final_cost", rep.final_cost},
                 {"num_iterations", rep.num_iterations},
                 {"rigid_singular_values", rsv},
                 {"sigma_distance_m", rep.sigma_distance_m},
                 {"sigma_angle_deg", rep.sigma_angle_deg},
                 {"threshold_distance_m", rep.threshold_distance_m},
                 {"threshold_angle_deg", rep.threshold_angle_deg},
                 {"num_pole_pairs", rep.num_pole_pairs},
                 {"num_pole_pairs_used", rep.num_pole_pairs_used},
                 {"trellis_plane", rep.trellis_plane},
                 {"trellis_weight", rep.trellis_weight},
                 {"trellis_sigma_rad", rep.trellis_sigma_rad},
                 {"trellis_roll_change_mrad", rep.trellis_roll_change_mrad},
                 {"flipped", rep.flipped}};
  return j.dump(1) + "\n";
}

InitialTransformFile ReadInitialTransform(const std::string& path) {
  const std::string text = ReadFileToString(path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(path, std::string("malformed JSON: ") + e.what());
  }
  RequireInput(j.is_object(), path, "must hold a JSON object");
  if (j.contains("status")) {
    RequireInput(j["status"].is_string(), path, "\"status\" must be a string");
    const std::string status = j["status"].get<std::string>();
    RequireInput(status == "ok", path,
                 "the initial transformation has status \"" + status + "\"" +
                     (j.contains("message") && j["message"].is_string()
                          ? ": " + j["message"].get<std::string>()
                          : std::string()));
  }
  RequireInput(
      j.contains("front_from_back") && j["front_from_back"].is_object(), path,
      "has no \"front_from_back\" object");
  const auto& f = j["front_from_back"];
  RequireInput(f.contains("rotation") && f["rotation"].is_array() &&
                   f["rotation"].size() == 3,
               path, "front_from_back.rotation must be 3 rows of 3 numbers");
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    const auto& row = f["rotation"][i];
    RequireInput(row.is_array() && row.size() == 3, path,
                 "front_from_back.rotation must be 3 rows of 3 numbers");
    for (int k = 0; k < 3; ++k) {
      RequireInput(row[k].is_number(), path,
                   "front_from_back.rotation must be 3 rows of 3 numbers");
      r(i, k) = row[k].get<double>();
    }
  }
  RequireInput(
      (r.transpose() * r - Eigen::Matrix3d::Identity()).norm() < 1e-6 &&
          std::abs(r.determinant() - 1.0) < 1e-6,
      path, "front_from_back.rotation is not a rotation matrix");
  RequireInput(f.contains("translation") && f["translation"].is_array() &&
                   f["translation"].size() == 3,
               path, "front_from_back.translation must be 3 numbers");
  Eigen::Vector3d t;
  for (int k = 0; k < 3; ++k) {
    RequireInput(f["translation"][k].is_number(), path,
                 "front_from_back.translation must be 3 numbers");
    t[k] = f["translation"][k].get<double>();
  }
  InitialTransformFile out;
  out.front_from_back = Rigid3d(NearestRotation(r), t);
  if (j.contains("rejected")) {
    RequireInput(j["rejected"].is_array(), path,
                 "\"rejected\" must be an array");
    for (const auto& e : j["rejected"]) {
      RequireInput(e.is_string(), path, "\"rejected\" must hold strings");
      out.rejected.push_back(e.get<std::string>());
    }
  }
  return out;
}

}  // namespace treemorph
