// Steps 3-4 of the pipeline (paper III-B): the mocap->model transform, the
// marker sites and every frame's joint angles, estimated together.
//
// The paper alternates between sites/transform given angles and angles given
// sites. That is coordinate descent, and it crawls exactly where it matters:
// along the gauge valley (docs/design.md; offsetting joint k by d and rotating the
// sites distal to k by -d about its axis fit the markers equally well) only
// the site priors pull, ~0.1% per round for a 0.2 mm extension prior against
// thousands of frames, so the joint zeros would stay where the manual
// calibration put them; and the per-frame angles of a joint with a short
// marker lever trade off against that marker's site, which is another slow
// direction (measured: the objective still fell 0.3% per round after 12
// rounds). So each iteration here is one Levenberg-Marquardt step on all
// unknowns together, which is cheap because the problem is block-sparse:
// the angles of different frames never meet, so they are eliminated frame by
// frame (Schur complement) and only the 6 + 3 x markers shared unknowns are
// solved densely. The priors then fix the gauge in a few iterations
// (extension tips tight, hand-placed markers loose), and a joint without
// any distal marker prior stays visibly undetermined rather than silently
// set.
//
// Problem: minimise over R, t, sites s_m, angles q_f
//   sum_f sum_m visible  (c^2 / sigma_n^2) log(1 + |R y_fm + t - x_m(q_f, s_m)|^2 / c^2)
//   + sum_m |s_m - s_m,measured|^2 / sigma_m^2
// with q_f within the joint limits (active set per frame). y_fm are mocap
// positions, x_m the model's marker points (MuJoCo FK), c the loss scale and
// sigma_n the mocap noise per axis.
//
// Example:
//   SiteTransformState state{.rotation = r0, .translation_m = t0, .sites = measured};
//   absl::StatusOr<BundleSummary> s = SolveBundle(kin, priors, {}, &frames, &state);
#ifndef CALIB_CALIB_PIPELINE_BUNDLE_ADJUST_H_
#define CALIB_CALIB_PIPELINE_BUNDLE_ADJUST_H_

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/hand_kinematics.h"
#include "calib/pipeline/kinematic_corrections.h"
#include "calib/thread_budget.h"

