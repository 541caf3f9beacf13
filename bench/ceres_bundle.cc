#include "bench/ceres_bundle.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <thread>
#include <utility>

#include "absl/strings/str_format.h"

namespace calib::bench {
namespace {

using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// Ceres Jacobian blocks are row-major, residuals x block size.
template <int Cols>
using JacobianBlock = Eigen::Map<Eigen::Matrix<double, 3, Cols, Eigen::RowMajor>>;

// The pose problem is whitened by this noise so that Ceres' absolute
// gradient test sees residuals of order 1; the minimiser does not depend on
// it (PoseSolver has no noise: its objective is in m^2).
constexpr double kPoseNoiseM = 0.0005;

// Joint limits widened by the margin, as SolveBundle and PoseSolver do.
void WidenedLimits(const pipeline::HandKinematics& kin, double margin, std::vector<double>* lower,
                   std::vector<double>* upper) {
  lower->resize(kin.num_joints());
  upper->resize(kin.num_joints());
  for (int k = 0; k < kin.num_joints(); ++k) {
    (*lower)[k] = kin.lower(k) - margin;
    (*upper)[k] = kin.upper(k) + margin;
  }
}

void AddBoundedAngles(const std::vector<double>& lower, const std::vector<double>& upper,
                      Eigen::VectorXd* q, ceres::Problem* problem) {
  for (Eigen::Index k = 0; k < q->size(); ++k) (*q)[k] = std::clamp((*q)[k], lower[k], upper[k]);
  problem->AddParameterBlock(q->data(), static_cast<int>(q->size()));
  for (Eigen::Index k = 0; k < q->size(); ++k) {
    if (std::isfinite(lower[k])) problem->SetParameterLowerBound(q->data(), static_cast<int>(k), lower[k]);
    if (std::isfinite(upper[k])) problem->SetParameterUpperBound(q->data(), static_cast<int>(k), upper[k]);
  }
}

int Iterations(const ceres::Solver::Summary& s) {
  return s.num_successful_steps + s.num_unsuccessful_steps;
}

}  // namespace

absl::StatusOr<std::unique_ptr<FrameKinematics>> FrameKinematics::Create(
    const pipeline::HandKinematics& kin, std::vector<Eigen::VectorXd>* angles, int num_threads) {
  if (num_threads < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("num_threads = %d: must be >= 1", num_threads));
  }
  std::vector<MjDataPtr> data;
  for (int i = 0; i < num_threads; ++i) {
    absl::StatusOr<MjDataPtr> d = kin.composed().model.MakeData();
    if (!d.ok()) return d.status();
    data.push_back(*std::move(d));
  }
  return std::unique_ptr<FrameKinematics>(new FrameKinematics(kin, angles, std::move(data)));
}

FrameKinematics::FrameKinematics(const pipeline::HandKinematics& kin,
                                 std::vector<Eigen::VectorXd>* angles, std::vector<MjDataPtr> data)
    : kin_(kin), angles_(angles), data_(std::move(data)) {
  stride_ = 12 * static_cast<size_t>(kin.num_markers() + kin.num_joints());
  values_.assign(stride_ * angles->size(), 0.0);
}

void FrameKinematics::PrepareForEvaluation(bool /*evaluate_jacobians*/,
                                           bool new_evaluation_point) {
  if (new_evaluation_point) Update();
}

void FrameKinematics::Update() {
  const int frames = static_cast<int>(angles_->size());
  const int threads = std::min<int>(static_cast<int>(data_.size()), std::max(frames, 1));
  if (threads <= 1) {
    UpdateFrames(0, frames, data_[0].get());
    return;
  }
  // Contiguous chunks; the calling thread takes the first.
  std::vector<std::thread> workers;
  const int chunk = (frames + threads - 1) / threads;
  for (int i = 1; i < threads; ++i) {
    const int begin = std::min(frames, i * chunk);
    const int end = std::min(frames, begin + chunk);
    workers.emplace_back([this, begin, end, i] { UpdateFrames(begin, end, data_[i].get()); });
  }
  UpdateFrames(0, std::min(frames, chunk), data_[0].get());
  for (std::thread& t : workers) t.join();
}

