#include "calib/pipeline/pose_solver.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_format.h"

namespace calib::pipeline {
namespace {

// LM damping: start small (warm starts are close), adapt by these factors.
// Nielsen's rule (accept: shrink by the gain ratio's fit; reject: grow
// geometrically), which rejects fewer steps than fixed factors on the hand's
// J1/J2 valleys (their per-frame 1-sigma is ~2 deg, so the quadratic model is
// only good near the minimum).
constexpr double kInitialLambda = 1e-4;
constexpr double kMaxLambda = 1e8;
// Absolute ridge relative to the largest diagonal, so a joint without any
// visible marker gets a zero step instead of a singular system.
constexpr double kRidge = 1e-12;

double Clamp(double v, double lo, double hi) { return std::min(std::max(v, lo), hi); }

}  // namespace

absl::Status PoseSolverOptions::Validate() const {
  if (!(loss_scale_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("loss_scale_m = %g: must be > 0", loss_scale_m));
  }
  if (max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_iterations = %d: must be >= 1", max_iterations));
  }
  if (!(step_tolerance > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("step_tolerance = %g: must be > 0", step_tolerance));
  }
  if (!(limit_margin >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("limit_margin = %g: must be >= 0", limit_margin));
  }
  if (!(min_decrease_m2 >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("min_decrease_m2 = %g: must be >= 0", min_decrease_m2));
  }
  return absl::OkStatus();
}

absl::StatusOr<PoseSolver> PoseSolver::Create(const HandKinematics& kinematics,
                                              const PoseSolverOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  absl::StatusOr<MjDataPtr> data = kinematics.composed().model.MakeData();
  if (!data.ok()) return data.status();
  return PoseSolver(kinematics, options, *std::move(data));
}

PoseSolver::PoseSolver(const HandKinematics& kinematics, const PoseSolverOptions& options,
                       MjDataPtr data)
    : kin_(&kinematics), options_(options), data_(std::move(data)) {
  const int n = kin_->num_joints();
  const int markers = kin_->num_markers();
  points_.resize(3, markers);
  residuals_.resize(3, markers);
  weights_.resize(markers);
  residual_norms_m_.resize(markers);
  hessian_.resize(n, n);
  gradient_.resize(n);
  at_bound_.assign(n, 0);
}

double PoseSolver::Evaluate(const Eigen::VectorXd& q, const Eigen::Matrix3Xd& targets,
                            const uint8_t* visible, const std::vector<Eigen::Vector3d>& sites) {
  kin_->composed().SetPose(q, data_.get());
  const double c2 = options_.loss_scale_m * options_.loss_scale_m;
  double cost = 0;
  for (int m = 0; m < kin_->num_markers(); ++m) {
    if (!visible[m]) {
      residual_norms_m_[m] = std::numeric_limits<double>::quiet_NaN();
      weights_[m] = 0;
      continue;
    }
    points_.col(m) = HandKinematics::Point(*data_, kin_->marker_body(m), sites[m]);
    residuals_.col(m) = points_.col(m) - targets.col(m);
    const double s = residuals_.col(m).squaredNorm();
    residual_norms_m_[m] = std::sqrt(s);
    weights_[m] = 1.0 / (1.0 + s / c2);
    cost += 0.5 * c2 * std::log1p(s / c2);
  }
  return cost;
}

void PoseSolver::Linearize(const uint8_t* visible) {
  hessian_.setZero();
  gradient_.setZero();
  // Only the joints that move a marker get its columns: the block-arrow
  // structure of the hand (digits independent given the wrist).
  Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, 16> jac;
  for (int m = 0; m < kin_->num_markers(); ++m) {
    if (!visible[m]) continue;
    const std::vector<int>& joints = kin_->marker_joints(m);
    const int k = static_cast<int>(joints.size());
    jac.resize(3, k);
    for (int a = 0; a < k; ++a)
      jac.col(a) = kin_->JacobianColumn(*data_, joints[a], points_.col(m));
    const double w = weights_[m];
    for (int a = 0; a < k; ++a) {
      gradient_[joints[a]] += w * jac.col(a).dot(residuals_.col(m));
      for (int b = 0; b <= a; ++b) hessian_(joints[a], joints[b]) += w * jac.col(a).dot(jac.col(b));
    }
  }
  hessian_.triangularView<Eigen::StrictlyUpper>() = hessian_.transpose();
}

PoseSolveSummary PoseSolver::Solve(const Eigen::Matrix3Xd& targets_model, const uint8_t* visible,
                                   const std::vector<Eigen::Vector3d>& sites, Eigen::VectorXd* q) {
  PoseSolveSummary summary;
  const int n = kin_->num_joints();
  for (int j = 0; j < n; ++j) (*q)[j] = Clamp((*q)[j], Lower(j), Upper(j));
  for (int m = 0; m < kin_->num_markers(); ++m) summary.visible_markers += visible[m] ? 1 : 0;

  double cost = Evaluate(*q, targets_model, visible, sites);
  ++summary.fk_evaluations;
  double lambda = kInitialLambda;
  double nu = 2;
  Eigen::VectorXd trial(n), step(n);
  std::vector<int> free;
  free.reserve(n);
  Eigen::MatrixXd reduced;
  Eigen::VectorXd rhs;
  Eigen::LDLT<Eigen::MatrixXd> ldlt;
  bool linearized = false;
  bool data_at_q = true;  // data_, residuals_ and weights_ describe *q

  while (summary.iterations < options_.max_iterations) {
    if (!linearized) {
      Linearize(visible);
      linearized = true;
      // Active set: a joint on a bound whose descent direction leaves the
      // box is held for this step.
      free.clear();
      for (int j = 0; j < n; ++j) {
        const bool at_lower = (*q)[j] <= Lower(j) && gradient_[j] > 0;
        const bool at_upper = (*q)[j] >= Upper(j) && gradient_[j] < 0;
        at_bound_[j] = (at_lower || at_upper) ? 1 : 0;
        if (!at_bound_[j]) free.push_back(j);
      }
    }
    ++summary.iterations;
    const int f = static_cast<int>(free.size());
    if (f == 0) {
      summary.converged = true;
      break;
    }
    reduced.resize(f, f);
    rhs.resize(f);
    double max_diag = 0;
    for (int a = 0; a < f; ++a) max_diag = std::max(max_diag, hessian_(free[a], free[a]));
    for (int a = 0; a < f; ++a) {
      for (int b = 0; b < f; ++b) reduced(a, b) = hessian_(free[a], free[b]);
      reduced(a, a) += lambda * hessian_(free[a], free[a]) + kRidge * max_diag + 1e-300;
      rhs[a] = -gradient_[free[a]];
    }
    ldlt.compute(reduced);
    const Eigen::VectorXd delta = ldlt.solve(rhs);

    // Project the step into the box.
    trial = *q;
    step.setZero();
    for (int a = 0; a < f; ++a) {
      const int j = free[a];
      trial[j] = Clamp((*q)[j] + delta[a], Lower(j), Upper(j));
      step[j] = trial[j] - (*q)[j];
    }
    const double max_step = step.cwiseAbs().maxCoeff();
    if (!(max_step > options_.step_tolerance)) {
      summary.converged = true;
      break;
    }
    // Decrease the quadratic model predicts for the (projected) step.
    double predicted = 0;
    for (int a = 0; a < f; ++a) predicted -= gradient_[free[a]] * step[free[a]];
    double curvature = 0;
    for (int a = 0; a < f; ++a) {
      for (int b = 0; b < f; ++b)
        curvature += step[free[a]] * hessian_(free[a], free[b]) * step[free[b]];
    }
    predicted -= 0.5 * curvature;
    if (predicted < options_.min_decrease_m2) {
      summary.converged = true;
      break;
    }
    const double trial_cost = Evaluate(trial, targets_model, visible, sites);
    ++summary.fk_evaluations;
    data_at_q = trial_cost < cost;
    if (trial_cost < cost) {
      const double decrease = cost - trial_cost;
      *q = trial;
      cost = trial_cost;
      const double rho = decrease / predicted;
      lambda = std::max(lambda * std::max(1.0 / 3, 1 - std::pow(2 * rho - 1, 3)), 1e-12);
      nu = 2;
      linearized = false;
      if (decrease < options_.min_decrease_m2) {
        summary.converged = true;
        break;
      }
    } else {
      lambda *= nu;
      nu *= 2;
      if (lambda > kMaxLambda) {
        summary.converged = true;  // no descent left at machine precision
        break;
      }
    }
  }
  // Leave data_, residuals and weights at the solution.
  if (!data_at_q) {
    cost = Evaluate(*q, targets_model, visible, sites);
    ++summary.fk_evaluations;
    linearized = false;
  }
  if (!linearized) Linearize(visible);
  summary.cost_m2 = cost;
  return summary;
}

void PoseSolver::AngleSigmas(double noise_sigma_m, Eigen::VectorXd* sigma) const {
  const int n = kin_->num_joints();
  sigma->setConstant(n, std::numeric_limits<double>::infinity());
  // Joints without information are dropped before inverting, so they cannot
  // make the rest singular.
  std::vector<int> informed;
  double max_diag = 0;
  for (int j = 0; j < n; ++j) max_diag = std::max(max_diag, hessian_(j, j));
  for (int j = 0; j < n; ++j) {
    if (hessian_(j, j) > 1e-9 * max_diag && hessian_(j, j) > 0) informed.push_back(j);
  }
  const int k = static_cast<int>(informed.size());
  if (k == 0) return;
  Eigen::MatrixXd h(k, k);
  for (int a = 0; a < k; ++a) {
    for (int b = 0; b < k; ++b) h(a, b) = hessian_(informed[a], informed[b]);
  }
  Eigen::LLT<Eigen::MatrixXd> llt(h);
  if (llt.info() != Eigen::Success) return;
  const Eigen::MatrixXd inv = llt.solve(Eigen::MatrixXd::Identity(k, k));
  for (int a = 0; a < k; ++a) {
    const double v = inv(a, a);
    // A near-singular direction shows up as a huge variance: keep it (the
    // caller compares against its threshold) unless it is not a number.
    (*sigma)[informed[a]] = (v >= 0 && std::isfinite(v)) ? noise_sigma_m * std::sqrt(v)
                                                         : std::numeric_limits<double>::infinity();
  }
}

}  // namespace calib::pipeline