namespace calib::pipeline {

// Frames the step works on: mocap positions (3 x markers, spec order, mocap
// frame, metres), visibility and joint angles (spec.sensors order).
struct AlignmentFrames {
  std::vector<Eigen::Matrix3Xd> mocap_m;
  std::vector<std::vector<uint8_t>> visible;
  std::vector<Eigen::VectorXd> angles_rad;
  size_t size() const { return mocap_m.size(); }
};

struct SiteTransformState {
  // mocap -> model: x_model = rotation * y_mocap + translation_m.
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> sites;  // in their bodies' frames, spec order
  // Kinematic corrections (kinematic_corrections.h), one per parameter
  // SolveBundle was given; empty when it was given none.
  Eigen::VectorXd kinematic_values;
};

struct SitePriors {
  std::vector<Eigen::Vector3d> measured;  // spec order
  std::vector<double> sigma_m;            // per axis, > 0
};

struct BundleOptions {
  // Mocap noise per axis, 1 sigma (> 0): weighs markers against the priors.
  double marker_noise_m = 0.0005;
  // Cauchy scale on a marker's 3D residual (> 0); as PoseSolverOptions.
  double loss_scale_m = 0.003;
  int max_iterations = 30;  // LM iterations (>= 1)
  // Widens the joint limits on both sides (>= 0; PoseSolverOptions has the
  // same). Measured on the built-in hand: with the plain limits, fingers
  // resting at their stops 15% of the time pulled an extension-tip site
  // 0.85 mm off (its prior says 0.2 mm).
  double limit_margin_rad = 0.1;
  double relative_tolerance = 1e-8;  // stop when the cost falls by less (>= 0)
  // Or when an accepted step moves the shared unknowns (transform, sites) by
  // less than this many of their standard errors (>= 0): the step's length
  // sqrt(dx' S dx), S their information (the Schur complement; the
  // objective is in chi-square units). Further steps would move the
  // estimate by less than the noise resolves; the per-frame angles are
  // re-solved by the final pass anyway.
  double step_tolerance_sigma = 0.25;
  // Or when no site or the translation moves more than this in a step, with
  // the rotation counted at a 0.1 m lever (>= 0): 1 um is 1/1000 of the
  // 1 mm site target.
  double shared_step_tolerance_m = 1e-6;
  // Called before every iteration with its number; returning false stops the
  // solve with CANCELLED (the job runner's cancel, within one iteration:
  // ~0.1-0.3 s on the reference session). Null: never stops.
  std::function<bool(int iteration)> keep_going;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct BundleSummary {
  int iterations = 0;       // LM steps tried (accepted or not)
  double initial_cost = 0;  // the objective above (dimensionless)
  double final_cost = 0;
  std::vector<double> cost_history;  // after each accepted step
  bool converged = false;
  // With kinematic parameters: the information (inverse covariance, in the
  // objective's chi-square units) of the shared unknowns at the solution,
  // the per-frame angles eliminated, undamped, priors included: rotation
  // (3), translation (3), 3 per site, then one per kinematic parameter.
  // Empty without kinematic parameters.
  Eigen::MatrixXd information;
  // With kinematic parameters: the mean over the frames of d q_f / d x, how
  // the per-frame angles (joints x shared unknowns) follow the shared
  // unknowns; a joint's systematic angle error (its zero, for the sensor
  // fit) from their uncertainty is row_k S^-1 row_k', S the information.
  Eigen::MatrixXd mean_angle_sensitivity;
  // Consistency at the solution, per marker (spec order): the sum of its
  // squared residuals in noise units, chi2 = sum |r|^2 / marker_noise_m^2,
  // and the degrees of freedom they have, sum (3 - leverage), over its
  // samples with |r|^2 below 30 marker_noise_m^2 (chi2(3) p = 1e-6: ghosts
  // and other outliers left out). With the
  // model right and the noise as stated, chi2 / dof is 1 +- sqrt(2 / dof);
  // a model the angles and sites cannot make fit raises it.
  std::vector<double> marker_chi2;
  std::vector<double> marker_dof;
};

// Updates *state and frames->angles_rad (within the widened limits).
// With `kinematics` non-null and non-empty, also estimates those kinematic
// corrections (kinematic_corrections.h) with their priors
// (value / prior_sigma)^2 as shared unknowns after the sites, starting from
// state->kinematic_values (zeros when empty): the markers are then
// predicted by the nominal model corrected by them.
// Errors: INVALID_ARGUMENT for bad options or mismatched sizes;
// FAILED_PRECONDITION when no marker is visible in any frame; CANCELLED when
// keep_going returned false. The per-frame work (FK, Jacobians, the Schur
// elimination) runs in parallel on what `threads` can spare (null: the
// caller alone), in fixed chunks of frames: the result does not depend on
// the number of threads.
absl::StatusOr<BundleSummary> SolveBundle(const HandKinematics& kin, const SitePriors& priors,
                                          const BundleOptions& options, AlignmentFrames* frames,
                                          SiteTransformState* state,
                                          ThreadBudget* threads = nullptr,
                                          const KinematicParameters* kinematics = nullptr);

namespace internal {

// Shared by the solvers that estimate the transform and the sites (this one
// and direct_refine.cc), whose unknowns start with the same block: rotation
// increment (3), translation (3), then 3 per site.
Eigen::Matrix3d Skew(const Eigen::Vector3d& v);
// `state` moved by the first 6 + 3 x sites entries of `step`: the rotation
// increment applied on the left (R <- exp([theta]) R), the rest added.
// Entries after those (the caller's own unknowns) are ignored.
SiteTransformState ApplySharedStep(const SiteTransformState& state, const Eigen::VectorXd& step);

}  // namespace internal

// Weighted Procrustes (Kabsch): the rotation and translation minimising
// sum_i w_i |R a_i + t - b_i|^2 (a: mocap, b: model). At least 3 points
// with positive weight, not all collinear, else FAILED_PRECONDITION.
absl::Status Kabsch(const Eigen::Matrix3Xd& a, const Eigen::Matrix3Xd& b, const Eigen::VectorXd& w,
                    Eigen::Matrix3d* rotation, Eigen::Vector3d* translation);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_BUNDLE_ADJUST_H_