void FrameKinematics::UpdateFrames(int begin, int end, mjData* data) {
  for (int f = begin; f < end; ++f) {
    kin_.composed().SetPose((*angles_)[f], data);
    double* out = &values_[Offset(f)];
    for (int m = 0; m < kin_.num_markers(); ++m, out += 12) {
      const int body = kin_.marker_body(m);
      Eigen::Map<Eigen::Vector3d> position(out);
      Eigen::Map<Eigen::Matrix3d> rotation(out + 3);
      position = Eigen::Map<const Eigen::Vector3d>(data->xpos + 3 * body);
      rotation = Eigen::Map<const RowMajor3>(data->xmat + 9 * body);
    }
    for (int k = 0; k < kin_.num_joints(); ++k, out += 12) {
      const Eigen::Vector3d c0 = kin_.JacobianColumn(*data, k, Eigen::Vector3d::Zero());
      Eigen::Map<Eigen::Vector3d> at_origin(out);
      at_origin = c0;
      Eigen::Map<Eigen::Matrix3d> linear(out + 3);
      for (int i = 0; i < 3; ++i) {
        linear.col(i) = kin_.JacobianColumn(*data, k, Eigen::Vector3d::Unit(i)) - c0;
      }
    }
  }
}

Eigen::Vector3d FrameKinematics::Point(int f, int m, const Eigen::Vector3d& site) const {
  const double* p = MarkerPose(f, m);
  return Eigen::Map<const Eigen::Vector3d>(p) + Eigen::Map<const Eigen::Matrix3d>(p + 3) * site;
}

Eigen::Matrix3d FrameKinematics::BodyRotation(int f, int m) const {
  return Eigen::Map<const Eigen::Matrix3d>(MarkerPose(f, m) + 3);
}

Eigen::Vector3d FrameKinematics::JacobianColumn(int f, int joint, const Eigen::Vector3d& x) const {
  const double* c = JointColumn(f, joint);
  return Eigen::Map<const Eigen::Vector3d>(c) + Eigen::Map<const Eigen::Matrix3d>(c + 3) * x;
}

MarkerCost::MarkerCost(const FrameKinematics* fk, int frame, int marker,
                       const Eigen::Vector3d& mocap_m, double noise_m)
    : fk_(fk), frame_(frame), marker_(marker), mocap_m_(mocap_m), inv_noise_(1.0 / noise_m) {
  set_num_residuals(3);
  *mutable_parameter_block_sizes() = {fk->kin().num_joints(), 4, 3, 3};
}

bool MarkerCost::Evaluate(double const* const* parameters, double* residuals,
                          double** jacobians) const {
  const double* quaternion = parameters[1];
  const Eigen::Map<const Eigen::Vector3d> t(parameters[2]);
  const Eigen::Map<const Eigen::Vector3d> site(parameters[3]);
  const Eigen::Vector3d& y = mocap_m_;
  const Eigen::Quaterniond unit =
      Eigen::Quaterniond(quaternion[0], quaternion[1], quaternion[2], quaternion[3]).normalized();
  const Eigen::Vector3d x = fk_->Point(frame_, marker_, site);
  Eigen::Map<Eigen::Vector3d> r(residuals);
  r = inv_noise_ * (unit.toRotationMatrix() * y + t - x);
  if (jacobians == nullptr) return true;
  if (jacobians[0] != nullptr) {
    const int n = fk_->kin().num_joints();
    Eigen::Map<Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>> j(jacobians[0], 3, n);
    j.setZero();
    for (int k : fk_->kin().marker_joints(marker_)) {
      j.col(k) = -inv_noise_ * fk_->JacobianColumn(frame_, k, x);
    }
  }
  if (jacobians[1] != nullptr) {
    // R y = (w^2 - v.v) y + 2 (v.y) v + 2 w v x y for a unit (w, v); its
    // derivative off the unit sphere does not matter (the manifold's
    // tangent is on it).
    const double w = unit.w();
    const Eigen::Vector3d v = unit.vec();
    JacobianBlock<4> j(jacobians[1]);
    j.col(0) = 2 * inv_noise_ * (w * y + v.cross(y));
    Eigen::Matrix3d skew_y;
    skew_y << 0, -y.z(), y.y(), y.z(), 0, -y.x(), -y.y(), y.x(), 0;
    j.rightCols<3>() = 2 * inv_noise_ *
                       (v.dot(y) * Eigen::Matrix3d::Identity() + v * y.transpose() -
                        y * v.transpose() - w * skew_y);
  }
  if (jacobians[2] != nullptr) {
    JacobianBlock<3> j(jacobians[2]);
    j = inv_noise_ * Eigen::Matrix3d::Identity();
  }
  if (jacobians[3] != nullptr) {
    JacobianBlock<3> j(jacobians[3]);
    j = -inv_noise_ * fk_->BodyRotation(frame_, marker_);
  }
  return true;
}

