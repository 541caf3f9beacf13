// The joint solve (calib/pipeline/bundle_adjust.h) and one frame's pose solve
// (calib/pipeline/pose_solver.h) stated as Ceres problems, for
// bench/bundle_solver_bench.cc only: the bench's evidence for (or against)
// issue 12's request that these solves be Ceres problems. Not used by the
// pipeline.
//
// The problem is SolveBundle's, term for term:
//   cost = sum_f sum_m visible  rho(|r_fm|^2) + sum_m |s_m - s_m,measured|^2 / sigma_m^2
//   r_fm = (R y_fm + t - x_m(q_f, s_m)) / sigma_n,  rho(s) = a^2 log(1 + s / a^2),
//   a = loss_scale / sigma_n  (Ceres' CauchyLoss(a)),
// with q_f within the widened joint limits (Ceres' parameter bounds). Ceres
// reports 1/2 of that sum; the figures here are converted to SolveBundle's
// chi-square units (x 2).
//
// Layout: one residual block per visible marker and frame (MarkerCost, 3
// rows, analytic Jacobians from MuJoCo's joint axes and anchors, as
// HandKinematics computes them), one angle block per frame (eliminated: group
// 0 of the ordering), and shared blocks: the rotation as a unit quaternion
// (w, x, y, z) on ceres::QuaternionManifold, the translation, one block per
// site with a ceres::NormalPrior. FK runs once per frame and evaluation point
// in an EvaluationCallback (FrameKinematics), on num_threads threads, each
// with its own mjData; the cost functions only read its results. This is the
// marker residual of the reverted Ceres SolveBundle (branch `ceres`, commit
// e028d1d), cut to what the bench needs.
//
// Example:
//   CeresBundleOptions o{.linear_solver = ceres::SPARSE_SCHUR};
//   absl::StatusOr<CeresBundleSummary> s = SolveBundleWithCeres(kin, priors, bundle, o,
//                                                               &frames, &state);
#ifndef CALIB_BENCH_CERES_BUNDLE_H_
#define CALIB_BENCH_CERES_BUNDLE_H_

#include <ceres/ceres.h>
#include <ceres/normal_prior.h>

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "calib/pipeline/bundle_adjust.h"
#include "calib/pipeline/hand_kinematics.h"

namespace calib::bench {

// FK of every frame of the problem at the angle blocks' current values, run
// by Ceres before it evaluates any residual at a new point.
class FrameKinematics : public ceres::EvaluationCallback {
 public:
  // angles[f] is frame f's angle block (the memory Ceres evaluates at);
  // num_threads >= 1.
  static absl::StatusOr<std::unique_ptr<FrameKinematics>> Create(
      const pipeline::HandKinematics& kin, std::vector<Eigen::VectorXd>* angles, int num_threads);

  void PrepareForEvaluation(bool evaluate_jacobians, bool new_evaluation_point) override;
  void Update();  // FK of every frame now

  const pipeline::HandKinematics& kin() const { return kin_; }
  // After Update: marker m's model-frame point in frame f for the site s.
  Eigen::Vector3d Point(int f, int m, const Eigen::Vector3d& site) const;
  // After Update: rotation of marker m's body in frame f (d Point / d site).
  Eigen::Matrix3d BodyRotation(int f, int m) const;
  // After Update: d x / d q_k at the model-frame point x in frame f.
  Eigen::Vector3d JacobianColumn(int f, int joint, const Eigen::Vector3d& x) const;

 private:
  FrameKinematics(const pipeline::HandKinematics& kin, std::vector<Eigen::VectorXd>* angles,
                  std::vector<MjDataPtr> data);
  void UpdateFrames(int begin, int end, mjData* data);
  const double* MarkerPose(int f, int m) const { return &values_[Offset(f) + 12 * m]; }
  const double* JointColumn(int f, int k) const {
    return &values_[Offset(f) + 12 * (kin_.num_markers() + k)];
  }
  size_t Offset(int f) const { return static_cast<size_t>(f) * stride_; }

