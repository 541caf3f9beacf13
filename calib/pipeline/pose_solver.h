// PoseSolver: one mocap frame's joint angles from its markers (pipeline step
// 4b, paper III-B), given the mocap->model transform and the marker sites.
//
// Method: Levenberg-Marquardt on the marker residuals x_m(q) - y_m (model
// frame, metres) with
//  - a Cauchy loss of scale loss_scale_m on each marker's 3D residual,
//    applied by reweighting every iteration (IRLS), so a ghost marker tens of
//    millimetres off pulls with a weight of ~1%;
//  - joint limits as bounds, by an active set: a joint on a bound whose
//    gradient pushes outward is held there for the step and the rest solve
//    on; steps are clamped to the box. This never stalls at a limit, which is
//    what made one generic Ceres Solve per frame cost 310-450 us
//    (docs/design.md, "Measured costs");
//  - analytic Jacobians (HandKinematics: MuJoCo's joint axes and anchors);
//  - occluded markers left out.
// One mj_kinematics per iteration serves all digits at once: each marker's
// Jacobian has only its own digit's and the wrist's columns, so the normal
// matrix is block-arrow shaped and the solves of different digits do not
// disturb each other's convergence (a digit with no visible marker gets no
// step at all and keeps its warm start). Solving digit by digit instead
// would cost one full-hand mj_kinematics per digit and iteration (MuJoCo 2.2
// has no partial kinematics), 6x the FK work for the same answer.
//
// Not thread-safe: one PoseSolver (it owns an mjData) per thread.
//
// Example:
//   auto solver = PoseSolver::Create(kin, {});
//   Eigen::VectorXd q = warm_start;
//   PoseSolveSummary s = solver->Solve(targets_model, visible, sites, &q);
//   Eigen::VectorXd sigma_rad;
//   solver->AngleSigmas(0.0005, &sigma_rad);  // per-joint 1-sigma at the solution
#ifndef CALIB_CALIB_PIPELINE_POSE_SOLVER_H_
#define CALIB_CALIB_PIPELINE_POSE_SOLVER_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/model.h"
#include "calib/pipeline/hand_kinematics.h"

namespace calib::pipeline {

struct PoseSolverOptions {
  // Cauchy scale on a marker's 3D residual (> 0). 3 mm: ~4x the 3D noise of
  // a 0.5 mm-per-axis mocap system, so good markers keep weight > 0.9, while
  // a ghost 30 mm off keeps ~1% (its pull on the pose is then ~0.3 mm).
  double loss_scale_m = 0.003;
  // Iteration cap per frame (>= 1); warm-started frames converge in 2-4.
  int max_iterations = 30;
  // Converged when the largest joint step is below step_tolerance (radians
  // or metres, > 0), or when the step would lower the robust cost (m^2) by
  // less than min_decrease_m2 (>= 0). 2.5e-10 m^2 is 1e-3 of a 0.5 mm
  // marker's variance: what is left is a few percent of the noise's own
  // effect, in the worst direction (a pure step tolerance would chase the
  // finger's ill-conditioned J1/J2 valley to microradians for nothing).
  double step_tolerance = 1e-6;
  double min_decrease_m2 = 2.5e-10;
  // Widens every joint's limits by this much on both sides (>= 0). The
  // final pass, whose angles feed the sensor fit, uses a margin so that a
  // joint resting at its stop is estimated without the clamp's bias (a
  // clamped estimate cannot scatter outward).
  double limit_margin = 0;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct PoseSolveSummary {
  int iterations = 0;  // accepted or rejected LM steps
  int fk_evaluations = 0;
  bool converged = false;
  // Robust cost 1/2 sum rho(|r|^2) at the solution, m^2, and the number of
  // visible markers it sums over.
  double cost_m2 = 0;
  int visible_markers = 0;
};

class PoseSolver {
 public:
  static absl::StatusOr<PoseSolver> Create(const HandKinematics& kinematics,
                                           const PoseSolverOptions& options);

  // Solves in place: *q (spec.sensors order) is the warm start and receives
  // the solution, always within the joint limits. targets_model is 3 x
  // markers (spec order; model frame), visible one flag per marker, sites the
  // marker positions in their bodies' frames.
  PoseSolveSummary Solve(const Eigen::Matrix3Xd& targets_model, const uint8_t* visible,
                         const std::vector<Eigen::Vector3d>& sites, Eigen::VectorXd* q);

  // After Solve: per-joint 1-sigma of the angle estimate for a marker noise of
  // noise_sigma_m per axis, from the robust normal matrix at the solution
  // (sigma^2 * H^-1), and +inf for a joint no visible marker constrains.
  void AngleSigmas(double noise_sigma_m, Eigen::VectorXd* sigma) const;
  // After Solve: 1 for joints held at a bound in the last step.
  const std::vector<uint8_t>& at_bound() const { return at_bound_; }
  // After Solve: |residual| per marker (metres), NaN where not visible.
  const Eigen::VectorXd& residual_norms_m() const { return residual_norms_m_; }

  // The last evaluated pose (after Solve: the solution's kinematics).
  const mjData& data() const { return *data_; }

 private:
  PoseSolver(const HandKinematics& kinematics, const PoseSolverOptions& options, MjDataPtr data);
  // Robust cost at *q (runs FK); fills residuals_ and weights.
  double Evaluate(const Eigen::VectorXd& q, const Eigen::Matrix3Xd& targets, const uint8_t* visible,
                  const std::vector<Eigen::Vector3d>& sites);
  double Lower(int j) const { return kin_->lower(j) - options_.limit_margin; }
  double Upper(int j) const { return kin_->upper(j) + options_.limit_margin; }
  // Normal equations at the last Evaluate.
  void Linearize(const uint8_t* visible);

  const HandKinematics* kin_;
  PoseSolverOptions options_;
  MjDataPtr data_;
  Eigen::Matrix3Xd points_, residuals_;
  Eigen::VectorXd weights_, residual_norms_m_;
  Eigen::MatrixXd hessian_;
  Eigen::VectorXd gradient_;
  std::vector<uint8_t> at_bound_;
};

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_POSE_SOLVER_H_