absl::StatusOr<CeresBundleSummary> SolveBundleWithCeres(const pipeline::HandKinematics& kin,
                                                        const pipeline::SitePriors& priors,
                                                        const pipeline::BundleOptions& bundle,
                                                        const CeresBundleOptions& options,
                                                        pipeline::AlignmentFrames* frames,
                                                        pipeline::SiteTransformState* state) {
  if (absl::Status s = bundle.Validate(); !s.ok()) return s;
  const int markers = kin.num_markers();
  std::vector<double> lower, upper;
  WidenedLimits(kin, bundle.limit_margin_rad, &lower, &upper);
  absl::StatusOr<std::unique_ptr<FrameKinematics>> fk =
      FrameKinematics::Create(kin, &frames->angles_rad, options.num_threads);
  if (!fk.ok()) return fk.status();

  ceres::Problem::Options po;
  po.evaluation_callback = fk->get();
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  ceres::CauchyLoss loss(bundle.loss_scale_m / bundle.marker_noise_m);
  const Eigen::Quaterniond q0(state->rotation);
  double quaternion[4] = {q0.w(), q0.x(), q0.y(), q0.z()};
  problem.AddParameterBlock(quaternion, 4, new ceres::QuaternionManifold);
  problem.AddParameterBlock(state->translation_m.data(), 3);
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  ordering->AddElementToGroup(quaternion, 1);
  ordering->AddElementToGroup(state->translation_m.data(), 1);
  for (int m = 0; m < markers; ++m) {
    problem.AddParameterBlock(state->sites[m].data(), 3);
    ordering->AddElementToGroup(state->sites[m].data(), 1);
    // NormalPrior's cost 1/2 |A (s - b)|^2 is SolveBundle's prior term / 2.
    const ceres::Matrix a = Eigen::Matrix3d::Identity() / priors.sigma_m[m];
    problem.AddResidualBlock(new ceres::NormalPrior(a, priors.measured[m]), nullptr,
                             state->sites[m].data());
  }
  for (size_t f = 0; f < frames->size(); ++f) {
    Eigen::VectorXd& q = frames->angles_rad[f];
    AddBoundedAngles(lower, upper, &q, &problem);
    ordering->AddElementToGroup(q.data(), 0);
    for (int m = 0; m < markers; ++m) {
      if (!frames->visible[f][m]) continue;
      problem.AddResidualBlock(new MarkerCost(fk->get(), static_cast<int>(f), m,
                                              frames->mocap_m[f].col(m), bundle.marker_noise_m),
                               &loss, q.data(), quaternion, state->translation_m.data(),
                               state->sites[m].data());
    }
  }

  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = options.linear_solver;
  if (options.linear_solver == ceres::ITERATIVE_SCHUR) so.preconditioner_type = ceres::SCHUR_JACOBI;
  so.linear_solver_ordering = ordering;
  so.num_threads = options.num_threads;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = options.function_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.gradient_tolerance = options.gradient_tolerance;
  so.logging_type = ceres::SILENT;
  std::string why;
  if (!so.IsValid(&why)) return absl::InvalidArgumentError(why);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  state->rotation =
      Eigen::Quaterniond(quaternion[0], quaternion[1], quaternion[2], quaternion[3])
          .normalized()
          .toRotationMatrix();
  CeresBundleSummary out;
  out.iterations = Iterations(summary);
  out.initial_cost = 2 * summary.initial_cost;
  out.final_cost = 2 * summary.final_cost;
  out.termination = absl::StrFormat(
      "%s: %s (%d successful steps; linear solver %.2f s, residuals+jacobians %.2f s)",
      ceres::TerminationTypeToString(summary.termination_type), summary.message,
      summary.num_successful_steps, summary.linear_solver_time_in_seconds,
      summary.residual_evaluation_time_in_seconds + summary.jacobian_evaluation_time_in_seconds);
  out.converged = summary.termination_type == ceres::CONVERGENCE;
  for (const ceres::IterationSummary& i : summary.iterations) {
    out.cost_trace.push_back(2 * i.cost);
    out.seconds_trace.push_back(i.cumulative_time_in_seconds);
  }
  return out;
}