  const pipeline::HandKinematics& kin_;
  std::vector<Eigen::VectorXd>* angles_;
  std::vector<MjDataPtr> data_;  // one per FK thread
  // Per frame: per marker its body's position (3) and rotation (9, column
  // major); per joint the Jacobian column at the origin (3) and its linear
  // part (9): column(x) = c0 + A x, exact for hinges and slides.
  size_t stride_ = 0;
  std::vector<double> values_;
};

// Marker m of frame f over the blocks q_f (num_joints), quaternion (4),
// translation (3), site s_m (3); residual whitened by the noise.
class MarkerCost : public ceres::CostFunction {
 public:
  MarkerCost(const FrameKinematics* fk, int frame, int marker, const Eigen::Vector3d& mocap_m,
             double noise_m);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const FrameKinematics* fk_;
  int frame_, marker_;
  Eigen::Vector3d mocap_m_;
  double inv_noise_;
};

struct CeresBundleOptions {
  ceres::LinearSolverType linear_solver = ceres::SPARSE_SCHUR;
  int num_threads = 2;
  int max_iterations = 100;
  // Ceres' convergence tests (Solver::Options, same meaning).
  double function_tolerance = 1e-7;
  double parameter_tolerance = 1e-8;
  double gradient_tolerance = 1e-10;
};

struct CeresBundleSummary {
  int iterations = 0;       // LM steps tried (successful + unsuccessful)
  double initial_cost = 0;  // SolveBundle's units (chi-square; 2 x Ceres' cost)
  double final_cost = 0;
  std::string termination;  // Ceres' termination, its message and where the time went
  bool converged = false;   // Ceres' CONVERGENCE
  // Per iteration (0: the start): the cost (chi-square units) and the wall
  // seconds since the solve started.
  std::vector<double> cost_trace, seconds_trace;
};

// The problem SolveBundle(kin, priors, bundle, frames, state) solves (no
// kinematic parameters), solved by Ceres from the same start: updates
// frames->angles_rad and *state. Angles are clamped into the widened limits
// first, as SolveBundle does.
absl::StatusOr<CeresBundleSummary> SolveBundleWithCeres(const pipeline::HandKinematics& kin,
                                                        const pipeline::SitePriors& priors,
                                                        const pipeline::BundleOptions& bundle,
                                                        const CeresBundleOptions& options,
                                                        pipeline::AlignmentFrames* frames,
                                                        pipeline::SiteTransformState* state);

// One frame's pose solve as PoseSolver states it (Cauchy loss of scale
// loss_scale_m per marker, limits widened by limit_margin_rad as bounds,
// targets in the model frame, sites fixed), on the same MarkerCost with the
// transform and sites held constant; DENSE_QR, one thread. The mjData is made
// once; each Solve builds its Problem (the residual blocks depend on which
// markers the frame sees). Not thread-safe.
class CeresPoseSolver {
 public:
  static absl::StatusOr<CeresPoseSolver> Create(const pipeline::HandKinematics& kin,
                                                double loss_scale_m, double limit_margin_rad);
  // *q is the warm start and receives the solution; returns Ceres'
  // iterations (successful + unsuccessful).
  int Solve(const Eigen::Matrix3Xd& targets_model, const uint8_t* visible,
            const std::vector<Eigen::Vector3d>& sites, Eigen::VectorXd* q);

 private:
  CeresPoseSolver(const pipeline::HandKinematics& kin, double loss_scale_m,
                  double limit_margin_rad)
      : kin_(&kin), loss_scale_m_(loss_scale_m), limit_margin_rad_(limit_margin_rad) {}
  const pipeline::HandKinematics* kin_;
  double loss_scale_m_, limit_margin_rad_;
  // The one frame's angle block, read by fk_.
  std::unique_ptr<std::vector<Eigen::VectorXd>> angles_;
  std::unique_ptr<FrameKinematics> fk_;
};

}  // namespace calib::bench

#endif  // CALIB_BENCH_CERES_BUNDLE_H_