absl::StatusOr<CeresPoseSolver> CeresPoseSolver::Create(const pipeline::HandKinematics& kin,
                                                        double loss_scale_m,
                                                        double limit_margin_rad) {
  CeresPoseSolver solver(kin, loss_scale_m, limit_margin_rad);
  solver.angles_ = std::make_unique<std::vector<Eigen::VectorXd>>(
      1, Eigen::VectorXd::Zero(kin.num_joints()));
  absl::StatusOr<std::unique_ptr<FrameKinematics>> fk =
      FrameKinematics::Create(kin, solver.angles_.get(), 1);
  if (!fk.ok()) return fk.status();
  solver.fk_ = *std::move(fk);
  return solver;
}

int CeresPoseSolver::Solve(const Eigen::Matrix3Xd& targets_model, const uint8_t* visible,
                           const std::vector<Eigen::Vector3d>& sites, Eigen::VectorXd* q) {
  Eigen::VectorXd& angles = (*angles_)[0];
  angles = *q;
  std::vector<double> lower, upper;
  WidenedLimits(*kin_, limit_margin_rad_, &lower, &upper);
  ceres::Problem::Options po;
  po.evaluation_callback = fk_.get();
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  ceres::CauchyLoss loss(loss_scale_m_ / kPoseNoiseM);
  // Identity transform (the targets are in the model frame) and the given
  // sites, all held constant: only the angles are free.
  double quaternion[4] = {1, 0, 0, 0};
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> fixed_sites = sites;
  problem.AddParameterBlock(quaternion, 4);
  problem.AddParameterBlock(translation.data(), 3);
  problem.SetParameterBlockConstant(quaternion);
  problem.SetParameterBlockConstant(translation.data());
  AddBoundedAngles(lower, upper, &angles, &problem);
  for (int m = 0; m < kin_->num_markers(); ++m) {
    if (!visible[m]) continue;
    problem.AddParameterBlock(fixed_sites[m].data(), 3);
    problem.SetParameterBlockConstant(fixed_sites[m].data());
    problem.AddResidualBlock(new MarkerCost(fk_.get(), 0, m, targets_model.col(m), kPoseNoiseM),
                             &loss, angles.data(), quaternion, translation.data(),
                             fixed_sites[m].data());
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.num_threads = 1;
  so.max_num_iterations = 30;  // PoseSolverOptions::max_iterations
  // Relative step 1e-6: PoseSolver's step_tolerance of 1e-6 rad for angles
  // of order 1 rad.
  so.parameter_tolerance = 1e-6;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  *q = angles;
  return Iterations(summary);
}

}  // namespace calib::bench
